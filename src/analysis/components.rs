//! Spectral components of the stator modes, the probe and the currents:
//! harmonics of the drive, side bands of a detected beat, squeal.

use super::beating::OperatingSpectrum;
use super::columns::Columns;
use super::spectrum::Spectrum;
use super::{
    cos_coordinate, db, AnalysisOptions, BeatReport, ComponentClass, DriveBand, HarmonicReport,
    SpectralComponent, TimeBase,
};

/// Spectrum for plots and `--write`: name, frequencies (Hz), level (dB re main peak).
pub(super) type LevelSpectrum = (String, Vec<f64>, Vec<f64>);

/// The window's side bands and squeal, and the spectra kept for plots.
pub(super) struct SpectralContent {
    pub side_bands: Vec<SpectralComponent>,
    pub squeal: Vec<SpectralComponent>,
    pub spectra: Vec<LevelSpectrum>,
}

/// The peaks of every stator harmonic, the first probe and both currents
/// (`electrical_dt_s` their sampling interval), merged into components and
/// classified against the drive and the beat.
pub(super) fn spectral_content(
    c: &Columns,
    time: &TimeBase,
    harmonics: &[HarmonicReport],
    operating: &OperatingSpectrum,
    beating: &BeatReport,
    electrical_dt_s: f64,
    o: &AnalysisOptions,
) -> SpectralContent {
    let (dt, f0, op_main) = (time.stator_dt_s, time.drive.mean_hz, operating.main);
    let mut spectra = vec![spectrum_db(
        "stator operating mode",
        &operating.spectrum,
        op_main,
    )];
    let mut peaks = Vec::new();
    if op_main > 1e-299 {
        for h in harmonics.iter().filter(|h| h.body == "stator") {
            let x: Vec<f64> = c
                .stator
                .iter()
                .map(|q| cos_coordinate(q, h.harmonic))
                .collect();
            let s = Spectrum::new(&x, dt);
            peaks.extend(sourced_peaks(
                &format!("stator harmonic {}", h.harmonic),
                &s,
                op_main,
                o.squeal_threshold_db,
            ));
        }
    }
    if c.probe.len() >= 8 {
        let s = Spectrum::new(&c.probe, dt);
        let main = s.amplitude_at(f0).max(1e-300);
        peaks.extend(sourced_peaks(
            "probe 1 stator displacement",
            &s,
            main,
            o.squeal_threshold_db,
        ));
        spectra.push(spectrum_db("probe 1 stator displacement", &s, main));
    }
    for (name, x) in [("current A", &c.ia), ("current B", &c.ib)] {
        let s = Spectrum::new(x, electrical_dt_s);
        let main = s.amplitude_at(f0).max(1e-300);
        peaks.extend(sourced_peaks(name, &s, main, o.squeal_threshold_db));
        if name == "current A" {
            spectra.push(spectrum_db(name, &s, main));
        }
    }
    let beat_for_bands = beating
        .beat_frequency_hz
        .filter(|_| beating.verdict != "none");
    let (side_bands, squeal): (Vec<_>, Vec<_>) =
        spectral_components(peaks, time.drive, beat_for_bands)
            .into_iter()
            .partition(|c| c.class == ComponentClass::SideBand);
    SpectralContent {
        side_bands,
        squeal,
        spectra,
    }
}

fn spectrum_db(name: &str, s: &Spectrum, main: f64) -> LevelSpectrum {
    (
        name.to_string(),
        s.frequencies_hz.clone(),
        s.amplitudes.iter().map(|a| db(a / main)).collect(),
    )
}

/// A peak of one signal with the frequency tolerance of that signal's spectrum.
#[derive(Debug, Clone)]
struct SourcedPeak {
    source: String,
    frequency_hz: f64,
    level_db: f64,
    /// The spectrum's resolution `1 / (n dt)` (Hz).
    resolution_hz: f64,
}

/// Peaks below this many resolutions lie in the window's main lobe about
/// zero frequency (Hann: two resolutions on each side) and are not reported.
const LOWEST_PEAK_RESOLUTIONS: f64 = 2.5;

/// Peaks of `s` above `threshold_db` re `main`, away from zero frequency.
fn sourced_peaks(source: &str, s: &Spectrum, main: f64, threshold_db: f64) -> Vec<SourcedPeak> {
    let resolution_hz = s.resolution_hz();
    s.peaks(
        main * 10f64.powf(threshold_db / 20.0),
        LOWEST_PEAK_RESOLUTIONS * resolution_hz,
    )
    .into_iter()
    .map(|p| SourcedPeak {
        source: source.to_string(),
        frequency_hz: p.frequency_hz,
        level_db: db(p.amplitude / main),
        resolution_hz,
    })
    .collect()
}

