//! The free stator (`model.free_stator`: the rotor lifted off) and the
//! resonance sweep (`protocol = "resonance_sweep"`).
//!
//! - Without contact the rotor stays exactly at rest, no zone ever forms
//!   and the energy balance closes (default suite, a fraction of a ms).
//! - Held at one frequency until the start-up transient has decayed (11
//!   decay times `Q / (pi f)`), the transient's fundamental admittance of
//!   electrode A equals the frequency-domain admittance of `usm modes`
//!   block (e) (`stator_admittance`), magnitude and phase.
//! - Issue #11: the resonance sweep of the free stator at low voltage
//!   (5 V) peaks at the resonance `usm modes` gives, within 0.5 %, on the
//!   way down and on the way up; the linear stator has no jumps, and the
//!   settling lag puts the down path's peak below the up path's.
//!
//! - At the rig on one wavelength the resonance sweep jumps down within
//!   the 300 Hz step that holds the steady branch's fold and back up
//!   within the step that holds the end of its low branch, and before the
//!   jump the down path is on the steady branch.
//!
//! The last three run about four minutes in release: ignored by default
//! (CI's long step).

mod usm_cli;
use usm_cli::usm;

use std::path::PathBuf;

use serde_json::Value;
use usm::model::admittance::stator_admittance;
use usm::model::Model;
use usm::scenario::Scenario;
use usm::sim::{run, RunOptions};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn free_stator(frequency_hz: f64, voltage_b_v: f64, duration_s: f64) -> Scenario {
    let mut sc = Scenario::from_file(std::path::Path::new(&format!(
        "{ROOT}/scenarios/usr60-free-stator.toml"
    )))
    .unwrap();
    sc.excitation.frequency_hz = frequency_hz;
    sc.excitation.voltage_b_v = voltage_b_v;
    sc.simulation.duration_s = duration_s;
    sc
}

