//! Spectra of uniformly sampled signals: Hann-windowed FFT (rustfft) for
//! detection, peaks refined on the windowed discrete-time Fourier transform
//! (golden section on its magnitude), phasors by projection over whole
//! periods, and amplitudes demodulated at a known frequency.

use std::f64::consts::PI;

use rustfft::{num_complex::Complex64, FftPlanner};
use serde::Serialize;

/// One spectral peak: frequency (Hz) and the amplitude of the sinusoid that
/// gives it (signal units; a pure tone `A sin(2 pi f t)` gives `A`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    pub frequency_hz: f64,
    pub amplitude: f64,
}

/// A windowed magnitude spectrum on a zero-padded grid, for plots and
/// detection, and the samples behind it, for refinement.
#[derive(Debug, Clone)]
pub struct Spectrum {
    /// Sampling interval (s).
    pub dt_s: f64,
    /// Hann-windowed samples (mean removed).
    windowed: Vec<f64>,
    /// Sum of the window weights (amplitude normalisation).
    window_sum: f64,
    /// Frequencies of the padded grid (Hz) and the tone amplitude there.
    pub frequencies_hz: Vec<f64>,
    pub amplitudes: Vec<f64>,
}

impl Spectrum {
    /// Spectrum of `x` sampled every `dt_s`; the mean is removed, the grid is
    /// zero-padded to at least four times the length.
    pub fn new(x: &[f64], dt_s: f64) -> Self {
        let n = x.len();
        let mean = if n > 0 {
            x.iter().sum::<f64>() / n as f64
        } else {
            0.0
        };
        let w: Vec<f64> = (0..n)
            .map(|k| 0.5 - 0.5 * (2.0 * PI * (k as f64 + 0.5) / n as f64).cos())
            .collect();
        let windowed: Vec<f64> = x.iter().zip(&w).map(|(v, w)| (v - mean) * w).collect();
        let window_sum: f64 = w.iter().sum();
        let padded = (4 * n).max(16).next_power_of_two();
        let mut buf: Vec<Complex64> = windowed
            .iter()
            .map(|&v| Complex64::new(v, 0.0))
            .chain(std::iter::repeat(Complex64::new(0.0, 0.0)))
            .take(padded)
            .collect();
        FftPlanner::new().plan_fft_forward(padded).process(&mut buf);
        let half = padded / 2;
        let df = 1.0 / (padded as f64 * dt_s);
        let norm = if window_sum > 0.0 {
            2.0 / window_sum
        } else {
            0.0
        };
        Self {
            dt_s,
            windowed,
            window_sum,
            frequencies_hz: (0..=half).map(|k| k as f64 * df).collect(),
            amplitudes: buf[..=half].iter().map(|c| c.norm() * norm).collect(),
        }
    }

    /// Resolution of the unpadded transform, `1 / (n dt)` (Hz).
    pub fn resolution_hz(&self) -> f64 {
        1.0 / (self.windowed.len().max(1) as f64 * self.dt_s)
    }

    /// Tone amplitude of the windowed DTFT at any frequency.
    pub fn amplitude_at(&self, f_hz: f64) -> f64 {
        if self.window_sum <= 0.0 {
            return 0.0;
        }
        let w = 2.0 * PI * f_hz * self.dt_s;
        let (s1, c1) = w.sin_cos();
        let (mut c, mut s) = (1.0, 0.0);
        let (mut re, mut im) = (0.0, 0.0);
        for &v in &self.windowed {
            re += v * c;
            im -= v * s;
            let cn = c * c1 - s * s1;
            s = s * c1 + c * s1;
            c = cn;
        }
        2.0 * re.hypot(im) / self.window_sum
    }

    /// Local maxima of the padded spectrum at or above `min_amplitude`, above
    /// `min_frequency_hz`, merged within two resolution cells (the Hann main
    /// lobe), without the sidelobes of stronger peaks, refined; strongest first.
    ///
    /// Hann's sidelobes peak at -31.5 dB 2.36 cells from their line and fall
    /// as the cube of the distance; a maximum below twice that envelope of a
    /// stronger peak is taken for its sidelobe.
    pub fn peaks(&self, min_amplitude: f64, min_frequency_hz: f64) -> Vec<Peak> {
        let a = &self.amplitudes;
        let mut raw: Vec<usize> = (1..a.len().saturating_sub(1))
            .filter(|&k| {
                a[k] >= min_amplitude
                    && a[k] >= a[k - 1]
                    && a[k] > a[k + 1]
                    && self.frequencies_hz[k] >= min_frequency_hz
            })
            .collect();
        raw.sort_by(|&i, &j| a[j].total_cmp(&a[i]));
        let cell = self.resolution_hz();
        let mut kept: Vec<usize> = Vec::new();
        for k in raw {
            let f = self.frequencies_hz[k];
            let own = kept.iter().all(|&j| {
                let d = (self.frequencies_hz[j] - f).abs() / cell;
                let sidelobe = 2.0 * 0.0266 * (2.36 / d.max(2.36)).powi(3) * a[j];
                d > 2.0 && a[k] > sidelobe
            });
            if own {
                kept.push(k);
            }
        }
        let df = self.frequencies_hz.get(1).copied().unwrap_or(0.0);
        kept.into_iter()
            .map(|k| self.refine(self.frequencies_hz[k], df))
            .collect()
    }

