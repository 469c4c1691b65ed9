//! Long `usm study` runs, ignored by default (`cargo test
//! --release --test long study_long:: -- --ignored`, about 6 minutes of one
//! core):
//!
//! - the settled speed-torque cycle of the usr60 preset (smoothed law,
//!   41 kHz, 400 V, speed mode, `protocol = "speed_cycle"`) through the
//!   no-load speed and the operation quadrant: its torque at the steady
//!   engine's no-load speed converges to zero with the contact layer's point
//!   spacing, it rises strictly as the speed falls, and the cycle at phase
//!   180 degrees with the speeds negated is its mirror image;
//! - the steady and the transient engine on the same characteristic (two
//!   study files differing only in `engine`) agree point by point within
//!   1 % where the steady point is stable and the transient settled.
//!
//! Both run on one wavelength (`scenarios/usr60-operation-one-wave.toml`:
//! `[model] n_waves = 1`, `harmonics = 5`, the harmonics that are stationary
//! on three wavelengths with N = 15). On three wavelengths at 41 kHz and
//! 400 V the parametric sub-harmonic pair (stator 2, rotor 1) grows from
//! round-off at about 6000 1/s and stops the motor after about 5 ms
//! (`tests/steady_transient.rs`, docs/instabilities.md): no point of a cycle would
//! settle. The one-wave model has no harmonic below the operating one, so no
//! such pair, and runs settled for as long as wanted.
//!
//! The contact layer's points. A study's transient runs the scenario's
//! default, 64 material points per wavelength (`RunOptions::from_model`); no
//! scenario key or study option changes it (`usm run --layer-points` does).
//! The layer's tangential resultant converges at first order in the point
//! spacing (README, docs/steady.md), and at 64 points that error is not
//! small on the loaded characteristic: at a fixed load torque the speed is
//! +0.2 % (0.05 N m), +1.6 % (0.1 N m), +3.3 % (0.15 N m), +9.8 % (0.3 N m)
//! and +24 % (0.45 N m) above the steady engine's, while the amplitude, the
//! currents and the input power agree within 0.2 % (measured). So wherever
//! a quantity depends on the tangential resultant the tests rerun the
//! study's own point (`points/<key>.toml`) with `usm run --layer-points 128`
//! and compare the spacing's extrapolation: at 0.3 N m 205.90 rpm (64),
//! 196.72 rpm (128), Richardson 187.54 against the steady 187.57 rpm
//! (-0.015 %): the error halves with the spacing.

use crate::usm_cli;
use usm_cli::usm;

use std::path::{Path, PathBuf};

use serde_json::Value;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const FREQUENCY_HZ: f64 = 41000.0;

