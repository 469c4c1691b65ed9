//! `usm analyze` on synthetic signals with known answers, written to MCAP
//! with the run's topics, and on a real run read back.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::json;
use usm::analysis::{analyze, AnalysisOptions, Report};
use usm::record::{Recorder, RecorderOptions, RunStatus};

const F: f64 = 40_000.0;
const PERIODS: usize = 200;
const PER_PERIOD: usize = 32;
/// Harmonics of the synthetic model (the usr60 preset: n_waves 3).
const HARMONICS: usize = 6;
const OP: usize = 3;

fn out(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("usm-analysis-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Synthetic signals at time `t`.
struct Signals {
    /// Stator coefficients `[q0, cos 1, sin 1, ...]`.
    stator: Vec<f64>,
    va: f64,
    vb: f64,
    ia: f64,
    ib: f64,
}

fn dt() -> f64 {
    1.0 / (F * PER_PERIOD as f64)
}

/// Writes a file with the run's topics from `signal(t)`, drive at `F`.
fn write(name: &str, signal: impl Fn(f64) -> Signals) -> PathBuf {
    write_at(name, F, signal)
}

fn write_at(name: &str, f_drive: f64, signal: impl Fn(f64) -> Signals) -> PathBuf {
    let path = out(name);
    let mut rec = Recorder::create(&path, RecorderOptions::default()).unwrap();
    let obj = json!({"type": "object"});
    let stator = rec
        .add_channel("/stator/modes", "usm.StatorModes", &obj)
        .unwrap();
    let rotor = rec
        .add_channel("/rotor/modes", "usm.RotorModes", &obj)
        .unwrap();
    let state = rec
        .add_channel("/rotor/state", "usm.RotorState", &obj)
        .unwrap();
    let elec = rec
        .add_channel("/electrical", "usm.Electrical", &obj)
        .unwrap();
    let probes = rec.add_channel("/probes", "usm.Probes", &obj).unwrap();
    rec.add_attachment("scenario.toml", "application/toml", b"preset = \"usr60\"\n")
        .unwrap();
    for k in 0..PERIODS * PER_PERIOD {
        let t = k as f64 * dt();
        let ns = (t * 1e9).round() as u64;
        let s = signal(t);
        let probe: f64 = s.stator[0] + (1..=HARMONICS).map(|j| s.stator[2 * j - 1]).sum::<f64>();
        rec.write_json(stator, ns, &json!({"q_m": s.stator}))
            .unwrap();
        rec.write_json(rotor, ns, &json!({"q_m": vec![0.0; 2 * HARMONICS + 1]}))
            .unwrap();
        rec.write_json(
            state,
            ns,
            &json!({"speed_rpm": 100.0 + (2.0 * PI * 1e3 * t).sin(), "torque_nm": 0.1}),
        )
        .unwrap();
        rec.write_json(
            elec,
            ns,
            &json!({"voltage_a_v": s.va, "voltage_b_v": s.vb, "current_a_a": s.ia,
                    "current_b_a": s.ib, "output_power_w": 1.0, "frequency_hz": f_drive}),
        )
        .unwrap();
        rec.write_json(probes, ns, &json!({"stator_displacement_m": [probe, 0.0]}))
            .unwrap();
    }
    rec.finish(RunStatus::Completed).unwrap();
    path
}

fn travelling(t: f64, amp: f64, f: f64) -> Vec<f64> {
    let mut q = vec![0.0; 2 * HARMONICS + 1];
    let w = 2.0 * PI * f * t;
    q[2 * OP - 1] = amp * w.cos();
    q[2 * OP] = amp * w.sin();
    q
}

fn drive(t: f64, f: f64) -> (f64, f64, f64, f64) {
    let w = 2.0 * PI * f * t;
    (
        100.0 * w.sin(),
        100.0 * w.cos(),
        0.01 * w.cos(),
        -0.01 * w.sin(),
    )
}

fn with_drive(stator: Vec<f64>, t: f64) -> Signals {
    with_drive_at(stator, t, F)
}

fn with_drive_at(stator: Vec<f64>, t: f64, f: f64) -> Signals {
    let (va, vb, ia, ib) = drive(t, f);
    Signals {
        stator,
        va,
        vb,
        ia,
        ib,
    }
}

fn report(path: &Path) -> Report {
    analyze(path, &AnalysisOptions::default()).unwrap()
}

#[test]
fn pure_tone_frequency_and_no_squeal() {
    // Off the sampling grid's frequency, so the peak lies between FFT bins.
    let f = 40_137.0;
    let path = write_at("tone.mcap", f, |t| {
        with_drive_at(travelling(t, 2e-6, f), t, f)
    });
    let r = report(&path);
    let peak = r.operating_peak_hz.unwrap();
    assert!((peak - f).abs() < 1e-4 * f, "peak {peak} Hz");
    assert!(r.squeal.is_empty(), "{:?}", r.squeal);
    assert_eq!(r.beating.verdict, "none");
    assert!(r.harmonics.iter().all(|h| !h.grows));
}

#[test]
fn amplitude_modulated_tone_gives_depth_frequency_and_side_peaks() {
    let (m, fm) = (0.3, 700.0);
    let path = write("am.mcap", |t| {
        let a = 2e-6 * (1.0 + m * (2.0 * PI * fm * t).cos());
        with_drive(travelling(t, a, F), t)
    });
    let r = report(&path);
    let b = &r.beating;
    assert!(
        (b.modulation_depth - m).abs() < 0.01 * m,
        "depth {}",
        b.modulation_depth
    );
    let fb = b.beat_frequency_hz.unwrap();
    assert!((fb - fm).abs() < 0.01 * fm, "beat {fb}");
    assert_eq!(b.verdict, "sustained", "rate {:?}", b.beat_rate_1_s);
    // Side peaks at F +- fm, each at m/2 of the main peak (-16.5 dB).
    assert_eq!(b.side_peaks.len(), 2, "{:?}", b.side_peaks);
    let resolution = 1.0 / (PERIODS as f64 / F);
    for want in [F - fm, F + fm] {
        let p = b
            .side_peaks
            .iter()
            .find(|p| (p.frequency_hz - want).abs() < resolution)
            .unwrap_or_else(|| panic!("no side peak near {want}: {:?}", b.side_peaks));
        let level = 20.0 * (m / 2.0f64).log10();
        assert!((p.level_db - level).abs() < 0.5, "{p:?} vs {level} dB");
    }
}

#[test]
fn unrelated_component_at_minus_30_db_is_squeal() {
    let (f_sq, level_db) = (19_600.0, -30.0);
    let a_sq = 2e-6 * 10f64.powf(level_db / 20.0);
    let path = write("squeal.mcap", |t| {
        let mut q = travelling(t, 2e-6, F);
        q[2 * 2 - 1] = a_sq * (2.0 * PI * f_sq * t).cos();
        with_drive(q, t)
    });
    let r = report(&path);
    let resolution = F / PERIODS as f64;
    let c = r
        .squeal
        .iter()
        .find(|c| c.sources.iter().any(|s| s == "stator harmonic 2"))
        .unwrap_or_else(|| panic!("{:?}", r.squeal));
    assert!((c.frequency_hz - f_sq).abs() < resolution, "{c:?}");
    assert!((c.level_db - level_db).abs() < 0.5, "{c:?}");
    // Nothing else in the stator modes is squeal.
    assert!(r
        .squeal
        .iter()
        .filter(|c| c.sources.iter().any(|s| s.starts_with("stator")))
        .all(|c| (c.frequency_hz - f_sq).abs() < resolution));
}

#[test]
fn a_beat_gives_side_bands_and_an_unlocked_tone_is_the_only_squeal() {
    // The operating wave modulated at fm with overtones (a nonlinear beat
    // has them): side bands at F + k fm, k = -3..3, at m_k / 2 of the main
    // peak (-16.5, -26.0, -32.0 dB), all above the -40 dB threshold. One tone
    // locked to neither, at -30 dB in harmonic 2, is squeal, though 19.6 kHz
    // is 28 beats from zero: no chain of lower orders leads to it.
    let fm = 700.0;
    let depths = [0.3, 0.1, 0.05];
    let (f_sq, level_db) = (19_600.0, -30.0);
    let a_sq = 2e-6 * 10f64.powf(level_db / 20.0);
    let path = write("beat-and-squeal.mcap", |t| {
        let envelope: f64 = 1.0
            + depths
                .iter()
                .enumerate()
                .map(|(i, m)| m * (2.0 * PI * (i + 1) as f64 * fm * t).cos())
                .sum::<f64>();
        let mut q = travelling(t, 2e-6 * envelope, F);
        q[2 * 2 - 1] = a_sq * (2.0 * PI * f_sq * t).cos();
        with_drive(q, t)
    });
    let r = report(&path);
    assert_eq!(r.beating.verdict, "sustained", "{:?}", r.beating);
    let fb = r.beating.beat_frequency_hz.unwrap();
    assert!((fb - fm).abs() < 0.01 * fm, "beat {fb}");
    let resolution = F / PERIODS as f64;
    // Each side band once, with the signals it appears in.
    assert_eq!(r.side_bands.len(), 6, "{:#?}", r.side_bands);
    for k in [-3, -2, -1, 1, 2, 3] {
        let want = F + k as f64 * fm;
        let c = r
            .side_bands
            .iter()
            .find(|c| (c.frequency_hz - want).abs() < resolution)
            .unwrap_or_else(|| panic!("no side band near {want}: {:#?}", r.side_bands));
        assert_eq!((c.drive_order, c.beat_order), (1, Some(k)), "{c:?}");
        let level = 20.0 * (depths[k.unsigned_abs() as usize - 1] / 2.0f64).log10();
        assert!((c.level_db - level).abs() < 0.5, "{c:?} vs {level} dB");
        for source in ["stator harmonic 3", "probe 1 stator displacement"] {
            assert!(
                c.sources.iter().any(|s| s == source),
                "{c:?} lacks {source}"
            );
        }
    }
    assert_eq!(r.squeal.len(), 1, "{:#?}", r.squeal);
    let c = &r.squeal[0];
    assert!((c.frequency_hz - f_sq).abs() < resolution, "{c:?}");
    assert!((c.level_db - level_db).abs() < 0.5, "{c:?}");
    assert_eq!(
        c.sources,
        ["stator harmonic 2", "probe 1 stator displacement"],
        "{c:?}"
    );
    let text = r.to_text();
    assert_eq!(text.matches("  squeal ").count(), 1, "{text}");
    assert_eq!(text.matches("  side band ").count(), 6, "{text}");
}

#[test]
fn growing_harmonic_gives_its_rate() {
    let sigma = 3000.0;
    let path = write("growth.mcap", |t| {
        let mut q = travelling(t, 2e-6, F);
        let a = 1e-12 * (sigma * t).exp();
        q[2 * 2 - 1] = a * (2.0 * PI * 19_600.0 * t).cos();
        q[2 * 2] = a * (2.0 * PI * 19_600.0 * t).sin();
        with_drive(q, t)
    });
    let r = report(&path);
    let h = r
        .harmonics
        .iter()
        .find(|h| h.body == "stator" && h.harmonic == 2)
        .unwrap();
    assert!(h.grows);
    let rate = h.growth_rate_1_s.unwrap();
    assert!((rate - sigma).abs() < 0.01 * sigma, "rate {rate}");
    let f = h.frequency_hz.unwrap();
    assert!((f - 19_600.0).abs() < F / PERIODS as f64, "{f}");
    // It passes 10 % of 2 um where 1e-12 e^(sigma t) = 2e-7.
    let want = (2e-7f64 / 1e-12).ln() / sigma;
    let at = h.exceeds_at_s.unwrap();
    assert!((at - want).abs() <= 1.0 / F + 1e-12, "{at} vs {want}");
    assert!(r
        .harmonics
        .iter()
        .filter(|h| h.grows)
        .all(|h| h.body == "stator" && h.harmonic == 2));
}

#[test]
fn decaying_beat_gives_its_decay_rate() {
    let (m, fm, delta) = (0.3, 700.0, 800.0);
    let path = write("beat-decay.mcap", |t| {
        let a = 2e-6 * (1.0 + m * (-delta * t).exp() * (2.0 * PI * fm * t).cos());
        with_drive(travelling(t, a, F), t)
    });
    let r = report(&path);
    let rate = r.beating.beat_rate_1_s.unwrap();
    assert!((rate + delta).abs() < 0.05 * delta, "rate {rate}");
    assert_eq!(r.beating.verdict, "decaying");
}

#[test]
fn power_figures_of_known_phasors() {
    let (alpha, beta) = (1.2_f64, 0.9_f64);
    let (v, i_a, i_b) = (120.0, 0.02, 0.015);
    let path = write("power.mcap", |t| {
        let w = 2.0 * PI * F * t;
        Signals {
            stator: travelling(t, 2e-6, F),
            va: v * w.sin(),
            vb: v * w.cos(),
            ia: i_a * (w + alpha).sin(),
            ib: i_b * (w + beta).cos(),
        }
    });
    let r = report(&path);
    let p = 0.5 * v * (i_a * alpha.cos() + i_b * beta.cos());
    let q = 0.5 * v * (i_a * alpha.sin().abs() + i_b * beta.sin().abs());
    let q1 = 0.5 * v * (i_a * alpha.sin() + i_b * beta.sin());
    let close = |got: f64, want: f64, what: &str| {
        assert!(
            (got - want).abs() <= 1e-6 * want.abs(),
            "{what}: {got} vs {want}"
        )
    };
    close(r.input_power_w, p, "active power");
    close(r.reactive_power_var, q, "reactive power (2.109)");
    close(
        r.fundamental_reactive_power_var,
        q1,
        "fundamental reactive power (2.111)",
    );
    close(r.electrodes[0].admittance_s, i_a / v, "|Y_A|");
    close(r.electrodes[1].admittance_s, i_b / v, "|Y_B|");
    close(
        r.electrodes[0].admittance_phase_deg,
        alpha.to_degrees(),
        "phase Y_A",
    );
    close(
        r.electrodes[1].admittance_phase_deg,
        beta.to_degrees(),
        "phase Y_B",
    );
    close(
        r.current_phase_deviation_deg,
        (alpha - beta).to_degrees(),
        "(4.11)",
    );
    close(r.efficiency, 1.0 / p, "efficiency");
}

fn usm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_usm"))
}

#[test]
fn run_read_back_gives_the_summary_mean_speed() {
    let path = out("startup.mcap");
    let duration = 2e-4;
    let run = usm()
        .args(["run", "--quiet", "--json", "--duration-s", "2e-4", "-o"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let want = summary["mean_speed_rpm"].as_f64().unwrap();
    let r = analyze(
        &path,
        &AnalysisOptions {
            from_s: Some(0.8 * duration),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(
        (r.mean_speed_rpm - want).abs() <= 1e-12 * want.abs().max(1e-9),
        "{} vs {want}",
        r.mean_speed_rpm
    );
    // The command line prints the verdict block first, and --write stores the topics.
    let written = out("startup-analysis.mcap");
    let cli = usm()
        .arg("analyze")
        .arg(&path)
        .arg("--write")
        .arg(&written)
        .output()
        .unwrap();
    assert!(
        cli.status.success(),
        "{}",
        String::from_utf8_lossy(&cli.stderr)
    );
    let text = String::from_utf8_lossy(&cli.stdout);
    let lines: Vec<&str> = text.lines().collect();
    let verdict = lines.iter().position(|l| *l == "verdict").unwrap();
    assert!(verdict <= 3, "{text}");
    let s = usm::record::McapSummary::read(&written).unwrap();
    for topic in [
        "/analysis/harmonics",
        "/analysis/envelope",
        "/analysis/spectrum",
    ] {
        assert!(
            s.message_counts.get(topic).copied().unwrap_or(0) > 0,
            "{topic}"
        );
    }
    // usm plot adds the spectra, envelope and harmonic figures.
    let files = usm::cli::plot::plot_run(&path, &out("startup-plots")).unwrap();
    for name in ["spectra.svg", "envelope.svg", "harmonics.svg"] {
        let f = files.iter().find(|f| f.ends_with(name)).unwrap();
        let text = std::fs::read_to_string(f).unwrap();
        assert!(
            text.starts_with("<svg") && text.contains("<polyline"),
            "{name}"
        );
    }
}

#[test]
fn bad_files_give_one_clear_line() {
    // Not MCAP.
    let text = out("not.mcap");
    std::fs::write(&text, "hello, this is not MCAP\n").unwrap();
    let o = usm().arg("analyze").arg(&text).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("not.mcap"), "{err}");

    // No topics the analysis needs.
    let empty = out("empty.mcap");
    let mut rec = Recorder::create(&empty, RecorderOptions::default()).unwrap();
    let ch = rec
        .add_channel("/other", "x", &json!({"type": "object"}))
        .unwrap();
    rec.add_attachment("scenario.toml", "application/toml", b"preset = \"usr60\"\n")
        .unwrap();
    rec.write_json(ch, 0, &json!({"a": 1.0})).unwrap();
    rec.finish(RunStatus::Completed).unwrap();
    let o = usm().arg("analyze").arg(&empty).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("/stator/modes"), "{err}");

    // Truncated (a killed writer): analysed up to where it ends, and said so.
    let full = write("full.mcap", |t| with_drive(travelling(t, 2e-6, F), t));
    let bytes = std::fs::read(&full).unwrap();
    let cut = out("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let r = report(&cut);
    let note = r.truncated.clone().expect("truncation is reported");
    assert!(note.contains("ends early"), "{note}");
    assert!(r.periods > 10 && r.periods < PERIODS, "{}", r.periods);
    let o = usm().arg("analyze").arg(&cut).output().unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("truncated:"));
}
