//! The free stator (`model.free_stator`: the rotor lifted off) and the
//! resonance sweep (`protocol = "resonance_sweep"`).
//!
//! - Without contact the rotor stays exactly at rest, no zone ever forms
//!   and the energy balance closes (default suite, a fraction of a ms).
//! - Held at one frequency until the start-up transient has decayed (11
//!   decay times `Q / (pi f)`), the transient's fundamental admittance of
//!   electrode A equals the frequency-domain admittance of `usm modes`
//!   block (e) (`stator_admittance`), magnitude and phase.
//! - The resonance sweep of the free stator at low voltage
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

use crate::usm_cli;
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
    run_study_file(&format!("{ROOT}/scenarios/{name}.toml"), sub)
}

/// The shipped study `name` with `one_way = true`: its cycle's way out only
/// (the same points as the first half of the shipped cycle).
fn run_study_one_way(name: &str, sub: &str) -> (PathBuf, Value) {
    let text = std::fs::read_to_string(format!("{ROOT}/scenarios/{name}.toml")).unwrap();
    let mut lines = Vec::new();
    for line in text.lines() {
        match line.strip_prefix("base = \"") {
            Some(rest) => lines.push(format!("base = \"{ROOT}/scenarios/{rest}")),
            None => lines.push(line.to_string()),
        }
        if line.starts_with("protocol = ") {
            lines.push("one_way = true".into());
        }
    }
    let file = out(sub).with_extension("toml");
    std::fs::write(&file, lines.join("\n")).unwrap();
    run_study_file(file.to_str().unwrap(), sub)
}