/// `usm ARGS`, required to succeed, its wall time printed under `label`.
fn usm_ok(label: &str, args: &[&str]) -> String {
    let t0 = std::time::Instant::now();
    let (code, o, e) = usm(args);
    eprintln!("{label}: {:.1} s", t0.elapsed().as_secs_f64());
    assert_eq!(code, 0, "{label}: {o}{e}");
    o
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("usm-study-long-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn one_wave() -> String {
    format!("{ROOT}/scenarios/usr60-operation-one-wave.toml")
}

/// A study file in `dir` on the one-wave scenario.
fn study(dir: &Path, name: &str, body: &str) -> String {
    let text = format!("base = \"{}\"\n{body}", one_wave());
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn num(v: &Value, field: &str) -> f64 {
    v[field]
        .as_f64()
        .unwrap_or_else(|| panic!("{field} in {v}"))
}

/// `usm analyze FILE --from A --to B --json`.
fn analyze(file: &Path, from_s: f64, to_s: f64) -> Value {
    let o = usm_ok(
        "analyze",
        &[
            "analyze",
            file.to_str().unwrap(),
            "--from",
            &format!("{from_s:?}"),
            "--to",
            &format!("{to_s:?}"),
            "--json",
        ],
    );
    serde_json::from_str(&o).unwrap()
}

/// The steady engine's speed at `torque_nm` on the one-wave scenario at 41 kHz.
fn steady_speed_rpm(torque_nm: f64) -> f64 {
    let o = usm_ok(
        "usm steady",
        &[
            "steady",
            &one_wave(),
            "--torque-nm",
            &torque_nm.to_string(),
            "--frequency-hz",
            &FREQUENCY_HZ.to_string(),
            "--json",
        ],
    );
    let v: Value = serde_json::from_str(&o).unwrap();
    num(&v, "speed_rpm")
}

/// The mean speed of the one-wavelength motor under zero load torque at
/// 41 kHz (the base's start-up, then 10 ms: settled to 4e-5 rpm between
/// the last two half milliseconds), over its last 0.5 ms.
fn transient_no_load_speed_rpm(dir: &Path) -> f64 {
    let mut t = read_toml(Path::new(&one_wave()));
    let schedule = t["schedule"].as_array_mut().unwrap();
    schedule.retain(|e| e["quantity"].as_str() != Some("load_torque_nm"));
    for e in schedule.iter_mut() {
        if e["quantity"].as_str() == Some("frequency_hz") {
            e.as_table_mut()
                .unwrap()
                .insert("value".into(), toml::Value::Float(FREQUENCY_HZ));
        }
    }
    let load = t["load"].as_table_mut().unwrap();
    assert_eq!(load["mode"].as_str(), Some("torque"));
    load.insert("torque_nm".into(), toml::Value::Float(0.0));
    let end = 1e-2;
    t["simulation"]
        .as_table_mut()
        .unwrap()
        .insert("duration_s".into(), toml::Value::Float(end));
    let file = dir.join("no-load-torque.toml");
    write_toml(&file, &t);
    let mcap = dir.join("no-load-torque.mcap");
    usm_ok(
        "the no-load transient (10 ms)",
        &[
            "run",
            file.to_str().unwrap(),
            "-o",
            mcap.to_str().unwrap(),
            "--quiet",
        ],
    );
    let a = analyze(&mcap, end - 5e-4, end);
    let b = analyze(&mcap, end - 1e-3, end - 5e-4);
    let (v, v_before) = (num(&a, "mean_speed_rpm"), num(&b, "mean_speed_rpm"));
    assert!(
        (v - v_before).abs() < 1e-3,
        "not settled: {v_before} -> {v} rpm"
    );
    v
}

fn read_toml(path: &Path) -> toml::Table {
    std::fs::read_to_string(path).unwrap().parse().unwrap()
}

fn write_toml(path: &Path, t: &toml::Table) {
    std::fs::write(path, toml::to_string(t).unwrap()).unwrap();
}

fn f(v: &toml::Value) -> f64 {
    v.as_float()
        .or_else(|| v.as_integer().map(|i| i as f64))
        .unwrap()
}

/// The mirror image x -> -x of a resolved point scenario: phase 180 degrees
/// with the switch-on phase shifted by 180 degrees (the exact mirror of
/// phase 0, `tests/sim_transient.rs`), every prescribed speed negated.
fn mirrored(t: &toml::Table) -> toml::Table {
    let mut m = t.clone();
    let ex = m["excitation"].as_table_mut().unwrap();
    assert_eq!(f(&ex["phase_deg"]), 0.0);
    assert_eq!(f(&ex["start_phase_deg"]), 0.0);
    ex.insert("phase_deg".into(), toml::Value::Float(180.0));
    ex.insert("start_phase_deg".into(), toml::Value::Float(180.0));
    let load = m["load"].as_table_mut().unwrap();
    assert_eq!(load["mode"].as_str(), Some("speed"));
    let v = f(&load["speed_rpm"]);
    load.insert("speed_rpm".into(), toml::Value::Float(-v));
    if let Some(schedule) = m.get_mut("schedule").and_then(|s| s.as_array_mut()) {
        for e in schedule {
            let e = e.as_table_mut().unwrap();
            if e["quantity"].as_str() == Some("speed_rpm") {
                let v = f(&e["value"]);
                e.insert("value".into(), toml::Value::Float(-v));
            }
        }
    }
    m
}

/// The cycle's times (as `scenarios/study-speed-cycle-settled.toml`): the
/// first point runs the start-up (the sweep to 41 kHz ends at 1.8 ms) for
/// 5 ms; every later point ramps the speed over 0.75 ms, settles for 3 ms
/// in all and is averaged over 0.5 ms (20 periods). Measured at 300 rpm
/// after a 364 -> 300 rpm step: the torque is within 3e-4 N m of its final
/// value 1 ms after the ramp and within 2e-5 N m after 2.25 ms, against the
/// ripple of the 64 layer points (std in the window 1.5e-3 N m); the
/// stator's own decay time is Q / (pi f) = 2.1 ms at Q = 272, and the
/// contact damps the wave faster than that. The cycle's own check: the
/// torque at each speed visited on both paths differs by the unsettled
/// remainder only (asserted below).
const CYCLE_TIMES: &str = "start_s = 5e-3\nsettle_s = 3e-3\naverage_s = 5e-4\n";

/// The settled speed cycle of `usm study`'s `speed_cycle` protocol.
#[test]
#[ignore]
fn settled_speed_cycle_crosses_zero_at_the_no_load_speed_falls_and_mirrors() {
    let dir = tmp("cycle");
    let (n0, nt) = no_load_speeds_rpm(&dir);
    // Dragging (30 rpm above the no-load speed), the steady engine's
    // no-load speed, the transient's own (the same discrete motor run
    // under zero load torque), then down through the operation quadrant to
    // 100 rpm (0.53 N m; settled at 50 rpm the wave collapses onto the
    // rig-driven low-amplitude branch, 0.57 um and -0.58 N m).
    let speeds = [n0 + 30.0, n0, nt, n0 - 30.0, 200.0, 100.0];
    let cycle = run_cycle(&dir, &speeds);
    let down = &cycle.points[..speeds.len()];
    let settled_nm = settled_remainder_nm(&cycle.summary, down);
    assert_torque_rises_as_speed_falls(down, settled_nm);
    assert_zero_torque_at_the_transient_no_load_speed(&cycle.points, down, nt);
    assert_no_load_torque_converges_with_spacing(&dir, &cycle, down, n0, settled_nm);
    assert_mirror_image(&dir, &cycle.out, down);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The steady engine's no-load speed and the transient's (64 layer
/// points), which lies less than 30 rpm below it.
fn no_load_speeds_rpm(dir: &Path) -> (f64, f64) {
    let n0 = steady_speed_rpm(0.0);
    eprintln!("steady no-load speed at {FREQUENCY_HZ} Hz: {n0:.4} rpm");
    let nt = transient_no_load_speed_rpm(dir);
    eprintln!(
        "transient no-load speed (64 layer points): {nt:.4} rpm ({:+.3} % from the steady one)",
        100.0 * (nt - n0) / n0
    );
    assert!(nt < n0 && nt > n0 - 30.0, "{nt} against {n0}");
    (n0, nt)
}

/// A study's output directory, its summary and its points.
struct CycleRun {
    out: PathBuf,
    summary: Value,
    points: Vec<Value>,
}

/// The speed cycle through `speeds` (down, then back up), every point
/// required to succeed and printed.
fn run_cycle(dir: &Path, speeds: &[f64]) -> CycleRun {
    let list: Vec<String> = speeds.iter().map(|v| format!("{v:?}")).collect();
    let file = study(
        dir,
        "cycle.toml",
        &format!(
            "engine = \"transient\"\nprotocol = \"speed_cycle\"\n{CYCLE_TIMES}[set]\nfrequency_hz = {FREQUENCY_HZ:?}\n[[sweep]]\nparameter = \"speed_rpm\"\nvalues = [{}]\n",
            list.join(", ")
        ),
    );
    let out = dir.join("out");
    usm_ok(
        "the 11-point cycle (40.5 ms of motor time)",
        &["study", &file, "--out", out.to_str().unwrap(), "--quiet"],
    );
    let s = summary(&out);
    let points = s["points"].as_array().unwrap().clone();
    assert_eq!(points.len(), 2 * speeds.len() - 1);
    for p in &points {
        assert_eq!(p["status"], "ok", "{p}");
        eprintln!(
            "point {:2} {:4} {:9.4} rpm: torque {:+.6} N m (std {:.2e}), amplitude {:.4} um, beating {}, growing harmonics {}",
            num(p, "index"),
            p["path"].as_str().unwrap(),
            num(p, "speed_rpm"),
            num(p, "torque_nm"),
            num(p, "torque_std_nm"),
            num(p, "operating_amplitude_m") * 1e6,
            p["beating_verdict"],
            p["growing_harmonics"]
        );
    }
    CycleRun {
        out,
        summary: s,
        points,
    }
}

fn torque(p: &Value) -> f64 {
    num(p, "torque_nm")
}

/// The largest torque difference between the paths at a speed visited on
/// both (the unsettled remainder), with the down path on the operating
/// branch.
fn settled_remainder_nm(s: &Value, down: &[Value]) -> f64 {
    // Settled: at each speed visited on both paths the torques differ by
    // the unsettled remainder only (no coexisting branch on this cycle).
    let h = &s["hysteresis"];
    let settled_nm = num(h, "largest_abs_difference_nm");
    eprintln!("largest |torque(up) - torque(down)|: {settled_nm:.2e} N m");
    // Well below the torque's ripple (std about 1e-3 N m) and below the
    // steps between neighbouring speeds asserted below (> 0.05 N m).
    assert!(settled_nm < 1e-3, "{h}");
    for p in down {
        // On the operating branch, no beating, nothing growing.
        assert!(num(p, "operating_amplitude_m") > 3e-6, "{p}");
        assert_eq!(p["beating_verdict"], "none", "{p}");
        assert_eq!(p["growing_harmonics"].as_u64(), Some(0), "{p}");
    }
    settled_nm
}

/// (b) Through the operation quadrant the torque rises strictly as the
/// speed falls, each step by more than the unsettled remainder.
fn assert_torque_rises_as_speed_falls(down: &[Value], settled_nm: f64) {
    for w in down.windows(2) {
        let (a, b) = (torque(&w[0]), torque(&w[1]));
        assert!(
            b - a > 10.0 * settled_nm,
            "torque at {} rpm {a} -> at {} rpm {b}",
            num(&w[0], "speed_rpm"),
            num(&w[1], "speed_rpm")
        );
    }
    assert!(torque(&down[0]) < 0.0, "dragging: {}", down[0]);
    assert!(down[3..].iter().all(|p| torque(p) > 0.0));
}

/// (a) Zero torque at the no-load speed, literally: at the speed the
/// same discrete motor turns at under zero load, the cycle's torque is
/// zero within its standard deviation in the window, on both paths (a
/// steady state of the torque-controlled motor is one of the
/// speed-controlled motor at its speed). Measured: -1.9e-5 N m against
/// a std of 5e-4 N m in a cold run at that speed.
fn assert_zero_torque_at_the_transient_no_load_speed(points: &[Value], down: &[Value], nt: f64) {
    let up_nt = points
        .iter()
        .find(|p| p["path"] == "up" && p["inputs"][0][1].as_f64() == Some(nt))
        .unwrap();
    for p in [&down[2], up_nt] {
        let (t, sd) = (torque(p), num(p, "torque_std_nm"));
        eprintln!(
            "{} at the transient no-load speed {nt:.4} rpm: torque {t:+.3e} N m, std {sd:.2e} N m",
            p["path"]
        );
        assert!(t.abs() < sd, "torque {t} at the no-load speed, std {sd}");
    }
}

/// (a, continued) At the steady engine's no-load speed the torque is the
/// contact layer's discretization error, which shrinks with the point
/// spacing and extrapolates to zero (linear interpolation between the
/// neighbours at +-30 rpm, printed, differs by the curvature: measured
/// -0.0096 against -0.0115 N m).
fn assert_no_load_torque_converges_with_spacing(
    dir: &Path,
    cycle: &CycleRun,
    down: &[Value],
    n0: f64,
    settled_nm: f64,
) {
    let (out, points) = (&cycle.out, &cycle.points);
    let t64 = torque(&down[1]);
    let std64 = num(&down[1], "torque_std_nm");
    let interpolated = 0.5 * (torque(&down[0]) + torque(&down[3]));
    let crossing = n0 + 30.0 * t64 / (torque(&down[3]) - t64);
    eprintln!(
        "torque at the no-load speed, 64 points: {t64:+.6} N m (std {std64:.2e}), interpolated from +-30 rpm {interpolated:+.6} N m; the cycle's zero crossing at {crossing:.3} rpm ({:+.3} %)",
        100.0 * (crossing - n0) / n0
    );
    // At 64 points per wavelength the cycle's torque at the steady no-load
    // speed is the layer's discretization error (measured -0.0115 N m, 14
    // times its std), not noise: the same speed run with 128 points.
    let mut cold = read_toml(
        &out.join("points")
            .join(format!("{}.toml", points[0]["key"].as_str().unwrap())),
    );
    cold["load"]
        .as_table_mut()
        .unwrap()
        .insert("speed_rpm".into(), toml::Value::Float(n0));
    // From the start-up at the no-load speed: settled to 2e-5 N m by 6 ms.
    let (cold_end, cold_window) = (7e-3, 5e-4);
    cold["simulation"]
        .as_table_mut()
        .unwrap()
        .insert("duration_s".into(), toml::Value::Float(cold_end));
    let cold_file = dir.join("no-load-128.toml");
    write_toml(&cold_file, &cold);
    let cold_mcap = dir.join("no-load-128.mcap");
    usm_ok(
        "the no-load speed with 128 layer points (7 ms)",
        &[
            "run",
            cold_file.to_str().unwrap(),
            "--layer-points",
            "128",
            "-o",
            cold_mcap.to_str().unwrap(),
            "--quiet",
        ],
    );
    let a = analyze(&cold_mcap, cold_end - cold_window, cold_end);
    let t128 = num(&a, "mean_torque_nm");
    let richardson = 2.0 * t128 - t64;
    eprintln!(
        "torque at the no-load speed, 128 points: {t128:+.6} N m (std {:.2e}); first-order extrapolate {richardson:+.6} N m",
        num(&a, "torque_std_nm")
    );
    // The error shrinks with the spacing, at least at first order.
    assert!(t128 * t64 > 0.0 && t128.abs() < 0.5 * t64.abs() + settled_nm);
    // With an error C h^p, p >= 1 (the layer converges at first order or
    // faster), the limit lies between the first-order extrapolate
    // 2 t128 - t64 (p = 1) and t128 (p -> infinity): zero must lie there,
    // widened by the unsettled remainder. (Measured: [+0.0017, -0.0048];
    // with 256 points, -0.0022, the three-level extrapolate is -4e-4 N m,
    // half the std at 64 points.)
    let (lo, hi) = (richardson.min(t128), richardson.max(t128));
    assert!(
        lo - settled_nm <= 0.0 && 0.0 <= hi + settled_nm,
        "zero torque outside [{lo}, {hi}] +- {settled_nm}"
    );
}

/// (c) The mirror: the same cycle at phase 180 degrees with the speeds
/// negated, point by point from the same states mirrored. `usm study`
/// would run the mirrored cycle as an ascending one (-363.6 up to
/// -100 rpm), but `phase_deg` alone does not mirror the start (the
/// drive's initial phase, `start_phase_deg`, must turn too). So the
/// down path's own resolved scenarios are mirrored and chained by hand,
/// each warm-started from the previous one's end as the study does
/// (`usm run points/<key>.toml --from PREVIOUS.mcap`).
fn assert_mirror_image(dir: &Path, out: &Path, down: &[Value]) {
    let mut previous: Option<PathBuf> = None;
    let mut worst = 0.0_f64;
    for (k, p) in down.iter().enumerate() {
        let key = p["key"].as_str().unwrap();
        let m = mirrored(&read_toml(&out.join("points").join(format!("{key}.toml"))));
        let toml_path = dir.join(format!("mirror-{k}.toml"));
        write_toml(&toml_path, &m);
        let mcap = dir.join(format!("mirror-{k}.mcap"));
        let mut args = vec![
            "run".to_string(),
            toml_path.display().to_string(),
            "-o".into(),
            mcap.display().to_string(),
            "--quiet".into(),
        ];
        if let Some(prev) = &previous {
            args.push("--from".into());
            args.push(prev.display().to_string());
        }
        let args: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        usm_ok(&format!("mirrored point {k}"), &args);
        let a = analyze(&mcap, num(p, "window_from_s"), num(p, "window_to_s"));
        let (v, vm) = (num(p, "speed_rpm"), num(&a, "mean_speed_rpm"));
        let (t, tm) = (torque(p), num(&a, "mean_torque_nm"));
        let (sd, sdm) = (num(p, "torque_std_nm"), num(&a, "torque_std_nm"));
        let (pw, pwm) = (num(p, "input_power_w"), num(&a, "input_power_w"));
        let dev = (t + tm).abs();
        worst = worst.max(dev);
        eprintln!(
            "mirror point {k}: {v:.4} -> {vm:.4} rpm, torque {t:+.9} -> {tm:+.9} N m, |sum| {dev:.2e} N m, std {sd:.3e} / {sdm:.3e}, input power {pw:.6} / {pwm:.6} W"
        );
        assert!((v + vm).abs() < 1e-9 * v.abs(), "{v} vs {vm}");
        // Exact in exact arithmetic: the two runs differ only by round-off,
        // which the adaptive steps (relative tolerance 1e-7) turn into
        // differences of the order of the integration error (sample by
        // sample within 1e-6 of the motion, tests/sim_transient.rs), and
        // the settled orbit is attracting, so they do not grow along the
        // chain. So 1e-5 of the cycle's torque scale (0.53 N m at 100 rpm):
        // 100 times the tolerance, far below the torque's std (1e-3 N m),
        // the unsettled remainder and the steps asserted above. (Measured:
        // 1e-8 to 1e-7 N m; the input power within 1.3e-6.)
        assert!(dev < 1e-5 * 0.53, "torque {t} mirrored to {tm}");
        assert!((sd - sdm).abs() < 1e-3 * sd, "std {sd} vs {sdm}");
        assert!((pw - pwm).abs() < 1e-5 * pw.abs(), "power {pw} vs {pwm}");
        previous = Some(mcap);
    }
    eprintln!("largest mirror deviation of the torque: {worst:.2e} N m");
}

/// The steady and the transient engine on the same characteristic.
#[test]
#[ignore]
fn steady_and_transient_studies_agree_point_by_point() {
    let dir = tmp("engines");
    // Two study files differing only in the engine: torque points at 41 kHz,
    // 400 V; the transient from the start-up (load ramped in at 2-2.5 ms) to
    // 8 ms, its row the last 20 % (6.4-8 ms).
    let body = |engine: &str, extra: &str| {
        format!(
            "engine = \"{engine}\"\n{extra}[set]\nfrequency_hz = {FREQUENCY_HZ:?}\nduration_s = 8e-3\n[[sweep]]\nparameter = \"torque_nm\"\nvalues = [0.1, 0.3]\n"
        )
    };
    // (`duration_s` is the transient's; the steady engine solves the final
    // operating point and does not read it.)
    let steady = study(&dir, "steady.toml", &body("steady", "stability = true\n"));
    let transient = study(&dir, "transient.toml", &body("transient", ""));
    let (os, ot) = (dir.join("steady"), dir.join("transient"));
    usm_ok(
        "steady study, 2 points with stability",
        &["study", &steady, "--out", os.to_str().unwrap(), "--quiet"],
    );
    usm_ok(
        "transient study, 2 points of 8 ms",
        &[
            "study",
            &transient,
            "--jobs",
            "1",
            "--out",
            ot.to_str().unwrap(),
            "--quiet",
        ],
    );
    let (s, t) = (summary(&os), summary(&ot));
    let (sp, tp) = (
        s["points"].as_array().unwrap(),
        t["points"].as_array().unwrap(),
    );
    assert_eq!(sp.len(), tp.len());
    let mut compared = 0;
    for (ps, pt) in sp.iter().zip(tp) {
        assert_eq!(ps["inputs"], pt["inputs"]);
        assert_eq!(ps["status"], "ok", "{ps}");
        assert_eq!(pt["status"], "ok", "{pt}");
        let load = ps["inputs"][0][1].as_f64().unwrap();
        // Stable (Floquet) and settled (the analysis of the row's window:
        // speed, torque and amplitude settled).
        let stable = ps["stable"].as_bool() == Some(true);
        let key = pt["key"].as_str().unwrap();
        let mcap = ot.join("points").join(format!("{key}.mcap"));
        let (from, to) = (num(pt, "window_from_s"), 8e-3);
        let a = analyze(&mcap, from, to);
        let settling = a["settling"].as_array().unwrap();
        let settled = settling
            .iter()
            .all(|q| q["settled"].as_bool() == Some(true));
        let verdicts: Vec<String> = settling
            .iter()
            .map(|q| {
                format!(
                    "{} {} (spread {:.2e})",
                    q["quantity"].as_str().unwrap_or("?"),
                    q["settled"],
                    q["spread"].as_f64().unwrap_or(f64::NAN)
                )
            })
            .collect();
        eprintln!(
            "{load} N m: stable {stable} (largest growth {:.1} 1/s), settled {settled}: {}",
            num(ps, "largest_growth_rate_per_s"),
            verdicts.join(", ")
        );
        if !(stable && settled) {
            continue;
        }
        compared += 1;
        // The contact torque carries the load: the rotor does not accelerate.
        let torque = num(pt, "torque_nm");
        assert!((torque - load).abs() < 0.01 * load, "torque {torque}");
        // The layer's spacing enters the speed at first order: the study's
        // point rerun with 128 points, and the first-order extrapolate.
        let fine_mcap = dir.join(format!("{key}-128.mcap"));
        let sc = ot.join("points").join(format!("{key}.toml"));
        usm_ok(
            &format!("{load} N m with 128 layer points (8 ms)"),
            &[
                "run",
                sc.to_str().unwrap(),
                "--layer-points",
                "128",
                "-o",
                fine_mcap.to_str().unwrap(),
                "--quiet",
            ],
        );
        let fine = analyze(&fine_mcap, from, to);
        let (v64, v128) = (num(pt, "speed_rpm"), num(&fine, "mean_speed_rpm"));
        let extrapolated = 2.0 * v128 - v64;
        let vs = num(ps, "speed_rpm");
        eprintln!(
            "{load} N m speed: steady {vs:.4}, transient 64 points {v64:.4} ({:+.3} %), 128 points {v128:.4} ({:+.3} %), extrapolated {extrapolated:.4} rpm ({:+.3} %)",
            100.0 * (v64 - vs) / vs,
            100.0 * (v128 - vs) / vs,
            100.0 * (extrapolated - vs) / vs
        );
        let pairs = [
            ("speed (extrapolated) rpm", extrapolated, vs),
            (
                "operating amplitude m",
                num(pt, "operating_amplitude_m"),
                num(ps, "operating_amplitude_m"),
            ),
            (
                "current amplitude A",
                num(pt, "current_amplitude_a"),
                num(ps, "current_amplitude_a"),
            ),
            (
                "input power W",
                num(pt, "input_power_w"),
                num(ps, "input_power_w"),
            ),
        ];
        for (name, tr, st) in pairs {
            let d = (tr - st) / st;
            eprintln!(
                "{load} N m {name:26} transient {tr:.6e}  steady {st:.6e}  deviation {:+.3} %",
                100.0 * d
            );
            assert!(d.abs() < 0.01, "{load} N m {name}: {:.3} %", 100.0 * d);
        }
    }
    assert_eq!(compared, sp.len(), "every point stable and settled");
    let _ = std::fs::remove_dir_all(&dir);
}