fn out(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("usm-resonance-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn run_free(sc: &Scenario, name: &str) -> PathBuf {
    let model = Model::build(sc).unwrap();
    let mut o = RunOptions::from_model(&model);
    o.show_progress = false;
    let path = out(name);
    let s = run(&model, &o, &path).unwrap();
    assert_eq!(s.status, "completed", "{:?}", s.reason);
    path
}

#[test]
fn free_stator_has_no_contact_and_a_closed_balance() {
    let sc = free_stator(38_700.0, 5.0, 2e-4);
    let path = run_free(&sc, "free-short.mcap");
    let rotor = usm::record::read_messages(&path, "/rotor/modes").unwrap();
    assert!(rotor.len() > 100);
    for (t, m) in &rotor {
        for key in ["q_m", "v_m_s"] {
            let v = m[key].as_array().unwrap();
            assert!(
                v.iter().all(|x| x.as_f64() == Some(0.0)),
                "t = {t} ns: rotor {key} moved without contact: {v:?}"
            );
        }
    }
    let contact = usm::record::read_messages(&path, "/contact").unwrap();
    assert!(contact.iter().all(|(_, c)| c["zones"].as_u64() == Some(0)));
    let stator = usm::record::read_messages(&path, "/stator/modes").unwrap();
    let last = stator.last().unwrap().1["operating_amplitude_m"]
        .as_f64()
        .unwrap();
    assert!(last > 1e-9, "the stator vibrates: {last} m");
    // Balance: DOP853 at 1e-8 keeps the residual near round-off (4e-12 of
    // the input measured over 5 ms); 1e-9 is the preset's contact runs' bound.
    let energy = usm::record::read_messages(&path, "/energy").unwrap();
    let (_, e) = energy.last().unwrap();
    let input = e["input_j"].as_f64().unwrap();
    let residual = e["balance_residual_j"].as_f64().unwrap();
    assert!(
        residual.abs() < 1e-9 * input,
        "residual {residual} J of {input} J"
    );
    // The steady engine refuses the free stator, naming the key.
    let model = Model::build(&sc).unwrap();
    let e = usm::steady::SteadySolver::new(&model, Default::default())
        .err()
        .expect("refused");
    assert!(e.to_string().contains("model.free_stator"), "{e}");
}

/// The settled transient's admittance against the frequency domain, at the
/// resonance and at the phase minimum (where the phase is most sensitive).
/// After 11 decay times the start transient is e^-11 = 2e-5 of its start;
/// the tolerances (1e-4 relative, 0.01 deg; measured 1.3e-5 and 4e-4 deg) are above that and the
/// integration error, and far below what a factor in the currents (the
/// full-ring scaling) or a missing coupling term would change.
#[test]
#[ignore]
fn settled_free_stator_admittance_is_the_frequency_domain_one() {
    let sc = free_stator(38_700.0, 0.0, 1e-3);
    let model = Model::build(&sc).unwrap();
    let summary = usm::model::admittance::stator_admittance_summary(&model);
    // The operating mode's amplitude decay time 2 m / d (= Q / (pi f)).
    let j = usm::model::FourierBasis::sin_index(model.geometry.n_waves);
    let m = &model.stator_matrices;
    let decay_s = 2.0 * m.mass[(j, j)] / m.damping[(j, j)];
    for f in [summary.resonance_hz, summary.phase_minimum_hz] {
        let duration = 12.0 * decay_s;
        let sc = free_stator(f, 0.0, duration);
        let path = run_free(&sc, &format!("free-{f:.0}.mcap"));
        let report = usm::analysis::analyze(
            &path,
            &usm::analysis::AnalysisOptions {
                from_s: Some(duration - decay_s),
                ..Default::default()
            },
        )
        .unwrap();
        let a = &report.electrodes[0];
        let y = stator_admittance(&model, f);
        let rel = (a.admittance_s - y.norm()).abs() / y.norm();
        let dphase = a.admittance_phase_deg - y.arg().to_degrees();
        eprintln!(
            "{f:.2} Hz: transient |Y| {:.6e} S at {:.3} deg, frequency domain {:.6e} S at {:.3} deg (rel {rel:.2e}, {dphase:+.4} deg)",
            a.admittance_s,
            a.admittance_phase_deg,
            y.norm(),
            y.arg().to_degrees()
        );
        assert!(rel < 1e-4, "|Y| at {f} Hz: {rel:e}");
        assert!(dphase.abs() < 0.01, "phase at {f} Hz: {dphase} deg");
    }
}

/// Runs the shipped study `scenarios/NAME.toml` into a fresh folder; its
/// folder and `summary.json`.
fn run_study(name: &str, sub: &str) -> (PathBuf, Value) {
    let dir = out(sub);
    let file = format!("{ROOT}/scenarios/{name}.toml");
    let t0 = std::time::Instant::now();
    let (code, o, e) = usm(&["study", &file, "--out", dir.to_str().unwrap()]);
    eprintln!("study: {:.1} s\n{o}", t0.elapsed().as_secs_f64());
    assert_eq!(code, 0, "{o}\n{e}");
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    (dir, serde_json::from_str(&text).unwrap())
}

#[test]
#[ignore]
fn free_stator_resonance_sweep_peaks_at_the_modes_resonance() {
    let (_, summary) = run_study("study-free-stator-resonance", "study");
    let (code, modes, e) = usm(&[
        "modes",
        &format!("{ROOT}/scenarios/usr60-free-stator.toml"),
        "--json",
    ]);
    assert_eq!(code, 0, "{e}");
    let modes: Value = serde_json::from_str(&modes).unwrap();
    let fr = modes["free_stator_admittance"]["resonance_hz"]
        .as_f64()
        .unwrap();
    let r = &summary["resonance"];
    let peak = |path: &str| r[path]["peak_hz"].as_f64().unwrap();
    let (down, up) = (peak("down"), peak("up"));
    eprintln!(
        "usm modes: {fr:.2} Hz; sweep down {down:.2} Hz ({:+.3} %), up {up:.2} Hz ({:+.3} %)",
        100.0 * (down / fr - 1.0),
        100.0 * (up / fr - 1.0)
    );
    for (p, f) in [("down", down), ("up", up)] {
        assert!(
            (f / fr - 1.0).abs() < 5e-3,
            "{p} peak {f} Hz against {fr} Hz"
        );
    }
    // The response lags the frequency: going down the amplitude is still
    // rising past the resonance, so its peak shows at a lower frequency.
    assert!(down < up, "down {down} Hz, up {up} Hz");
    assert_eq!(r["jumps"].as_bool(), Some(false), "{r}");
    // Every row holds the admittance.
    let rows = summary["points"].as_array().unwrap();
    assert_eq!(rows.len(), 21);
    assert!(rows.iter().all(|p| p["admittance_s"].as_f64().is_some()));
}

/// The jump phenomenon (seed Fig. 4.15) at the rig on one wavelength: the
/// transient sweep jumps down where the steady branch folds (39.88 kHz)
/// and back up where the low, full-contact branch ends (42.91 kHz), each
/// within one 300 Hz step, and before its jump the down path sits on the
/// steady upper branch.
#[test]
#[ignore]
fn rig_resonance_sweep_jumps_where_the_steady_branch_folds() {
    let (dir, summary) = run_study("study-rig-resonance-sweep", "rig");
    let rows = summary["points"].as_array().unwrap();
    // The steady branch of the same scenario (point 0's resolved file).
    let key = rows[0]["key"].as_str().unwrap();
    let scenario = dir.join("points").join(format!("{key}.toml"));
    let (code, steady, e) = usm(&[
        "steady",
        scenario.to_str().unwrap(),
        "--torque-nm",
        "0",
        "--sweep-frequency",
        "43500..39000",
        "--direction",
        "down",
        "--points",
        "50",
        "--json",
    ]);
    assert_eq!(code, 0, "{e}");
    let steady: Value = serde_json::from_str(&steady).unwrap();
    let tp: Vec<f64> = steady["turning_points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(tp.len(), 2, "{tp:?}");
    let (fold, low_end) = (tp[0].min(tp[1]), tp[0].max(tp[1]));
    let r = &summary["resonance"];
    assert_eq!(r["jumps"].as_bool(), Some(true), "{r}");
    let step = |p: &str| {
        (
            r[p]["steepest_from_hz"].as_f64().unwrap(),
            r[p]["steepest_to_hz"].as_f64().unwrap(),
            r[p]["steepest_ratio"].as_f64().unwrap(),
        )
    };
    let (df, dt, dr) = step("down");
    let (uf, ut, ur) = step("up");
    eprintln!(
        "steady turning points {fold:.1} and {low_end:.1} Hz; transient jumps down {df} -> {dt} Hz (x{dr:.3}), up {uf} -> {ut} Hz (x{ur:.3})"
    );
    assert!(
        dt < fold && fold < df && dr < 0.5,
        "down jump {df} -> {dt} Hz (x{dr}) against the fold at {fold} Hz"
    );
    assert!(
        uf < low_end && low_end < ut && ur > 2.0,
        "up jump {uf} -> {ut} Hz (x{ur}) against the branch end at {low_end} Hz"
    );
    // The upper branch: the continuation's points before its first turning point.
    let branch: Vec<(f64, f64)> = steady["points"]
        .as_array()
        .unwrap()
        .iter()
        .take_while(|p| !p[1].as_bool().unwrap())
        .map(|p| {
            (
                p[0].as_f64().unwrap(),
                p[2]["operating_amplitude_m"].as_f64().unwrap(),
            )
        })
        .collect();
    let on_branch = |f: f64| {
        let w = branch
            .windows(2)
            .find(|w| (w[0].0 - f) * (w[1].0 - f) <= 0.0)
            .expect("within the branch");
        w[0].1 + (w[1].1 - w[0].1) * (f - w[0].0) / (w[1].0 - w[0].0)
    };
    // Compared where the points have settled: not the first two (the
    // start-up's sweep ends 1.2 ms before the first point's window), and
    // not within two steps of the fold, where the upper branch's slowest
    // relaxation rate goes to zero (a saddle-node: measured +1.6 % at
    // 40.2 kHz, and the 39.9 kHz point already falling off). Settled, the
    // one-wave transient's amplitude is the steady one's within 0.02 %
    // (tests/study_long.rs); 1 % leaves room for the 2.5 ms settling.
    let top = rows[0]["inputs"][0][1].as_f64().unwrap();
    let step_hz = top - rows[1]["inputs"][0][1].as_f64().unwrap();
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    for row in rows.iter().filter(|p| p["path"] == "down") {
        let f = row["inputs"][0][1].as_f64().unwrap();
        if f > top - 1.5 * step_hz || f < fold + 2.0 * step_hz {
            continue;
        }
        compared += 1;
        // Settled by the analysis' criterion, within the point's 3.5 ms.
        let t = row["settle_time_s"].as_f64();
        assert_eq!(row["settled"].as_bool(), Some(true), "{f} Hz: {row}");
        assert!(
            t.is_some_and(|t| (0.0..3.5e-3).contains(&t)),
            "{f} Hz: settle time {t:?}"
        );
        let a = row["operating_amplitude_m"].as_f64().unwrap();
        let rel = a / on_branch(f) - 1.0;
        eprintln!(
            "  down {f} Hz: transient {:.4} um, steady {:.4} um ({:+.3} %)",
            a * 1e6,
            on_branch(f) * 1e6,
            100.0 * rel
        );
        worst = worst.max(rel.abs());
    }
    assert!(compared >= 6, "{compared} points compared");
    assert!(worst < 0.01, "down path off the steady branch by {worst}");
}
