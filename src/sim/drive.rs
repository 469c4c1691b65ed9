//! Excitation and load: the two phase voltages (phase-continuous when the
//! frequency changes) and schedules of steps and linear ramps.

use std::f64::consts::PI;

pub use crate::scenario::schedule::Signal;
pub use crate::scenario::{Quantity, ScheduleEntry};

/// Time shape of the phase voltages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DriveWaveform {
    /// `sin` and `cos`.
    #[default]
    Sine,
    /// Band-limited square wave of the same amplitude, phase and frequency:
    /// `(4/pi) sum_{odd n <= max_harmonic} sin(n x)/n`. An ideal square wave
    /// would charge the clamped capacitance impulsively (infinite power); the
    /// truncation stands for the driver's finite rise time.
    Square { max_harmonic: u32 },
}

/// The two phase voltages `V_A = A(t) s(phi)`, `V_B = B(t) s(phi + dphi(t) + pi/2)`
/// with `phi(t) = phi(0) + 2 pi integral f dt`, so the phase is continuous when the
/// frequency changes; `s = sin` for the sine drive (`V_B = B cos(phi + dphi)`) or
/// the band-limited square wave.
#[derive(Debug, Clone)]
pub struct Excitation {
    pub frequency_hz: Signal,
    pub voltage_a_v: Signal,
    pub voltage_b_v: Signal,
    pub phase_deg: Signal,
    /// `phi(0)`, the phase at switch-on (rad).
    pub start_phase_rad: f64,
    pub waveform: DriveWaveform,
}

/// Voltages and their rates at one time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Voltages {
    pub a_v: f64,
    pub b_v: f64,
    pub a_rate_v_s: f64,
    pub b_rate_v_s: f64,
    pub frequency_hz: f64,
    pub phase_rad: f64,
}

impl Excitation {
    pub fn at(&self, t: f64) -> Voltages {
        let f = self.frequency_hz.value(t);
        let omega = 2.0 * PI * f;
        let phi = self.start_phase_rad + 2.0 * PI * self.frequency_hz.integral(t);
        let dphi = self.phase_deg.value(t).to_radians();
        let dphi_rate = self.phase_deg.rate(t).to_radians();
        let (a, b) = (self.voltage_a_v.value(t), self.voltage_b_v.value(t));
        let (a_rate, b_rate) = (self.voltage_a_v.rate(t), self.voltage_b_v.rate(t));
        match self.waveform {
            DriveWaveform::Sine => {
                let (sa, ca) = phi.sin_cos();
                let (sb, cb) = (phi + dphi).sin_cos();
                Voltages {
                    a_v: a * sa,
                    b_v: b * cb,
                    a_rate_v_s: a_rate * sa + a * omega * ca,
                    b_rate_v_s: b_rate * cb - b * (omega + dphi_rate) * sb,
                    frequency_hz: f,
                    phase_rad: phi,
                }
            }
            DriveWaveform::Square { max_harmonic } => {
                // B's square wave is that of cos(phi + dphi) = sin(phi + dphi + pi/2).
                let (sa, da) = square_wave(phi, max_harmonic);
                let (sb, db) = square_wave(phi + dphi + 0.5 * PI, max_harmonic);
                Voltages {
                    a_v: a * sa,
                    b_v: b * sb,
                    a_rate_v_s: a_rate * sa + a * omega * da,
                    b_rate_v_s: b_rate * sb + b * (omega + dphi_rate) * db,
                    frequency_hz: f,
                    phase_rad: phi,
                }
            }
        }
    }
}