/// Classifies a frequency against the drive and the beat `fb`: `(class, n,
/// k)`. A harmonic lies within one resolution (or 1e-3 of the drive) of
/// `n f` for a drive frequency `f` the window holds (n >= 1): a refined
/// peak of a steady tone lies far closer than that, and a beat's first side
/// bands may lie within two resolutions of the carrier. A side band within one
/// resolution of `n f0 + k fb` (`f0` the mean drive) with `0 < |k| fb < f0 / 2`
/// (so the combs of neighbouring multiples do not overlap; the chain rule of
/// [`spectral_components`] then keeps only orders reached from the carrier);
/// the rest is squeal.
fn classify(
    f: f64,
    resolution_hz: f64,
    drive: DriveBand,
    beat_hz: Option<f64>,
) -> (ComponentClass, u32, Option<i32>) {
    let f0 = drive.mean_hz;
    let n = (f / f0).round().max(0.0);
    let harmonic_tol = resolution_hz.max(1e-3 * f0);
    let lowest = ((f - harmonic_tol) / drive.max_hz).floor().max(1.0) as u64;
    let highest = ((f + harmonic_tol) / drive.min_hz).ceil().max(0.0) as u64;
    let on_a_multiple = (lowest..=highest).any(|m| {
        let m = m as f64;
        f >= m * drive.min_hz - harmonic_tol && f <= m * drive.max_hz + harmonic_tol
    });
    if on_a_multiple {
        return (ComponentClass::Harmonic, n as u32, None);
    }
    if let Some(fb) = beat_hz.filter(|fb| *fb > 0.0) {
        let k = ((f - n * f0) / fb).round();
        if k != 0.0 && k.abs() * fb < 0.5 * f0 && (f - (n * f0 + k * fb)).abs() <= resolution_hz {
            return (ComponentClass::SideBand, n as u32, Some(k as i32));
        }
    }
    (ComponentClass::Squeal, n as u32, None)
}

/// One component per frequency: peaks of different signals within the
/// coarser of their resolutions are one component, classified at its
/// strongest appearance. Harmonics of the drive are left out.
fn spectral_components(
    mut peaks: Vec<SourcedPeak>,
    drive: DriveBand,
    beat_hz: Option<f64>,
) -> Vec<SpectralComponent> {
    // Strongest first, so each component takes its frequency from there.
    peaks.sort_by(|a, b| b.level_db.total_cmp(&a.level_db));
    let mut groups: Vec<(SourcedPeak, Vec<String>)> = Vec::new();
    for p in peaks {
        let home = groups.iter_mut().find(|(lead, _)| {
            (lead.frequency_hz - p.frequency_hz).abs() <= lead.resolution_hz.max(p.resolution_hz)
        });
        match home {
            Some((_, sources)) => {
                if !sources.contains(&p.source) {
                    sources.push(p.source);
                }
            }
            None => {
                let sources = vec![p.source.clone()];
                groups.push((p, sources));
            }
        }
    }
    let classes: Vec<(ComponentClass, u32, Option<i32>)> = groups
        .iter()
        .map(|(lead, _)| classify(lead.frequency_hz, lead.resolution_hz, drive, beat_hz))
        .collect();
    // A modulation's side bands form a chain from the carrier: order k
    // stands only with every lower order present on one side or the other
    // (an isolated line that happens to fall on the comb, such as a
    // sub-harmonic at 28 beats from zero, is not the beat's).
    let present = |n: u32, k: i32| {
        classes
            .iter()
            .any(|c| c.0 == ComponentClass::SideBand && c.1 == n && c.2 == Some(k))
    };
    let chained = |n: u32, k: i32| (1..k.abs()).all(|j| present(n, j) || present(n, -j));
    groups
        .into_iter()
        .zip(classes.iter().copied())
        .filter_map(|((lead, sources), (class, drive_order, beat_order))| {
            let class = match (class, beat_order) {
                (ComponentClass::SideBand, Some(k)) if !chained(drive_order, k) => {
                    ComponentClass::Squeal
                }
                _ => class,
            };
            (class != ComponentClass::Harmonic).then_some(SpectralComponent {
                class,
                frequency_hz: lead.frequency_hz,
                level_db: lead.level_db,
                drive_order,
                beat_order: beat_order.filter(|_| class == ComponentClass::SideBand),
                sources,
            })
        })
        .collect()
}