fn run_study_file(file: &str, sub: &str) -> (PathBuf, Value) {
    let dir = out(sub);
    let t0 = std::time::Instant::now();
    let (code, o, e) = usm(&["study", file, "--out", dir.to_str().unwrap()]);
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

/// The at-rest amplitudes of different preloads are the same solution of
/// a linear problem: equal to the integrator's relative tolerance (1e-7;
/// measured 5e-9).
const REST_AMPLITUDE_TOLERANCE: f64 = 1e-7;

/// `(2V, 2F)` against `(V, F)`: what does not scale is the integrator's
/// absolute tolerance (1e-13 m, 1e-6 of these amplitudes) and the event
/// locator's absolute time tolerance, which move the stick-slip switching
/// that sets the speed (measured: amplitude 8.7e-7, speed 4.9e-5 of the
/// largest).
const SCALING_TOLERANCE: f64 = 2e-4;

fn transitions(resonance: &Value) -> Vec<&Value> {
    resonance["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .collect()
}

fn f64_of(v: &Value, field: &str) -> f64 {
    v[field]
        .as_f64()
        .unwrap_or_else(|| panic!("{field} in {v}"))
}

/// A start-threshold study (one chain per preload: 100, 150, 250 N) whose
/// every point ran; its `summary.json`.
fn run_three_preloads((_, s): (PathBuf, Value)) -> Value {
    assert!(s["points"]
        .as_array()
        .unwrap()
        .iter()
        .all(|p| p["status"] == "ok"));
    assert_eq!(s["chains"].as_array().unwrap().len(), 3);
    s
}

/// Seed Fig. 4.16: the stator amplitude the rotor needs to
/// start (`study-start-threshold.toml`: 100, 150, 250 N; 170 V, Coulomb,
/// no load, 48 -> 45.5 -> 48 kHz in 250 Hz steps).
///
/// With the contact closed everywhere, a linear layer and Coulomb friction
/// (positively homogeneous of degree one in the stresses) and no load, the
/// equations are invariant under scaling voltage and preload together:
/// `(V, F) -> (2V, 2F)` maps every solution onto one with twice the
/// displacements and speeds. Hence, measured here:
/// - held by stick, the stator's amplitude does not depend on the preload;
/// - the threshold amplitude is proportional to the preload: one ratio
///   `A* / F` lies in every preload's bracket (the seed measured a rise
///   that is "not proportional": the smooth interface lacks what breaks the
///   scaling; the rough one breaks it, next test);
/// - the same sweep at 340 V and 300 N gives twice the 150 N chain's
///   amplitudes and speeds, and starts and stops in the same steps.
#[test]
#[ignore]
fn start_threshold_is_proportional_to_the_preload() {
    let s = run_three_preloads(run_study("study-start-threshold", "start-threshold"));
    let (points, chains) = (
        s["points"].as_array().unwrap(),
        s["chains"].as_array().unwrap(),
    );
    let mut lowest = f64::MIN;
    let mut highest = f64::MAX;
    for c in chains {
        let f_n = c["inputs"][0][1].as_f64().unwrap();
        let t = transitions(&c["resonance"]);
        // One start on the way down and one stop on the way back up.
        let events: Vec<(&str, &str)> = t
            .iter()
            .map(|t| (t["path"].as_str().unwrap(), t["event"].as_str().unwrap()))
            .collect();
        assert_eq!(
            events,
            [("down", "start"), ("up", "stop")],
            "{f_n} N: {t:?}"
        );
        for t in &t {
            let (rest, turning) = if t["event"] == "start" {
                (f64_of(t, "from_amplitude_m"), f64_of(t, "to_amplitude_m"))
            } else {
                (f64_of(t, "to_amplitude_m"), f64_of(t, "from_amplitude_m"))
            };
            eprintln!(
                "{f_n} N {} {}: {} -> {} Hz, at rest {rest:.5e} m, turning {turning:.5e} m; A*/F in [{:.4e}, {:.4e}] m/N",
                t["path"], t["event"], t["from_hz"], t["to_hz"], rest / f_n, turning / f_n
            );
            lowest = lowest.max(rest / f_n);
            highest = highest.min(turning / f_n);
        }
    }
    eprintln!("A*/F common to every bracket: [{lowest:.4e}, {highest:.4e}] m/N");
    assert!(
        lowest < highest,
        "no A*/F common to every preload's brackets"
    );
    // At rest on the way down (48 to 47.5 kHz: above every start), the
    // amplitude is the same at every preload: in stick the preload adds
    // only a static compression to a linear problem. (On the way back up
    // the stick that ends the slip locks in a shear strain that depends on
    // where the rotor stopped: there they differ by up to 4e-5.)
    let at = |chain: u64, path: &str, f: f64| {
        points
            .iter()
            .find(|p| {
                p["chain"].as_u64() == Some(chain)
                    && p["path"] == path
                    && p["inputs"][1][1].as_f64() == Some(f)
            })
            .unwrap()
    };
    let mut worst_rest: f64 = 0.0;
    for f in [48000.0, 47750.0, 47500.0] {
        let a0 = f64_of(at(0, "down", f), "operating_amplitude_m");
        for chain in [1, 2] {
            let p = at(chain, "down", f);
            assert!(f64_of(p, "speed_rpm").abs() < 1e-3, "{p}");
            worst_rest = worst_rest.max((f64_of(p, "operating_amplitude_m") / a0 - 1.0).abs());
        }
    }
    eprintln!("at rest, largest relative amplitude difference between preloads: {worst_rest:.2e}");
    assert!(worst_rest < REST_AMPLITUDE_TOLERANCE, "{worst_rest}");
    // Twice the voltage and twice the preload: twice the 150 N chain.
    let dir = out("start-threshold-scaled");
    let file = dir.with_extension("toml");
    std::fs::write(
        &file,
        format!(
            "base = \"{ROOT}/scenarios/usr60-start-threshold.toml\"\nengine = \"transient\"\nprotocol = \"resonance_sweep\"\nstart_s = 3e-3\nsettle_s = 2.5e-3\naverage_s = 1e-3\n[set]\nvoltage_v = 340.0\npreload_n = 300.0\n[[sweep]]\nparameter = \"frequency_hz\"\nfrom = 48000.0\nto = 45500.0\npoints = 11\n"
        ),
    )
    .unwrap();
    let (code, o, e) = usm(&[
        "study",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{o}\n{e}");
    let scaled: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let sp = scaled["points"].as_array().unwrap();
    let base: Vec<&Value> = points
        .iter()
        .filter(|p| p["chain"].as_u64() == Some(1))
        .collect();
    assert_eq!(sp.len(), base.len());
    let top_speed = base
        .iter()
        .map(|p| f64_of(p, "speed_rpm").abs())
        .fold(0.0, f64::max);
    let (mut worst_a, mut worst_v): (f64, f64) = (0.0, 0.0);
    for (p2, p1) in sp.iter().zip(&base) {
        assert_eq!(p2["inputs"][0][1], p1["inputs"][1][1]);
        assert_eq!(p2["path"], p1["path"]);
        let (a1, a2) = (
            f64_of(p1, "operating_amplitude_m"),
            f64_of(p2, "operating_amplitude_m"),
        );
        worst_a = worst_a.max((a2 / (2.0 * a1) - 1.0).abs());
        let (v1, v2) = (f64_of(p1, "speed_rpm"), f64_of(p2, "speed_rpm"));
        worst_v = worst_v.max((v2 - 2.0 * v1).abs() / (2.0 * top_speed));
    }
    eprintln!(
        "(2V, 2F) against (V, F): amplitude ratio within {worst_a:.2e} of 2, speed within {worst_v:.2e} of twice (re the largest speed {top_speed:.3} rpm)"
    );
    assert!(
        worst_a < SCALING_TOLERANCE && worst_v < SCALING_TOLERANCE,
        "{worst_a} {worst_v}"
    );
    let steps = |r: &Value| -> Vec<(f64, f64, String)> {
        transitions(r)
            .iter()
            .map(|t| {
                (
                    f64_of(t, "from_hz"),
                    f64_of(t, "to_hz"),
                    t["event"].to_string(),
                )
            })
            .collect()
    };
    assert_eq!(steps(&scaled["resonance"]), steps(&chains[1]["resonance"]));
}

/// The same threshold on the preset's rough interface
/// (`study-start-threshold-rough.toml`: 100, 150, 250 N, 46.5 -> 42 kHz in
/// 500 Hz steps; here the way down only, `one_way = true`, which holds the
/// starts this test reads). The preload now also sets the layer's normal stiffness
/// (the interface's p0 / sigma* in series with the bulk layer), which breaks
/// the `(V, F) -> (2V, 2F)` scaling above: the threshold still rises with the
/// preload (each preload's bracket lies above the lower preload's), but less
/// than proportionally, as the seed measured ("the increase in the amplitude
/// threshold is not proportional to the increase in the axial preload",
/// Section 4.2.2): the largest A*/F the 250 N bracket allows is below the
/// smallest the 100 N bracket allows (measured 1.656e-9 against 1.754e-9 m/N).
#[test]
#[ignore]
fn on_the_rough_interface_the_start_threshold_rises_less_than_the_preload() {
    let s = run_three_preloads(run_study_one_way(
        "study-start-threshold-rough",
        "start-threshold-rough",
    ));
    let chains = s["chains"].as_array().unwrap();
    // (preload, amplitude at rest, amplitude turning) of each down-path start.
    let brackets: Vec<(f64, f64, f64)> = chains
        .iter()
        .map(|c| {
            let f_n = c["inputs"][0][1].as_f64().unwrap();
            let t = transitions(&c["resonance"]);
            let start = t
                .iter()
                .find(|t| t["path"] == "down" && t["event"] == "start")
                .unwrap_or_else(|| panic!("{f_n} N: no start on the way down: {t:?}"));
            let (rest, turning) = (
                f64_of(start, "from_amplitude_m"),
                f64_of(start, "to_amplitude_m"),
            );
            eprintln!(
                "{f_n} N: starts between {} and {} Hz, A* in [{rest:.4e}, {turning:.4e}] m, A*/F in [{:.4e}, {:.4e}] m/N",
                start["from_hz"],
                start["to_hz"],
                rest / f_n,
                turning / f_n
            );
            (f_n, rest, turning)
        })
        .collect();
    for w in brackets.windows(2) {
        let ((f_lo, _, turning_lo), (f_hi, rest_hi, _)) = (w[0], w[1]);
        assert!(
            rest_hi > turning_lo,
            "{f_hi} N's threshold bracket is not above {f_lo} N's"
        );
    }
    let (f_first, rest_first, _) = brackets[0];
    let (f_last, _, turning_last) = brackets[brackets.len() - 1];
    assert!(
        turning_last / f_last < rest_first / f_first,
        "A*/F: {f_last} N up to {:.4e}, {f_first} N from {:.4e} m/N",
        turning_last / f_last,
        rest_first / f_first
    );
}