/// The band-limited unit square wave `s(x) = (4/pi) sum_{odd n <= n_max} sin(n x)/n`
/// and its derivative `s'(x) = (4/pi) sum cos(n x)`, by the angle-addition
/// recurrence (two trigonometric calls, no allocation).
#[inline]
pub fn square_wave(x: f64, n_max: u32) -> (f64, f64) {
    let (s1, c1) = x.sin_cos();
    // Step 2x: sin 2x, cos 2x.
    let (s2, c2) = (2.0 * s1 * c1, 1.0 - 2.0 * s1 * s1);
    let (mut s, mut c) = (s1, c1);
    let (mut value, mut slope) = (0.0, 0.0);
    for n in (1..=n_max).step_by(2) {
        value += s / n as f64;
        slope += c;
        (s, c) = (s * c2 + c * s2, c * c2 - s * s2);
    }
    let k = 4.0 / PI;
    (k * value, k * slope)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_and_step_signal() {
        let e = [
            ScheduleEntry {
                time_s: 1.0,
                quantity: Quantity::FrequencyHz,
                value: 3.0,
                ramp_s: 1.0,
            },
            ScheduleEntry {
                time_s: 3.0,
                quantity: Quantity::FrequencyHz,
                value: 5.0,
                ramp_s: 0.0,
            },
        ];
        let s = Signal::from_schedule(1.0, Quantity::FrequencyHz, &e);
        assert_eq!(s.value(0.5), 1.0);
        assert_eq!(s.value(1.5), 2.0);
        assert_eq!(s.value(2.5), 3.0);
        assert_eq!(s.value(3.5), 5.0);
        assert_eq!(s.rate(1.5), 2.0);
        // integral: 1 + (1+3)/2 + 3 + 5 * 0.5
        assert!((s.integral(3.5) - (1.0 + 2.0 + 3.0 + 2.5)).abs() < 1e-14);
    }

    #[test]
    fn phase_is_continuous_across_a_frequency_step() {
        let e = [ScheduleEntry {
            time_s: 1e-3,
            quantity: Quantity::FrequencyHz,
            value: 41e3,
            ramp_s: 0.0,
        }];
        let x = Excitation {
            frequency_hz: Signal::from_schedule(40e3, Quantity::FrequencyHz, &e),
            voltage_a_v: Signal::constant(100.0),
            voltage_b_v: Signal::constant(100.0),
            phase_deg: Signal::constant(0.0),
            start_phase_rad: 0.0,
            waveform: DriveWaveform::Sine,
        };
        let before = x.at(1e-3 - 1e-12);
        let after = x.at(1e-3 + 1e-12);
        assert!((after.phase_rad - before.phase_rad).abs() < 1e-6);
        assert!((after.a_v - before.a_v).abs() < 1e-3);
    }

    fn constant_excitation(f: f64, a: f64, b: f64, waveform: DriveWaveform) -> Excitation {
        Excitation {
            frequency_hz: Signal::constant(f),
            voltage_a_v: Signal::constant(a),
            voltage_b_v: Signal::constant(b),
            phase_deg: Signal::constant(0.0),
            start_phase_rad: 0.3,
            waveform,
        }
    }

    #[test]
    fn square_drive_has_the_odd_harmonics_up_to_the_cut() {
        // Trapezoid quadrature over one period is exact for trigonometric
        // polynomials of degree < M: V_A has degree n_max, the test functions
        // degree <= n_max + 6, so M = 128 samples give the Fourier
        // coefficients to rounding.
        let (f, a) = (40e3, 100.0);
        for n_max in [1_u32, 9, 25] {
            let x = constant_excitation(
                f,
                a,
                a,
                DriveWaveform::Square {
                    max_harmonic: n_max,
                },
            );
            let m = 128;
            let period = 1.0 / f;
            let samples: Vec<(f64, f64)> = (0..m)
                .map(|k| {
                    let v = x.at(k as f64 * period / m as f64);
                    (v.phase_rad, v.a_v)
                })
                .collect();
            for n in 1..=n_max + 6 {
                let project = |g: fn(f64) -> f64| {
                    2.0 / m as f64
                        * samples
                            .iter()
                            .map(|&(phi, v)| v * g(n as f64 * phi))
                            .sum::<f64>()
                };
                let sin_part = project(f64::sin);
                let cos_part = project(f64::cos);
                let expected = if n % 2 == 1 && n <= n_max {
                    a * 4.0 / (PI * n as f64)
                } else {
                    0.0
                };
                let scale = if expected != 0.0 { expected } else { a };
                assert!(
                    (sin_part - expected).abs() <= 1e-12 * scale,
                    "n_max {n_max}, n {n}: {sin_part} vs {expected}"
                );
                assert!(
                    cos_part.abs() <= 1e-12 * a,
                    "n_max {n_max}, n {n}: cos {cos_part}"
                );
            }
        }
    }

    #[test]
    fn drive_rates_are_the_time_derivatives() {
        // Every schedule rate active at once: frequency, both amplitudes and the
        // phase ramp linearly over [0, 1 ms].
        let ramp = |q: Quantity, v: f64| ScheduleEntry {
            time_s: 0.0,
            quantity: q,
            value: v,
            ramp_s: 1e-3,
        };
        let e = [
            ramp(Quantity::FrequencyHz, 44e3),
            ramp(Quantity::VoltageAV, 150.0),
            ramp(Quantity::VoltageBV, 60.0),
            ramp(Quantity::PhaseDeg, 40.0),
        ];
        let (n_max, h) = (9_u32, 1e-10);
        for waveform in [
            DriveWaveform::Sine,
            DriveWaveform::Square {
                max_harmonic: n_max,
            },
        ] {
            let x = Excitation {
                frequency_hz: Signal::from_schedule(40e3, Quantity::FrequencyHz, &e),
                voltage_a_v: Signal::from_schedule(100.0, Quantity::VoltageAV, &e),
                voltage_b_v: Signal::from_schedule(80.0, Quantity::VoltageBV, &e),
                phase_deg: Signal::from_schedule(-20.0, Quantity::PhaseDeg, &e),
                start_phase_rad: 0.7,
                waveform,
            };
            // Bounds of |s'|, |s''|, |s'''| of the unit wave: (4/pi) sum n^(k-1)
            // over the odd n kept (1 for the sine).
            let (k1, k2, k3) = match waveform {
                DriveWaveform::Sine => (1.0, 1.0, 1.0),
                DriveWaveform::Square { max_harmonic } => {
                    let sum = |p: i32| {
                        4.0 / PI
                            * (1..=max_harmonic)
                                .step_by(2)
                                .map(|n| (n as f64).powi(p))
                                .sum::<f64>()
                    };
                    (sum(0), sum(1), sum(2))
                }
            };
            for k in 1..20 {
                let t = k as f64 * 5e-5;
                let v = x.at(t);
                let fd_a = (x.at(t + h).a_v - x.at(t - h).a_v) / (2.0 * h);
                let fd_b = (x.at(t + h).b_v - x.at(t - h).b_v) / (2.0 * h);
                // V = A s(psi) with A linear, psi' = W linear in t:
                // V''' = 3 A' s'' W^2 + 3 A' s' W' + A s''' W^3 + 3 A s'' W W',
                // and the central difference errs by h^2 |V'''| / 6 (+ O(h^4)).
                let w_rate = 2.0 * PI * x.frequency_hz.rate(t);
                let omega = 2.0 * PI * x.frequency_hz.value(t);
                let bound = |amp: f64, amp_rate: f64, w: f64| {
                    let v3 = 3.0 * amp_rate.abs() * (k2 * w * w + k1 * w_rate.abs())
                        + amp * (k3 * w.powi(3) + 3.0 * k2 * w * w_rate.abs());
                    // Rounding: the phase (~|phi| ulp) enters with slope A k1,
                    // the recurrence adds ~1 ulp per harmonic; the difference of
                    // two evaluations is divided by 2h.
                    let rounding =
                        16.0 * f64::EPSILON * amp * k1 * (1.0 + v.phase_rad.abs() + n_max as f64);
                    h * h / 6.0 * v3 + rounding / h
                };
                let (a, a_rate) = (x.voltage_a_v.value(t), x.voltage_a_v.rate(t));
                let (b, b_rate) = (x.voltage_b_v.value(t), x.voltage_b_v.rate(t));
                let w_b = omega + x.phase_deg.rate(t).to_radians();
                let (tol_a, tol_b) = (bound(a, a_rate, omega), bound(b, b_rate, w_b));
                assert!(
                    (fd_a - v.a_rate_v_s).abs() <= tol_a,
                    "{waveform:?} t {t}: A rate {} vs difference {fd_a} (tol {tol_a})",
                    v.a_rate_v_s
                );
                assert!(
                    (fd_b - v.b_rate_v_s).abs() <= tol_b,
                    "{waveform:?} t {t}: B rate {} vs difference {fd_b} (tol {tol_b})",
                    v.b_rate_v_s
                );
                // The tolerance is a small fraction of the rate's scale.
                assert!(tol_a < 1e-6 * a * omega * k1, "{tol_a}");
            }
        }
    }

    #[test]
    fn square_phase_b_is_phase_a_a_quarter_period_later() {
        let (f, a) = (41e3, 120.0);
        let x = constant_excitation(f, a, a, DriveWaveform::Square { max_harmonic: 9 });
        let quarter = 0.25 / f;
        let omega = 2.0 * PI * f;
        for k in 0..64 {
            let t = k as f64 * 1.3e-6;
            let (now, later) = (x.at(t), x.at(t + quarter));
            assert!(
                (now.b_v - later.a_v).abs() <= 1e-12 * a,
                "t {t}: V_B {} vs V_A(t + T/4) {}",
                now.b_v,
                later.a_v
            );
            assert!(
                (now.b_rate_v_s - later.a_rate_v_s).abs() <= 1e-12 * a * omega,
                "t {t}: rates {} vs {}",
                now.b_rate_v_s,
                later.a_rate_v_s
            );
        }
    }
}