    /// Golden-section maximum of the DTFT magnitude within `half_width` of `f0`.
    fn refine(&self, f0: f64, half_width: f64) -> Peak {
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut lo, mut hi) = (f0 - half_width, f0 + half_width);
        let mut x1 = hi - g * (hi - lo);
        let mut x2 = lo + g * (hi - lo);
        let (mut f1, mut f2) = (self.amplitude_at(x1), self.amplitude_at(x2));
        for _ in 0..60 {
            if hi - lo <= 1e-9 * f0.abs().max(half_width) {
                break;
            }
            if f1 < f2 {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = lo + g * (hi - lo);
                f2 = self.amplitude_at(x2);
            } else {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = hi - g * (hi - lo);
                f1 = self.amplitude_at(x1);
            }
        }
        let f = 0.5 * (lo + hi);
        Peak {
            frequency_hz: f,
            amplitude: self.amplitude_at(f),
        }
    }
}

/// Complex amplitude `X` of `x` at `frequency_hz` such that
/// `x ~ Re(X e^(i Omega t))`, by projection over the samples (exact for a
/// trigonometric polynomial sampled uniformly over whole periods).
pub fn phasor(x: &[f64], t0_s: f64, dt_s: f64, frequency_hz: f64) -> Complex64 {
    let w = 2.0 * PI * frequency_hz;
    let mut acc = Complex64::new(0.0, 0.0);
    for (k, v) in x.iter().enumerate() {
        let t = t0_s + k as f64 * dt_s;
        acc += Complex64::from_polar(*v, -w * t);
    }
    acc * (2.0 / x.len().max(1) as f64)
}

/// Amplitude of the component of `x` at `frequency_hz`, demodulated over a
/// sliding window of one period of that frequency (a constant offset and the
/// double-frequency term cancel over the whole period): `(t, |z|)` at every
/// sample where the window fits.
pub fn demodulated_amplitude(
    x: &[f64],
    t0_s: f64,
    dt_s: f64,
    frequency_hz: f64,
) -> Vec<(f64, f64)> {
    let m = (1.0 / (frequency_hz * dt_s)).round() as usize;
    if m < 4 || x.len() <= m {
        return Vec::new();
    }
    let w = 2.0 * PI * frequency_hz * dt_s;
    let z: Vec<Complex64> = x
        .iter()
        .enumerate()
        .map(|(k, v)| Complex64::from_polar(2.0 * v, -w * k as f64))
        .collect();
    let mut acc: Complex64 = z[..m].iter().sum();
    let mut out = Vec::with_capacity(x.len() - m);
    for k in m..x.len() {
        out.push((
            t0_s + (k as f64 - 0.5 * (m as f64 + 1.0)) * dt_s,
            acc.norm() / m as f64,
        ));
        acc += z[k] - z[k - m];
    }
    out
}

/// Least-squares line `y = a + b x`; returns `(a, b)`.
pub fn fit_line(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len().min(y.len()) as f64;
    if n < 2.0 {
        return (y.first().copied().unwrap_or(0.0), 0.0);
    }
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
    }
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (my - b * mx, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tone_frequency_and_amplitude_are_recovered() {
        let (f, a, dt) = (41_234.5, 2.5e-6, 1.0 / (41_000.0 * 32.0));
        let x: Vec<f64> = (0..4096)
            .map(|k| a * (2.0 * PI * f * k as f64 * dt + 0.3).sin())
            .collect();
        let s = Spectrum::new(&x, dt);
        let p = s.peaks(0.01 * a, 100.0);
        assert!((p[0].frequency_hz - f).abs() < 1e-6 * f, "{:?}", p[0]);
        // Leakage of the negative-frequency image is below 1e-5 with Hann here.
        assert!((p[0].amplitude - a).abs() < 1e-5 * a, "{:?}", p[0]);
    }

    #[test]
    fn phasor_of_whole_periods_is_exact() {
        let (f, dt) = (40_000.0, 1.0 / (40_000.0 * 32.0));
        let x: Vec<f64> = (0..32 * 7)
            .map(|k| 3.0 * (2.0 * PI * f * k as f64 * dt + 0.7).cos() + 0.2)
            .collect();
        let p = phasor(&x, 0.0, dt, f);
        assert!((p.norm() - 3.0).abs() < 1e-12);
        assert!((p.arg() - 0.7).abs() < 1e-12);
    }

    #[test]
    fn demodulation_recovers_a_decaying_amplitude() {
        let (f, dt, delta) = (700.0, 1e-6, 800.0);
        let x: Vec<f64> = (0..5000)
            .map(|k| {
                let t = k as f64 * dt;
                0.4 + 0.3 * (-delta * t).exp() * (2.0 * PI * f * t + 0.2).cos()
            })
            .collect();
        let z = demodulated_amplitude(&x, 0.0, dt, f);
        let (tt, ly): (Vec<f64>, Vec<f64>) = z.iter().map(|(t, a)| (*t, a.ln())).unzip();
        let rate = fit_line(&tt, &ly).1;
        // The double-frequency term does not cancel exactly while the
        // amplitude decays: it leaves a ripple of relative size
        // x / |x + 2 pi i|, x = delta T / 2 (9 % here), in |z|, which biases
        // the log-linear fit by about 1 % over these 3.5 beat periods (measured
        // 1.04 %); 2 % bounds it.
        assert!((rate + delta).abs() < 0.02 * delta, "{rate}");
    }
}
