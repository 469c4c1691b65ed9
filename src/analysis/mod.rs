//! `usm analyze`: what a recorded run shows (seed Chapter 4's questions).
//!
//! One streaming pass over the MCAP file keeps only the numeric columns of the
//! analysis window; then, over that window:
//! - modal content: every stator and rotor harmonic's amplitude per
//!   excitation period (largest `sqrt(cos^2 + sin^2)` in the period), which
//!   harmonics grow, their fitted exponential rate, dominant frequency and when
//!   they exceed a fraction of the operating amplitude;
//! - beating: the operating pair's envelope, its modulation depth, beat
//!   frequency, side peaks around the excitation, decay rate of the beat;
//! - squeal: spectral components above a threshold that are not multiples of
//!   the excitation frequency, in the stator modes, the probes and the currents;
//! - settling of speed, torque and operating amplitude;
//! - means and fluctuations of speed and torque, active input power (seed
//!   2.106 / 4.7), output power, efficiency, reactive power (2.109) and its
//!   fundamental (2.111), fundamental admittances (2.98), current phase
//!   deviation (4.11).

mod beating;
mod columns;
mod components;
mod electrical;
mod growth;
mod settling;
pub mod spectrum;
mod text;

use std::ops::Range;
use std::path::Path;

use serde::Serialize;

pub use growth::GROWTH_FLOOR_FRACTION;

use crate::record::RecordError;

/// What to analyse and the thresholds of the verdicts.
#[derive(Debug, Clone)]
pub struct AnalysisOptions {
    /// Window (s); `None`: from the first / to the last sample.
    pub from_s: Option<f64>,
    pub to_s: Option<f64>,
    /// Squeal: components above this level relative to the signal's main
    /// peak (dB) that are not multiples of the excitation frequency.
    pub squeal_threshold_db: f64,
    /// A harmonic "exceeds" when its amplitude passes this fraction of the
    /// operating amplitude.
    pub exceed_fraction: f64,
    /// Settled from the first period after which the per-period mean varies
    /// by less than this fraction of its scale, over at least
    /// `settle_periods` periods.
    pub settle_tolerance: f64,
    pub settle_periods: usize,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        Self {
            from_s: None,
            to_s: None,
            squeal_threshold_db: -40.0,
            exceed_fraction: 0.1,
            settle_tolerance: 0.01,
            settle_periods: 10,
        }
    }
}

/// Where a growing harmonic's energy comes from (`output.harmonic_powers`):
/// over its growth window, the stator's and rotor's harmonic `j` together
/// (the layer couples them; their mutual exchange cancels), each power as a
/// rate `sum P / (2 sum E)` over the samples, so the parts add up to the
/// energy-weighted growth rate.
#[derive(Debug, Clone, Serialize)]
pub struct GrowthLedger {
    pub harmonic: usize,
    pub from_s: f64,
    pub to_s: f64,
    pub normal_elastic_1_s: f64,
    pub normal_viscous_1_s: f64,
    pub tangential_1_s: f64,
    pub damping_1_s: f64,
    /// Half the fitted rate of the pair's energy (an amplitude rate).
    pub energy_rate_1_s: f64,
    /// `(E(to) - E(from) - integral of the powers) / (E(to) - E(from))`,
    /// the integral by the trapezoid rule on the samples.
    pub closure: f64,
}

/// Amplitude history and verdict of one harmonic.
#[derive(Debug, Clone, Serialize)]
pub struct HarmonicReport {
    pub body: &'static str,
    pub harmonic: usize,
    /// Amplitude in the first and last period of the window, and the largest (m).
    pub first_m: f64,
    pub last_m: f64,
    pub max_m: f64,
    /// Fitted exponential rate over the window (1/s; negative: decays).
    pub rate_1_s: f64,
    /// Whether it grows by more than a decade inside the window, with the rate
    /// fitted on that growth, its dominant frequency and when it passes the
    /// stated fraction of the operating amplitude.
    pub grows: bool,
    /// The operating wave's family (wave number a multiple of the operating
    /// one, stator or rotor): driven at multiples of the drive, so its rise is
    /// the forced response building up, not a parasitic mode.
    pub driven: bool,
    pub growth_rate_1_s: Option<f64>,
    /// Period end times bounding the stretch the growth rate is fitted on.
    pub growth_from_s: Option<f64>,
    pub growth_to_s: Option<f64>,
    pub frequency_hz: Option<f64>,
    pub exceeds_at_s: Option<f64>,
    /// Amplitude per excitation period (period end times in
    /// [`Report::period_end_s`]).
    #[serde(skip)]
    pub per_period_m: Vec<f64>,
}

