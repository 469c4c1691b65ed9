//! Beating: the operating pair's envelope, its modulation depth, the beat
//! frequency and the decay or growth of the beat, the side peaks about the
//! excitation in the operating coordinate.

use super::columns::Columns;
use super::spectrum::{demodulated_amplitude, fit_line, Peak, Spectrum};
use super::{amplitude, cos_coordinate, db, BeatReport, Component, TimeBase};

/// The spectrum of the operating harmonic's cos coordinate and its amplitude
/// at the drive frequency, the reference of the stator's levels.
pub(super) struct OperatingSpectrum {
    pub spectrum: Spectrum,
    pub main: f64,
}

pub(super) fn operating_spectrum(c: &Columns, time: &TimeBase, n_op: usize) -> OperatingSpectrum {
    let op_cos: Vec<f64> = c.stator.iter().map(|q| cos_coordinate(q, n_op)).collect();
    let spectrum = Spectrum::new(&op_cos, time.stator_dt_s);
    let main = spectrum.amplitude_at(time.drive.mean_hz).max(1e-300);
    OperatingSpectrum { spectrum, main }
}

/// The beat of the operating pair, from its per-period envelope
/// `envelope_m` and its per-sample amplitude.
pub(super) fn beating(
    c: &Columns,
    time: &TimeBase,
    n_op: usize,
    envelope_m: &[f64],
    operating: &OperatingSpectrum,
) -> BeatReport {
    let (emax, emin) = envelope_m
        .iter()
        .fold((0.0f64, f64::INFINITY), |(a, b), &v| (a.max(v), b.min(v)));
    let depth = if emax + emin > 0.0 {
        (emax - emin) / (emax + emin)
    } else {
        0.0
    };
    let (beat_frequency_hz, beat_rate_1_s) = if depth > 1e-3 {
        beat_of_envelope(c, time, n_op)
    } else {
        (None, None)
    };
    let window = c.stator_t[c.stator_t.len() - 1] - c.stator_t[0];
    let verdict = match beat_rate_1_s {
        _ if depth < 0.01 => "none",
        Some(r) if r * window < -0.2 => "decaying",
        Some(r) if r * window > 0.2 => "growing",
        Some(_) => "sustained",
        None => "none",
    }
    .to_string();
    BeatReport {
        modulation_depth: depth,
        beat_frequency_hz,
        beat_rate_1_s,
        verdict,
        side_peaks: side_peaks(operating, time.drive.mean_hz),
    }
}

/// The two strongest peaks of the operating coordinate beside the
/// excitation `f0` (within a quarter of it).
fn side_peaks(operating: &OperatingSpectrum, f0: f64) -> Vec<Component> {
    let (op_spec, op_main) = (&operating.spectrum, operating.main);
    op_spec
        .peaks(op_main * 1e-3, 2.5 * op_spec.resolution_hz())
        .into_iter()
        .filter(|p| {
            let d = (p.frequency_hz - f0).abs();
            d > 2.5 * op_spec.resolution_hz() && d < 0.25 * f0
        })
        .take(2)
        .map(|p| Component {
            source: "stator operating mode".into(),
            frequency_hz: p.frequency_hz,
            level_db: db(p.amplitude / op_main),
        })
        .collect()
}

/// The beat frequency (the envelope's strongest peak below half the drive)
/// and the rate of the beat's amplitude, from the per-sample envelope of
/// the operating pair; none from fewer than 64 samples.
fn beat_of_envelope(c: &Columns, time: &TimeBase, n_op: usize) -> (Option<f64>, Option<f64>) {
    let env_samples: Vec<f64> = c.stator.iter().map(|q| amplitude(q, n_op)).collect();
    if env_samples.len() < 64 {
        return (None, None);
    }
    let (dt, f0) = (time.stator_dt_s, time.drive.mean_hz);
    let env_spec = Spectrum::new(&env_samples, dt);
    let beat: Option<Peak> = env_spec
        .peaks(0.0, 1.5 * env_spec.resolution_hz())
        .into_iter()
        .find(|p| p.frequency_hz < 0.5 * f0);
    // Rate of the beat's amplitude: the envelope demodulated at the beat
    // frequency over one beat period, log-linear fit.
    let rate = beat.and_then(|p| {
        let z = demodulated_amplitude(&env_samples, c.stator_t[0], dt, p.frequency_hz);
        let (x, y): (Vec<f64>, Vec<f64>) = z
            .into_iter()
            .filter(|(_, a)| *a > 0.0)
            .map(|(t, a)| (t, a.ln()))
            .unzip();
        (x.len() >= 8).then(|| fit_line(&x, &y).1)
    });
    (beat.map(|p| p.frequency_hz), rate)
}