/// A spectral peak of one signal.
#[derive(Debug, Clone, Serialize)]
pub struct Component {
    pub source: String,
    pub frequency_hz: f64,
    /// Level relative to the main peak of that source (dB).
    pub level_db: f64,
}

/// What a spectral component is locked to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ComponentClass {
    /// A multiple `n f_drive` of the drive.
    Harmonic,
    /// A side band of the beat, `n f_drive + k f_beat` (k != 0).
    SideBand,
    /// Locked to neither: sub-harmonic or parasitic vibration.
    Squeal,
}

/// One spectral component, seen in one or more signals.
#[derive(Debug, Clone, Serialize)]
pub struct SpectralComponent {
    pub class: ComponentClass,
    /// Frequency of its strongest appearance (Hz).
    pub frequency_hz: f64,
    /// Its largest level, each signal's relative to that signal's main peak (dB).
    pub level_db: f64,
    /// The nearest multiple `n` of the drive, and for a side band the beat
    /// order `k` in `n f_drive + k f_beat`.
    pub drive_order: u32,
    pub beat_order: Option<i32>,
    /// The signals it appears in, strongest first.
    pub sources: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct BeatReport {
    /// `(max - min) / (max + min)` of the per-period operating envelope.
    pub modulation_depth: f64,
    pub beat_frequency_hz: Option<f64>,
    /// Exponential rate of the beat's amplitude (1/s; negative: decays).
    pub beat_rate_1_s: Option<f64>,
    /// `sustained`, `decaying`, `growing` or `none`.
    pub verdict: String,
    /// Side peaks around the excitation in the operating coordinate.
    pub side_peaks: Vec<Component>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Settling {
    pub quantity: &'static str,
    pub settled: bool,
    pub from_s: Option<f64>,
    /// Spread of the per-period mean after `from_s`, relative to its scale.
    pub spread: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Electrode {
    pub name: &'static str,
    pub voltage_amplitude_v: f64,
    pub current_amplitude_a: f64,
    /// Fundamental admittance (2.98): `|I1| / |V1|` and the phase of the current
    /// fundamental relative to the voltage's (degrees).
    pub admittance_s: f64,
    pub admittance_phase_deg: f64,
    /// Phase of the current in the seed's convention (4.10): `I_A = I sin(Omega t + alpha_A)`,
    /// `I_B = I cos(Omega t + alpha_B)` (degrees).
    pub current_phase_deg: f64,
    pub active_power_w: f64,
    pub apparent_power_va: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub file: String,
    pub status: String,
    /// Set when the file ends early (killed writer): what was read, and where it ended.
    pub truncated: Option<String>,
    pub from_s: f64,
    pub to_s: f64,
    pub excitation_frequency_hz: f64,
    /// Strongest spectral peak of the operating coordinate (measured, Hz).
    pub operating_peak_hz: Option<f64>,
    pub periods: usize,
    pub notes: Vec<String>,
    pub operating_harmonic: usize,
    /// The fraction of the operating amplitude that `exceeds_at_s` refers to.
    pub exceed_fraction: f64,
    pub mean_speed_rpm: f64,
    pub speed_std_rpm: f64,
    pub mean_torque_nm: f64,
    pub torque_std_nm: f64,
    pub input_power_w: f64,
    pub output_power_w: f64,
    pub efficiency: f64,
    pub reactive_power_var: f64,
    pub fundamental_reactive_power_var: f64,
    pub current_phase_deviation_deg: f64,
    pub electrodes: Vec<Electrode>,
    pub harmonics: Vec<HarmonicReport>,
    pub beating: BeatReport,
    /// Components locked to neither the drive nor the beat (one per frequency).
    pub squeal: Vec<SpectralComponent>,
    /// Side bands of a detected beat, `n f_drive + k f_beat`.
    pub side_bands: Vec<SpectralComponent>,
    pub settling: Vec<Settling>,
    /// Where the growing harmonics' energy comes from (with `/harmonic_power`).
    pub growth_ledger: Vec<GrowthLedger>,
    /// Period end times of the per-period series (s).
    #[serde(skip)]
    pub period_end_s: Vec<f64>,
    /// Operating envelope per period (m).
    #[serde(skip)]
    pub envelope_m: Vec<f64>,
    /// Spectra for plots and `--write`: name, frequencies (Hz), level (dB re main peak).
    #[serde(skip)]
    pub spectra: Vec<(String, Vec<f64>, Vec<f64>)>,
}

/// The window's time base: the stator's sampling interval, the drive's
/// frequency band and the excitation periods of the per-period series.
struct TimeBase {
    stator_dt_s: f64,
    drive: DriveBand,
    period_s: f64,
    /// The stator samples' whole periods and their end times (s).
    groups: Vec<Range<usize>>,
    ends_s: Vec<f64>,
}

/// The time base of the stator samples; a note when the drive frequency
/// varies in the window.
fn time_base(c: &columns::Columns, notes: &mut Vec<String>) -> Result<TimeBase, String> {
    let dt = sampling_interval(&c.stator_t, "/stator/modes")?;
    let (f0, _) = mean_std(&c.freq);
    let (fmin, fmax) = c
        .freq
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if fmax - fmin > 1e-3 * f0 {
        notes.push(format!(
            "the excitation frequency varies in the window ({:.1} to {:.1} Hz): fundamentals and multiples use the mean {:.1} Hz",
            fmin, fmax, f0
        ));
    }
    let period = 1.0 / f0;
    let (groups, ends) = periods(&c.stator_t, period);
    Ok(TimeBase {
        stator_dt_s: dt,
        drive: DriveBand {
            mean_hz: f0,
            min_hz: fmin,
            max_hz: fmax,
        },
        period_s: period,
        groups,
        ends_s: ends,
    })
}

/// Analyses `path` over the window of `o`: the recording, its time base,
/// then each phenomenon in turn (growth, beating, spectral components,
/// settling, electrical figures).
pub fn analyze(path: &Path, o: &AnalysisOptions) -> Result<Report, String> {
    let recording = columns::read_recording(path, o)?;
    let (c, n_op) = (&recording.columns, recording.operating_harmonic);
    let mut notes = Vec::new();
    let time = time_base(c, &mut notes)?;
    let modal = growth::modal_content(c, &time, n_op, o);
    let growth_ledger = growth::growth_ledgers(c, &modal.harmonics);
    let operating = beating::operating_spectrum(c, &time, n_op);
    let beating = beating::beating(c, &time, n_op, &modal.operating_envelope_m, &operating);
    let electrical_dt_s = sampling_interval(&c.elec_t, "/electrical")?;
    let spectral = components::spectral_content(
        c,
        &time,
        &modal.harmonics,
        &operating,
        &beating,
        electrical_dt_s,
        o,
    );
    let (mean_speed_rpm, speed_std_rpm) = mean_std(&c.speed);
    let (mean_torque_nm, torque_std_nm) = mean_std(&c.torque);
    let settling = settling::settled_quantities(c, &time, &modal.operating_envelope_m, o);
    let electrical = electrical::electrical_figures(path, c, &time, electrical_dt_s)?;
    Ok(Report {
        file: path.display().to_string(),
        status: recording.status,
        truncated: recording.truncated,
        from_s: c.stator_t[0],
        to_s: c.stator_t[c.stator_t.len() - 1],
        excitation_frequency_hz: time.drive.mean_hz,
        operating_peak_hz: operating
            .spectrum
            .peaks(0.0, 0.0)
            .first()
            .map(|p| p.frequency_hz),
        periods: time.groups.len(),
        notes,
        operating_harmonic: n_op,
        exceed_fraction: o.exceed_fraction,
        mean_speed_rpm,
        speed_std_rpm,
        mean_torque_nm,
        torque_std_nm,
        input_power_w: electrical.input_power_w(),
        output_power_w: electrical.output_power_w,
        efficiency: electrical.efficiency(),
        reactive_power_var: electrical.reactive_power_var(),
        fundamental_reactive_power_var: electrical.fundamental_reactive_power_var(),
        current_phase_deviation_deg: electrical.current_phase_deviation_deg(),
        electrodes: electrical.electrodes,
        harmonics: modal.harmonics,
        beating,
        squeal: spectral.squeal,
        side_bands: spectral.side_bands,
        settling,
        growth_ledger,
        period_end_s: time.ends_s,
        envelope_m: modal.operating_envelope_m,
        spectra: spectral.spectra,
    })
}

/// Uniform sampling interval of `t` (s), or an error naming the topic.
fn sampling_interval(t: &[f64], topic: &str) -> Result<f64, String> {
    if t.len() < 8 {
        return Err(format!(
            "{topic}: {} samples in the window; usm analyze needs at least 8",
            t.len()
        ));
    }
    Ok((t[t.len() - 1] - t[0]) / (t.len() - 1) as f64)
}

/// Per-period groups of sample indices and their end times (s): period `k`
/// covers `[t0 + k T, t0 + (k + 1) T)`, `t0` the window's first sample; only
/// whole periods. Per-period series are labelled with the period's end
/// `t0 + (k + 1) T`.
fn periods(t: &[f64], period_s: f64) -> (Vec<Range<usize>>, Vec<f64>) {
    let groups = period_groups(t, period_s);
    let ends = (0..groups.len())
        .map(|k| t[0] + (k + 1) as f64 * period_s)
        .collect();
    (groups, ends)
}

fn period_groups(t: &[f64], period_s: f64) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    if t.is_empty() || period_s <= 0.0 {
        return out;
    }
    let t0 = t[0];
    let mut start = 0;
    let mut k = 1.0;
    for (i, &ti) in t.iter().enumerate() {
        // Half a sample's tolerance against rounding of the recorded times.
        if ti >= t0 + k * period_s - 1e-12 {
            out.push(start..i);
            start = i;
            k += 1.0;
        }
    }
    out
}

fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n;
    (m, v.sqrt())
}

fn db(ratio: f64) -> f64 {
    20.0 * ratio.max(1e-300).log10()
}

/// The drive's frequency over the analysis window: its mean and its range
/// (a schedule may sweep it).
#[derive(Debug, Clone, Copy)]
struct DriveBand {
    mean_hz: f64,
    min_hz: f64,
    max_hz: f64,
}

/// Harmonic `j`'s cos coordinate and amplitude `sqrt(cos^2 + sin^2)` in one
/// coefficient row (0 where the row is shorter).
fn cos_coordinate(q: &[f64], j: usize) -> f64 {
    q.get(2 * j - 1).copied().unwrap_or(0.0)
}

fn amplitude(q: &[f64], j: usize) -> f64 {
    cos_coordinate(q, j).hypot(q.get(2 * j).copied().unwrap_or(0.0))
}

/// Writes the report's series as MCAP topics for Foxglove's Plot panel:
/// `/analysis/harmonics` and `/analysis/envelope` per excitation period (at
/// the period's end time), `/analysis/spectrum` one message per spectrum
/// (frequency and level arrays; plot them against the array index or the
/// frequency path), and the report itself as the `report.json` attachment.
pub fn write_mcap(report: &Report, out: &Path) -> Result<(), String> {
    use crate::record::{Recorder, RecorderOptions, RunStatus};
    use serde_json::json;
    let e = |e: RecordError| e.to_string();
    if let Some(dir) = out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)
                .map_err(|err| format!("cannot create {}: {err}", dir.display()))?;
        }
    }
    let mut rec = Recorder::create(out, RecorderOptions::default()).map_err(e)?;
    let arr = json!({"type": "array", "items": {"type": "number"}});
    let num = json!({"type": "number"});
    let harm = rec
        .add_channel(
            "/analysis/harmonics",
            "usm.HarmonicAmplitudes",
            &json!({"title": "usm.HarmonicAmplitudes", "type": "object",
                "properties": {"stator_m": arr, "rotor_m": arr}}),
        )
        .map_err(e)?;
    let env = rec
        .add_channel(
            "/analysis/envelope",
            "usm.Envelope",
            &json!({"title": "usm.Envelope", "type": "object",
                "properties": {"operating_envelope_m": num}}),
        )
        .map_err(e)?;
    let spec = rec
        .add_channel(
            "/analysis/spectrum",
            "usm.Spectrum",
            &json!({"title": "usm.Spectrum", "type": "object",
                "properties": {"source": {"type": "string"}, "frequency_hz": arr, "level_db": arr}}),
        )
        .map_err(e)?;
    rec.add_attachment(
        "report.json",
        "application/json",
        serde_json::to_string_pretty(report)
            .expect("serialises")
            .as_bytes(),
    )
    .map_err(e)?;
    let ns = |t: f64| (t.max(0.0) * 1e9).round() as u64;
    for (k, t) in report.period_end_s.iter().enumerate() {
        let pick = |body: &str| -> Vec<f64> {
            report
                .harmonics
                .iter()
                .filter(|h| h.body == body)
                .map(|h| h.per_period_m.get(k).copied().unwrap_or(f64::NAN))
                .collect()
        };
        rec.write_json(
            harm,
            ns(*t),
            &json!({"stator_m": pick("stator"), "rotor_m": pick("rotor")}),
        )
        .map_err(e)?;
        rec.write_json(
            env,
            ns(*t),
            &json!({"operating_envelope_m": report.envelope_m.get(k).copied().unwrap_or(f64::NAN)}),
        )
        .map_err(e)?;
    }
    for (name, f, l) in &report.spectra {
        // JSON has no -inf: levels are floored at -400 dB.
        let l: Vec<f64> = l.iter().map(|v| v.max(-400.0)).collect();
        rec.write_json(
            spec,
            ns(report.to_s),
            &json!({"source": name, "frequency_hz": f, "level_db": l}),
        )
        .map_err(e)?;
    }
    rec.finish(RunStatus::Completed).map_err(e)?;
    Ok(())
}
