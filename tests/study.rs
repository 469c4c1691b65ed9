//! `usm study`: the transient engine gives what `usm run` gives point by
//! point, resume runs only the missing points, the steady speed-torque study
//! is monotone and mirrors with the drive phase, Slurm scripts and
//! `--collect`, `--bench`, and input errors name the field.

use crate::usm_cli;
use usm_cli::usm;

use std::path::{Path, PathBuf};

use serde_json::Value;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// `usm study FILE --jobs J --out OUT`, its wall time printed under `label`.
fn study_timed(label: &str, file: &str, jobs: &str, out: &Path) -> (i32, String, String) {
    let t0 = std::time::Instant::now();
    let r = usm(&[
        "study",
        file,
        "--jobs",
        jobs,
        "--out",
        out.to_str().unwrap(),
    ]);
    eprintln!("{label}: {:.2} s", t0.elapsed().as_secs_f64());
    r
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("usm-study-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A study file in `dir` on the shipped usr60-operation-400v scenario.
fn study(dir: &Path, name: &str, body: &str) -> String {
    let base = format!("{ROOT}/scenarios/usr60-operation-400v.toml");
    let text = format!("base = \"{base}\"\n{body}");
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// The speed `usm steady` gives on usr60-operation-400v at 41 kHz and `torque_nm`.
fn steady_speed_rpm(torque_nm: f64) -> f64 {
    num(&steady_point(torque_nm), "speed_rpm")
}

/// `usm steady --json` on usr60-operation-400v at 41 kHz and `torque_nm`.
fn steady_point(torque_nm: f64) -> Value {
    let base = format!("{ROOT}/scenarios/usr60-operation-400v.toml");
    let t = torque_nm.to_string();
    let (code, o, e) = usm(&[
        "steady",
        &base,
        "--torque-nm",
        &t,
        "--frequency-hz",
        "41000",
        "--json",
    ]);
    assert_eq!(code, 0, "{o}{e}");
    serde_json::from_str(&o).unwrap()
}

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn num(v: &Value, field: &str) -> f64 {
    v[field]
        .as_f64()
        .unwrap_or_else(|| panic!("{field} in {v}"))
}

const TRANSIENT: &str = "engine = \"transient\"\n[set]\nduration_s = 1e-4\n[[sweep]]\nparameter = \"voltage_v\"\nvalues = [300.0, 400.0]\n";

#[test]
fn transient_study_equals_runs_one_by_one() {
    let dir = tmp("transient");
    let file = study(&dir, "t.toml", TRANSIENT);
    let out = dir.join("out");
    let (code, stdout, err) = study_timed("2-point transient study, --jobs 2", &file, "2", &out);
    assert_eq!(code, 0, "{stdout}{err}");
    let s = summary(&out);
    let points = s["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    for (p, volts) in points.iter().zip([300.0, 400.0]) {
        assert_eq!(p["inputs"][0][0], "voltage_v");
        assert_eq!(p["inputs"][0][1].as_f64(), Some(volts));
        let key = p["key"].as_str().unwrap();
        // The point's resolved scenario, run and analysed by hand.
        let sc = out.join("points").join(format!("{key}.toml"));
        let text = std::fs::read_to_string(&sc).unwrap();
        assert!(text.contains(&format!("voltage_a_v = {volts}")), "{text}");
        let mcap = dir.join(format!("{key}-by-hand.mcap"));
        let (code, o, e) = usm(&[
            "run",
            sc.to_str().unwrap(),
            "-o",
            mcap.to_str().unwrap(),
            "--quiet",
        ]);
        assert_eq!(code, 0, "{o}{e}");
        let from = num(p, "window_from_s");
        assert!((from - 6.0e-5).abs() < 1e-5, "window from {from}");
        let (code, o, e) = usm(&[
            "analyze",
            mcap.to_str().unwrap(),
            "--from",
            &format!("{from}"),
            "--json",
        ]);
        assert_eq!(code, 0, "{o}{e}");
        let a: Value = serde_json::from_str(&o).unwrap();
        // Bit-identical: the summary's numbers are the analysis of the same run.
        for (mine, theirs) in [
            ("speed_rpm", "mean_speed_rpm"),
            ("speed_std_rpm", "speed_std_rpm"),
            ("torque_nm", "mean_torque_nm"),
            ("torque_std_nm", "torque_std_nm"),
            ("input_power_w", "input_power_w"),
            ("output_power_w", "output_power_w"),
            ("efficiency", "efficiency"),
        ] {
            assert_eq!(
                num(p, mine).to_bits(),
                num(&a, theirs).to_bits(),
                "{mine}: {} vs {}",
                num(p, mine),
                num(&a, theirs)
            );
        }
        let current = a["electrodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| num(e, "current_amplitude_a"))
            .sum::<f64>()
            / 2.0;
        assert_eq!(num(p, "current_amplitude_a").to_bits(), current.to_bits());
        assert!(num(p, "input_power_w") > 0.0);
    }
    // More voltage, a larger wave.
    assert!(num(&points[1], "operating_amplitude_m") > num(&points[0], "operating_amplitude_m"));
    // One job: the same numbers.
    let out1 = dir.join("out1");
    let (code, stdout, err) = study_timed("2-point transient study, --jobs 1", &file, "1", &out1);
    assert_eq!(code, 0, "{stdout}{err}");
    assert_eq!(summary(&out1)["points"], s["points"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn resume_runs_only_the_missing_point() {
    let dir = tmp("resume");
    let file = study(&dir, "t.toml", TRANSIENT);
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let (code, first, err) = usm(&["study", &file, "--out", o]);
    assert_eq!(code, 0, "{first}{err}");
    assert_eq!(first.matches(" ran: ").count(), 2, "{first}");
    let summary1 = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let csv1 = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let s = summary(&out);
    let keys: Vec<String> = s["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["key"].as_str().unwrap().to_string())
        .collect();
    assert_ne!(keys[0], keys[1]);
    let kept = out.join("points").join(format!("{}.json", keys[0]));
    let mtime = std::fs::metadata(&kept).unwrap().modified().unwrap();
    std::fs::remove_file(out.join("points").join(format!("{}.json", keys[1]))).unwrap();
    let (code, second, err) = usm(&["study", &file, "--out", o]);
    assert_eq!(code, 0, "{second}{err}");
    assert_eq!(second.matches(" ran: ").count(), 1, "{second}");
    assert_eq!(second.matches(" cached: ").count(), 1, "{second}");
    assert!(
        second.contains(&format!("[{}] voltage_v=400 ran", keys[1])),
        "{second}"
    );
    assert_eq!(std::fs::metadata(&kept).unwrap().modified().unwrap(), mtime);
    assert_eq!(
        std::fs::read_to_string(out.join("summary.json")).unwrap(),
        summary1
    );
    assert_eq!(
        std::fs::read_to_string(out.join("summary.csv")).unwrap(),
        csv1
    );
    // A changed input is a new point: the key follows the resolved scenario.
    let file2 = study(
        &dir,
        "t2.toml",
        &TRANSIENT.replace("[300.0, 400.0]", "[300.0, 350.0]"),
    );
    let (code, third, err) = usm(&["study", &file2, "--out", o]);
    assert_eq!(code, 0, "{third}{err}");
    assert!(third.contains("voltage_v=300 cached"), "{third}");
    assert!(third.contains("voltage_v=350 ran"), "{third}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn steady_speed_torque_is_monotone_and_mirrors_with_the_phase() {
    let dir = tmp("steady");
    let forward = study(
        &dir,
        "f.toml",
        "engine = \"steady\"\nprotocol = \"speed_torque\"\n[set]\nfrequency_hz = 41000.0\n[[sweep]]\nparameter = \"torque_nm\"\nvalues = [0.05, 0.3, 0.55]\n",
    );
    // The backward wave (phase 180) with the mirrored load.
    let backward = study(
        &dir,
        "b.toml",
        "engine = \"steady\"\nprotocol = \"speed_torque\"\n[set]\nfrequency_hz = 41000.0\nphase_deg = 180.0\n[[sweep]]\nparameter = \"torque_nm\"\nvalues = [-0.05, -0.55]\n",
    );
    let (of, ob) = (dir.join("f"), dir.join("b"));
    let (code, o, e) = usm(&["study", &forward, "--out", of.to_str().unwrap()]);
    assert_eq!(code, 0, "{o}{e}");
    let (code, o, e) = usm(&["study", &backward, "--out", ob.to_str().unwrap()]);
    assert_eq!(code, 0, "{o}{e}");
    let f = summary(&of);
    let b = summary(&ob);
    let fp = f["points"].as_array().unwrap();
    let bp = b["points"].as_array().unwrap();
    let speeds: Vec<f64> = fp.iter().map(|p| num(p, "speed_rpm")).collect();
    eprintln!("speeds at 0.05, 0.3, 0.55 N m: {speeds:?}");
    // Operation quadrant: forward speed, falling as the load torque rises.
    assert!(
        speeds[0] > speeds[1] && speeds[1] > speeds[2] && speeds[2] > 0.0,
        "{speeds:?}"
    );
    // The same point as `usm steady` solves it on its own.
    let direct = steady_speed_rpm(0.05);
    assert!(
        (speeds[0] - direct).abs() < 1e-6 * direct,
        "{speeds:?} vs {direct}"
    );
    for (p, v) in fp.iter().zip([0.05, 0.3, 0.55]) {
        assert!((num(p, "torque_nm") - v).abs() < 1e-9);
        assert!(num(p, "efficiency") > 0.0 && num(p, "efficiency") < 1.0);
        assert!(num(p, "output_power_w") > 0.0);
    }
    for (bk, fk) in [(0, 0), (1, 2)] {
        let (vb, vf) = (num(&bp[bk], "speed_rpm"), num(&fp[fk], "speed_rpm"));
        assert!(vb < 0.0, "{vb}");
        assert!((vb + vf).abs() < 1e-9 * vf.abs(), "{vb} vs {vf}");
        let (ab, af) = (
            num(&bp[bk], "operating_amplitude_m"),
            num(&fp[fk], "operating_amplitude_m"),
        );
        assert!((ab - af).abs() < 1e-9 * af, "{ab} vs {af}");
        // Electrode A's admittance is the mirrored motor's.
        for key in ["admittance_s", "admittance_phase_deg"] {
            let (yb, yf) = (num(&bp[bk], key), num(&fp[fk], key));
            assert!((yb - yf).abs() < 1e-9 * yf.abs(), "{key}: {yb} vs {yf}");
        }
    }
    for ext in ["svg", "png"] {
        assert!(of
            .join(format!("plots/speed_rpm-vs-torque_nm.{ext}"))
            .is_file());
    }
    let csv = std::fs::read_to_string(of.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(
        csv.starts_with("index,key,torque_nm,status,speed_rpm,"),
        "{csv}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn slurm_script_and_collect() {
    let dir = tmp("slurm");
    let file = study(
        &dir,
        "s.toml",
        "engine = \"transient\"\n[set]\nduration_s = 1e-4\n[[sweep]]\nparameter = \"voltage_v\"\nvalues = [300.0, 400.0]\n[[sweep]]\nparameter = \"preload_n\"\nfrom = 200.0\nto = 250.0\npoints = 2\n",
    );
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let sl = dir.join("slurm");
    let (code, stdout, err) = usm(&["study", &file, "--out", o, "--slurm", sl.to_str().unwrap()]);
    assert_eq!(code, 0, "{stdout}{err}");
    let script = std::fs::read_to_string(sl.join("study.sbatch")).unwrap();
    assert!(script.starts_with("#!/bin/bash\n"), "{script}");
    assert!(script.contains("\n#SBATCH --array=0-3\n"), "{script}");
    // 1e-4 s at 0.15 ms per wall second: 0.67 s, doubled, plus 10 minutes.
    assert!(script.contains("\n#SBATCH --time=0-00:10:02\n"), "{script}");
    assert!(script.contains("\n#SBATCH --mem=1G\n"), "{script}");
    let exe = std::fs::canonicalize(env!("CARGO_BIN_EXE_usm")).unwrap();
    let out_abs = std::fs::canonicalize(&out).unwrap();
    let file_abs = std::fs::canonicalize(&file).unwrap();
    let command = format!(
        "exec '{}' study '{}' --point \"$SLURM_ARRAY_TASK_ID\" --out '{}' --quiet\n",
        exe.display(),
        file_abs.display(),
        out_abs.display()
    );
    assert!(script.contains(&command), "{script}\nwanted {command}");
    let (code, stdout, err) = usm(&[
        "study",
        &file,
        "--out",
        o,
        "--slurm",
        sl.to_str().unwrap(),
        "--slurm-time",
        "02:00:00",
        "--slurm-mem",
        "3G",
    ]);
    assert_eq!(code, 0, "{stdout}{err}");
    let script = std::fs::read_to_string(sl.join("study.sbatch")).unwrap();
    assert!(
        script.contains("\n#SBATCH --time=02:00:00\n#SBATCH --mem=3G\n"),
        "{script}"
    );
    // The array tasks, by hand: all but point 2 (voltage 400, preload 200).
    for k in ["0", "1", "3"] {
        let (code, stdout, err) = usm(&["study", &file, "--point", k, "--out", o]);
        assert_eq!(code, 0, "{stdout}{err}");
        assert!(stdout.starts_with(&format!("point {k}/4 ")), "{stdout}");
        assert!(stdout.contains(" ran: "), "{stdout}");
    }
    let (code, stdout, err) = usm(&["study", &file, "--collect", "--out", o]);
    assert_eq!(code, 1, "{stdout}{err}");
    assert!(stdout.contains("collected 3 of 4 points"), "{stdout}");
    assert!(stdout.contains("voltage_v=400 preload_n=200"), "{stdout}");
    assert_eq!(stdout.matches("missing point").count(), 1, "{stdout}");
    assert!(stdout.contains("missing point 2 ["), "{stdout}");
    assert!(err.contains("1 of 4 points missing: [2]"), "{err}");
    let s = summary(&out);
    assert_eq!(s["points"].as_array().unwrap().len(), 3);
    assert_eq!(s["missing"], serde_json::json!([2]));
    let (code, stdout, err) = usm(&["study", &file, "--point", "2", "--out", o]);
    assert_eq!(code, 0, "{stdout}{err}");
    let (code, stdout, err) = usm(&["study", &file, "--collect", "--out", o]);
    assert_eq!(code, 0, "{stdout}{err}");
    assert!(stdout.contains("collected 4 of 4 points"), "{stdout}");
    let (code, _, err) = usm(&["study", &file, "--point", "4", "--out", o]);
    assert_eq!(code, 2);
    assert!(err.contains("--point = 4: must be 0..=3"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--bench` runs the study with one job and with two and prints the
/// speedup (its value is a benchmark's, not asserted here).
#[test]
fn bench_mode_prints_the_speedup() {
    let file = format!("{ROOT}/scenarios/study-transient-smoke.toml");
    let (code, stdout, err) = usm(&["study", &file, "--bench", "--jobs", "2", "--quiet"]);
    assert_eq!(code, 0, "{stdout}{err}");
    assert!(stdout.contains("--jobs 1: "), "{stdout}");
    assert!(stdout.contains("--jobs 2: "), "{stdout}");
    assert_eq!(
        stdout.matches(" ran: ").count(),
        4,
        "no cached point: {stdout}"
    );
    let line = stdout
        .lines()
        .find(|l| l.starts_with("speedup "))
        .unwrap_or_else(|| panic!("no speedup line: {stdout}"));
    assert!(line.contains("x with --jobs 2 ("), "{line}");
    assert!(
        stdout.contains("summaries with --jobs 1 and --jobs 2: identical"),
        "{stdout}"
    );
    assert!(stdout.contains("target 1.8x with 2 jobs: "), "{stdout}");
    let (code, _, err) = usm(&["study", &file, "--bench", "--jobs", "1"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--jobs = 1 with --bench"), "{err}");
    assert!(err.contains("must be at least 2"), "{err}");
    let (code, _, err) = usm(&["study", &file, "--bench", "--out", "/tmp/x"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("'--bench' cannot be used with '--out"),
        "{err}"
    );
}

#[test]
fn bad_study_inputs_name_the_field() {
    let dir = tmp("errors");
    let sweep = "[[sweep]]\nparameter = \"voltage_v\"\nvalues = [300.0]\n";
    let cases: Vec<(String, &str)> = vec![
        (
            format!("engine = \"quantum\"\n{sweep}"),
            "engine = \"quantum\": unknown variant `quantum`, expected `steady` or `transient`",
        ),
        (
            "engine = \"steady\"\n[[sweep]]\nparameter = \"colour\"\nvalues = [1.0]\n".into(),
            "sweep[0].parameter = \"colour\": must be one of frequency_hz",
        ),
        (
            "engine = \"steady\"\n[[sweep]]\nparameter = \"torque_nm\"\nvalues = []\n".into(),
            "sweep[0].values = []: must be a non-empty list",
        ),
        (
            "engine = \"steady\"\n[[sweep]]\nparameter = \"torque_nm\"\nfrom = 0.0\nto = 1.0\npoints = 0\n".into(),
            "sweep[0].points = 0: must be an integer >= 1",
        ),
        (
            "engine = \"steady\"\n[[sweep]]\nparameter = \"torque_nm\"\nfrom = 0.0\n".into(),
            "sweep[0] (torque_nm): must give either values = [...] or all of from, to, points",
        ),
        (
            format!("engine = \"steady\"\nprotocol = \"resonance\"\n{sweep}"),
            "protocol = \"resonance\": must be used with a sweep of frequency_hz",
        ),
        (
            format!("engine = \"transient\"\nstability = true\n{sweep}"),
            "stability = true: must be false with engine = \"transient\"",
        ),
        (
            "engine = \"steady\"\n[[sweep]]\nparameter = \"frequency_hz\"\nvalues = [41000.0, -5.0]\n".into(),
            "point 1 (frequency_hz = -5)",
        ),
        (
            "engine = \"steady\"\n[[sweep]]\nparameter = \"phase_deg\"\nvalues = [90.0]\n".into(),
            "phase_deg",
        ),
        (
            format!("engine = \"steady\"\nspeed = 3\n{sweep}"),
            "unknown field `speed`",
        ),
        (
            format!("engine = \"steady\"\n[set]\nmass = 3.0\n{sweep}"),
            "set.mass = 3: \"mass\": must be one of",
        ),
        (
            "engine = \"transient\"\n[[sweep]]\nparameter = \"friction_law\"\nvalues = [\"smoothed\", \"teflon\"]\n".into(),
            "sweep[0].values[1] = \"teflon\": must be one of \"coulomb\", \"smoothed\", \"slip\"",
        ),
        (
            "engine = \"transient\"\n[[sweep]]\nparameter = \"friction_law\"\nvalues = [0.2]\n".into(),
            "sweep[0].values[0] = 0.2: must be one of \"coulomb\"",
        ),
        (
            "engine = \"transient\"\n[[sweep]]\nparameter = \"torque_nm\"\nvalues = [\"high\"]\n".into(),
            "sweep[0].values[0] = \"high\": must be a finite number",
        ),
        (
            "engine = \"transient\"\n[[sweep]]\nparameter = \"friction_law\"\nfrom = 0.0\nto = 1.0\npoints = 2\n".into(),
            "sweep[0] (friction_law): must give values = [...], names of laws (coulomb, smoothed, slip)",
        ),
        (
            format!("engine = \"transient\"\n[set]\nfriction_law = \"ice\"\n{sweep}"),
            "set.friction_law = ice: must be one of \"coulomb\", \"smoothed\", \"slip\"",
        ),
        (
            format!("engine = \"transient\"\n[set]\npreload_n = \"heavy\"\n{sweep}"),
            "set.preload_n = heavy: must be a number (only friction_law takes a name)",
        ),
        (
            "engine = \"transient\"\n[[sweep]]\nparameter = \"interface_roughness_m\"\nvalues = [-1e-7]\n".into(),
            "point 0 (interface_roughness_m = -0.0000001): motor.interface_roughness_m = -0.0000001: must be a finite number >= 0",
        ),
        (
            "engine = \"transient\"\n[[sweep]]\nparameter = \"layer_relaxation_time_s\"\nvalues = [-4e-7]\n".into(),
            "point 0 (layer_relaxation_time_s = -0.0000004): motor.layer_relaxation_time_s = -0.0000004: must be a finite number >= 0",
        ),
        (
            "engine = \"steady\"\n[[sweep]]\nparameter = \"torque_nm\"\npaired = true\nvalues = [0.1]\n".into(),
            "sweep[0].paired = true: must be false on the first sweep",
        ),
        (
            format!("engine = \"steady\"\n{sweep}[[sweep]]\nparameter = \"layer_shear_stiffness_n_m3\"\npaired = true\nvalues = [1e11, 2e11]\n"),
            "sweep[1].paired = true: must be a sweep with as many values as the one before it (voltage_v: 1 values; layer_shear_stiffness_n_m3: 2)",
        ),
        (
            "engine = \"transient\"\nprotocol = \"resonance_sweep\"\n[[sweep]]\nparameter = \"frequency_hz\"\nvalues = [42000.0, 41000.0]\n[[sweep]]\nparameter = \"voltage_v\"\npaired = true\nvalues = [100.0, 200.0]\n".into(),
            "sweep[1].paired = true: must be false where frequency_hz, the cycle's parameter, is one of the pair",
        ),
        (
            "engine = \"transient\"\n[[sweep]]\nparameter = \"layer_shear_stiffness_n_m3\"\nvalues = [0.0]\n".into(),
            "point 0 (layer_shear_stiffness_n_m3 = 0)",
        ),
    ];
    for (k, (body, needle)) in cases.iter().enumerate() {
        let file = study(&dir, &format!("bad{k}.toml"), body);
        let (code, stdout, err) = usm(&["study", &file, "--out", dir.join("o").to_str().unwrap()]);
        assert_eq!(code, 2, "{body}: {stdout}{err}");
        assert_eq!(err.trim().lines().count(), 1, "{body}: {err}");
        assert!(err.contains(needle), "{body}: {err}\nwanted {needle}");
        assert!(err.contains(&format!("bad{k}.toml")), "{err}");
    }
    // A base that is neither a file nor built in.
    std::fs::write(
        dir.join("nobase.toml"),
        format!("base = \"nowhere.toml\"\nengine = \"steady\"\n{sweep}"),
    )
    .unwrap();
    let (code, _, err) = usm(&["study", dir.join("nobase.toml").to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("base = \"nowhere.toml\": must be a scenario file"),
        "{err}"
    );
    assert!(err.contains("usr60-operation-400v"), "{err}");
    // A built-in base by name.
    std::fs::write(
        dir.join("builtin.toml"),
        "base = \"usr60-operation-400v\"\nengine = \"transient\"\n[set]\nduration_s = 1e-4\n[[sweep]]\nparameter = \"voltage_v\"\nvalues = [300.0]\n",
    )
    .unwrap();
    let (code, stdout, err) = usm(&[
        "study",
        dir.join("builtin.toml").to_str().unwrap(),
        "--out",
        dir.join("b").to_str().unwrap(),
        "--slurm",
        dir.join("sl").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn steady_speed_point_matches_the_torque_point() {
    let dir = tmp("speed");
    // The speed `usm steady` finds at 0.3 N m, prescribed to the rig.
    let single = steady_point(0.3);
    let speed = num(&single, "speed_rpm");
    let file = study(
        &dir,
        "v.toml",
        &format!(
            "engine = \"steady\"\nprotocol = \"speed_torque\"\nstability = true\n[set]\nfrequency_hz = 41000.0\n[[sweep]]\nparameter = \"speed_rpm\"\nvalues = [{speed:?}]\n"
        ),
    );
    let out = dir.join("out");
    let (code, o, e) = usm(&["study", &file, "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{o}{e}");
    let s = summary(&out);
    let p = &s["points"][0];
    // (the decimal text through TOML and JSON may move the last bit)
    assert!((num(p, "speed_rpm") - speed).abs() < 1e-12 * speed);
    let t = num(p, "torque_nm");
    eprintln!(
        "torque at {speed} rpm: {t} N m, growth {}",
        num(p, "largest_growth_rate_per_s")
    );
    assert!((t - 0.3).abs() < 1e-6, "{t}");
    assert!(p["stable"].is_boolean(), "{p}");
    assert!(num(p, "largest_growth_rate_per_s").is_finite());
    // The same state: its contact fraction to the torque's 1e-6.
    let (c, c1) = (num(p, "contact_fraction"), num(&single, "contact_fraction"));
    assert!((c - c1).abs() < 1e-6 * c1, "{c} vs {c1}");
    // Stability computed: the growth against the swept speed and against
    // the contact fraction (the quantity its boundary follows).
    for stem in [
        "largest_growth_rate-vs-speed_rpm",
        "largest_growth_rate-vs-contact_fraction",
    ] {
        for ext in ["svg", "png"] {
            let f = out.join("plots").join(format!("{stem}.{ext}"));
            assert!(f.metadata().is_ok_and(|m| m.len() > 0), "{}", f.display());
        }
    }
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(
        csv.lines().next().unwrap().contains(",contact_fraction,"),
        "{csv}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A 2-speed cycle (300 rpm down, 100 rpm, 300 rpm up) of 0.2 ms settling
/// and 0.1 ms averaging per point, from usr60-operation-400v's start (still at
/// 43.5 kHz: its frequency sweep starts at 0.3 ms).
fn cycle_body(s2: f64) -> String {
    format!(
        "engine = \"transient\"\nprotocol = \"speed_cycle\"\nsettle_s = 2e-4\naverage_s = 1e-4\n[[sweep]]\nparameter = \"speed_rpm\"\nvalues = [300.0, {s2:?}]\n"
    )
}

fn rotor_states(mcap: &Path) -> Vec<(u64, Value)> {
    usm::record::read_messages_as::<Value>(mcap, "/rotor/state").unwrap()
}

#[test]
fn speed_cycle_warm_starts_each_point_from_the_previous_end() {
    let dir = tmp("cycle");
    let file = study(&dir, "c.toml", &cycle_body(100.0));
    let out = dir.join("out");
    let (code, stdout, err) = study_timed(
        "3-point speed cycle (0.9 ms of motor time)",
        &file,
        "2",
        &out,
    );
    assert_eq!(code, 0, "{stdout}{err}");
    assert!(
        stdout.contains("speed_cycle: 1 chain of 3 points; a chain's points run one after another"),
        "{stdout}"
    );
    let s = summary(&out);
    assert_eq!(s["protocol"], "speed_cycle");
    let points = s["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    let want = [(300.0, "down"), (100.0, "down"), (300.0, "up")];
    // Each point runs 0.3 ms after the previous one's end.
    for (k, (p, (speed, path))) in points.iter().zip(want).enumerate() {
        assert_eq!(p["index"].as_u64(), Some(k as u64));
        assert_eq!(p["path"], path, "{p}");
        assert_eq!(p["inputs"][0][1].as_f64(), Some(speed));
        assert_eq!(p["status"], "ok", "{p}");
        // The prescribed speed is constant in the window (the ramp takes the
        // first quarter of settle_s): its mean is the speed to rounding.
        assert!(
            (num(p, "speed_rpm") - speed).abs() < 1e-9 * speed,
            "{} vs {speed}",
            num(p, "speed_rpm")
        );
        assert!(num(p, "speed_std_rpm") < 1e-9 * speed, "{p}");
        let end = 3e-4 * (k + 1) as f64;
        assert!((num(p, "window_to_s") - end).abs() < 1e-15, "{p}");
        assert!(
            (num(p, "window_from_s") - (end - 1e-4)).abs() < 1e-15,
            "{p}"
        );
        assert!(num(p, "operating_amplitude_m") > 0.0);
        assert!(num(p, "current_amplitude_a") > 0.0);
        // (the input power may be negative: a rotor driven faster than the
        // wave feeds power back)
        assert!(num(p, "input_power_w").is_finite());
        assert!(num(p, "reactive_power_var").is_finite());
        assert!(p["beating_verdict"].is_string(), "{p}");
        assert!(num(p, "beating_depth") >= 0.0);
        assert!(p["growing_harmonics"].is_u64(), "{p}");
    }
    let key = |k: usize| points[k]["key"].as_str().unwrap().to_string();
    let mcap = |k: usize| out.join("points").join(format!("{}.mcap", key(k)));
    // The up point starts where the 100 rpm point ended: the checkpoint it
    // stored is the last of point 1's file, to the bit, and its first rotor
    // sample is point 1's last (time, angle and the speed of 100 rpm, not
    // the 300 rpm of its own prescription or of the base's start).
    let ends: Vec<(u64, usm::sim::run::Checkpoint)> =
        usm::record::read_messages_as(mcap(1), "/checkpoint").unwrap();
    let warm: usm::sim::run::Checkpoint =
        serde_json::from_slice(&usm::record::read_attachment(mcap(2), "warm_start.json").unwrap())
            .unwrap();
    assert_eq!(&warm, &ends.last().unwrap().1);
    assert!((warm.t_s - 6e-4).abs() < 1e-15, "{}", warm.t_s);
    let before = rotor_states(&mcap(1));
    let after = rotor_states(&mcap(2));
    let (t_last, last) = before.last().unwrap();
    let (t_first, first) = &after[0];
    // The restart state is the up file's first sample, at point 1's end
    // (point 1's last sample is the last of its sampling grid, before that).
    assert_eq!(*t_first, (warm.t_s * 1e9).round() as u64);
    assert!(
        t_first >= t_last && t_first - t_last < 1_000,
        "{t_first} {t_last}"
    );
    let v = num(first, "speed_rpm");
    assert!((v - 100.0).abs() < 1e-9 * 100.0, "first up speed {v}");
    // The angle goes on from point 1's at 100 rpm = 600 deg/s; the log
    // times are whole nanoseconds, so dt is known to 1 ns, 6e-7 deg (a
    // restart at the base's state would be at angle 0, 0.75 deg away).
    let dt = (t_first - t_last) as f64 * 1e-9;
    let angle = num(last, "angle_deg") + 600.0 * dt;
    assert!(
        (num(first, "angle_deg") - angle).abs() < 1e-6,
        "{} vs {angle}",
        num(first, "angle_deg")
    );
    // Point 1 itself starts at 300 rpm (point 0's end) and ramps to 100.
    let (_, first1) = &rotor_states(&mcap(1))[0];
    assert!((num(first1, "speed_rpm") - 300.0).abs() < 1e-9 * 300.0);
    // The hysteresis: one speed on both paths.
    let h = &s["hysteresis"];
    let pairs = h["pairs"].as_array().unwrap();
    assert_eq!(pairs.len(), 1, "{h}");
    let d = num(&pairs[0], "torque_up_nm") - num(&pairs[0], "torque_down_nm");
    assert_eq!(num(&pairs[0], "difference_nm"), d);
    assert_eq!(
        num(&pairs[0], "torque_down_nm"),
        num(&points[0], "torque_nm")
    );
    assert_eq!(num(&pairs[0], "torque_up_nm"), num(&points[2], "torque_nm"));
    assert_eq!(num(h, "largest_abs_difference_nm"), d.abs());
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(csv.starts_with("index,key,path,speed_rpm,status,"), "{csv}");
    assert!(csv.contains("# hysteresis: speed_rpm,"), "{csv}");
    for ext in ["svg", "png"] {
        assert!(out
            .join(format!("plots/torque_nm-vs-speed_rpm.{ext}"))
            .is_file());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn speed_cycle_resumes_point_by_point_along_the_cycle() {
    let dir = tmp("cycle-resume");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let file = study(&dir, "c.toml", &cycle_body(100.0));
    let (code, first, err) = usm(&["study", &file, "--out", o]);
    assert_eq!(code, 0, "{first}{err}");
    assert_eq!(first.matches(" ran: ").count(), 3, "{first}");
    let summary1 = std::fs::read_to_string(out.join("summary.json")).unwrap();
    // The same study again: nothing runs, the same summary.
    let (code, again, err) = usm(&["study", &file, "--out", o]);
    assert_eq!(code, 0, "{again}{err}");
    assert_eq!(again.matches(" cached: ").count(), 3, "{again}");
    assert_eq!(again.matches(" ran: ").count(), 0, "{again}");
    assert_eq!(
        std::fs::read_to_string(out.join("summary.json")).unwrap(),
        summary1
    );
    // The second speed changed: point 0 is kept, 1 and 2 run again; point 2
    // (300 rpm up) has the same speed as before but starts from another state.
    let file2 = study(&dir, "c2.toml", &cycle_body(150.0));
    let (code, third, err) = usm(&["study", &file2, "--out", o]);
    assert_eq!(code, 0, "{third}{err}");
    assert!(third.contains("speed_rpm=300 down cached"), "{third}");
    assert!(third.contains("speed_rpm=150 down ran"), "{third}");
    assert!(third.contains("speed_rpm=300 up ran"), "{third}");
    assert_eq!(third.matches(" ran: ").count(), 2, "{third}");
    let s1: Value = serde_json::from_str(&summary1).unwrap();
    let s2 = summary(&out);
    assert_eq!(s2["points"][0], s1["points"][0]);
    assert_ne!(s2["points"][2]["key"], s1["points"][2]["key"]);
    assert!((num(&s2["points"][1], "speed_rpm") - 150.0).abs() < 1e-9 * 150.0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_speed_cycle_inputs_name_the_key() {
    let dir = tmp("cycle-errors");
    let speeds = "[[sweep]]\nparameter = \"speed_rpm\"\nvalues = [300.0, 100.0]\n";
    let cases: Vec<(String, &str)> = vec![
        (
            format!("engine = \"steady\"\nprotocol = \"speed_cycle\"\nsettle_s = 1e-3\n{speeds}"),
            "settle_s = 0.001: must be given only with engine = \"transient\" (engine = \"steady\": each point of \"speed_cycle\" is a steady state",
        ),
        (
            "engine = \"transient\"\nprotocol = \"speed_cycle\"\n[[sweep]]\nparameter = \"voltage_v\"\nvalues = [300.0]\n".into(),
            "protocol = \"speed_cycle\": must be used with a [[sweep]] of speed_rpm (swept: [voltage_v])",
        ),
        (
            "engine = \"transient\"\nprotocol = \"speed_cycle\"\n[[sweep]]\nparameter = \"speed_rpm\"\nvalues = [300.0, 100.0, 200.0]\n".into(),
            "sweep[0].values[2] = 200: must be below the value before it (100): speed_cycle's values run one way",
        ),
        (
            format!("engine = \"transient\"\nprotocol = \"speed_cycle\"\n{speeds}[[sweep]]\nparameter = \"torque_nm\"\nvalues = [0.1]\n"),
            "sweep: speed_rpm and torque_nm are both swept",
        ),
        (
            format!("engine = \"transient\"\nprotocol = \"speed_cycle\"\n{speeds}[[sweep]]\nparameter = \"duration_s\"\nvalues = [1e-3]\n"),
            "sweep[1].parameter = \"duration_s\": must be a family parameter other than duration_s and torque_nm with protocol = \"speed_cycle\"",
        ),
        (
            format!("engine = \"transient\"\nprotocol = \"speed_cycle\"\nstart_speed_rpm = 1.0\n{speeds}"),
            "start_speed_rpm = 1: must be given only with protocol = \"resonance_sweep\" (protocol = \"speed_cycle\")",
        ),
        (
            format!("engine = \"transient\"\nprotocol = \"speed_cycle\"\nsettle_s = -1e-3\n{speeds}"),
            "settle_s = -0.001: must be a finite time > 0 (s)",
        ),
        (
            "engine = \"steady\"\nprotocol = \"speed_torque\"\none_way = true\n[[sweep]]\nparameter = \"torque_nm\"\nvalues = [0.1]\n".into(),
            "one_way = true: must be given only with protocol = \"speed_cycle\" or \"resonance_sweep\" (protocol = \"speed_torque\")",
        ),
    ];
    for (k, (body, needle)) in cases.iter().enumerate() {
        let file = study(&dir, &format!("bad{k}.toml"), body);
        let (code, stdout, err) = usm(&["study", &file, "--out", dir.join("o").to_str().unwrap()]);
        assert_eq!(code, 2, "{body}: {stdout}{err}");
        assert_eq!(err.trim().lines().count(), 1, "{body}: {err}");
        assert!(err.contains(needle), "{body}: {err}\nwanted {needle}");
        assert!(err.contains(&format!("bad{k}.toml")), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A speed cycle over a family of two voltages, its speeds ascending: two
/// chains of three points (100 rpm up to 300 and back down), run in
/// parallel. Each chain gives, to the bit, what the same cycle gives as a
/// study of its own (the chains share nothing), and the same keys.
#[test]
fn cycle_families_are_parallel_chains_equal_to_their_own_cycles() {
    let dir = tmp("cycle-family");
    let speeds = "[[sweep]]\nparameter = \"speed_rpm\"\nvalues = [100.0, 300.0]\n";
    let head =
        "engine = \"transient\"\nprotocol = \"speed_cycle\"\nsettle_s = 2e-4\naverage_s = 1e-4\n";
    let family = study(
        &dir,
        "family.toml",
        &format!("{head}[[sweep]]\nparameter = \"voltage_v\"\nvalues = [300.0, 400.0]\n{speeds}"),
    );
    let out = dir.join("family");
    let (code, stdout, err) = study_timed("2 chains of 3 points", &family, "2", &out);
    assert_eq!(code, 0, "{stdout}{err}");
    assert!(
        stdout.contains("speed_cycle: 2 chains of 3 points"),
        "{stdout}"
    );
    let s = summary(&out);
    let points = s["points"].as_array().unwrap();
    assert_eq!(points.len(), 6);
    // Ascending speeds: up first, then back down without repeating 300.
    let want = [(100.0, "up"), (300.0, "up"), (100.0, "down")];
    for (k, p) in points.iter().enumerate() {
        let (speed, path) = want[k % 3];
        let voltage = if k < 3 { 300.0 } else { 400.0 };
        assert_eq!(p["chain"].as_u64(), Some((k / 3) as u64), "{p}");
        assert_eq!(p["path"], path, "{p}");
        assert_eq!(p["inputs"][0][0], "voltage_v");
        assert_eq!(p["inputs"][0][1].as_f64(), Some(voltage));
        assert_eq!(p["inputs"][1][1].as_f64(), Some(speed));
        assert_eq!(p["status"], "ok", "{p}");
    }
    // One summary per chain; the top-level ones belong to single cycles.
    assert!(s.get("hysteresis").is_none(), "{s}");
    let chains = s["chains"].as_array().unwrap();
    assert_eq!(chains.len(), 2);
    for (c, chain) in chains.iter().enumerate() {
        let pair = &chain["hysteresis"]["pairs"][0];
        assert_eq!(num(pair, "speed_rpm"), 100.0);
        assert_eq!(num(pair, "torque_up_nm"), num(&points[3 * c], "torque_nm"));
        assert_eq!(
            num(pair, "torque_down_nm"),
            num(&points[3 * c + 2], "torque_nm")
        );
    }
    // The 400 V chain alone, as its own study.
    let single = study(
        &dir,
        "single.toml",
        &format!("{head}[set]\nvoltage_v = 400.0\n{speeds}"),
    );
    let out1 = dir.join("single");
    let (code, stdout, err) = study_timed("the 400 V chain alone", &single, "1", &out1);
    assert_eq!(code, 0, "{stdout}{err}");
    let alone = summary(&out1);
    let alone = alone["points"].as_array().unwrap();
    assert_eq!(alone.len(), 3);
    for (a, f) in alone.iter().zip(&points[3..]) {
        assert_eq!(a["key"], f["key"], "the same resolved scenario");
        for field in [
            "speed_rpm",
            "torque_nm",
            "torque_std_nm",
            "operating_amplitude_m",
            "input_power_w",
        ] {
            assert_eq!(a[field].as_f64(), f[field].as_f64(), "{field}");
        }
    }
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(
        csv.starts_with("index,key,path,chain,voltage_v,speed_rpm,status,"),
        "{csv}"
    );
    assert!(csv.contains("# chain 1: voltage_v=400\n"), "{csv}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A friction-law family: the sweep's values are the laws' names, the
/// resolved scenario of each point has that law, and it is the same point
/// (the same key, so the same numbers) as a study setting the law in
/// `[set]`. The laws give different motors from the same start.
#[test]
fn friction_law_family_sets_the_law_of_each_point() {
    let dir = tmp("law-family");
    let head = "engine = \"transient\"\n[set]\nduration_s = 1e-4\n";
    let family = study(
        &dir,
        "family.toml",
        &format!(
            "{head}[[sweep]]\nparameter = \"friction_law\"\nvalues = [\"coulomb\", \"slip\"]\n"
        ),
    );
    let out = dir.join("family");
    let (code, stdout, err) = study_timed("2 laws, 0.1 ms each", &family, "2", &out);
    assert_eq!(code, 0, "{stdout}{err}");
    assert!(stdout.contains("friction_law=slip"), "{stdout}");
    let s = summary(&out);
    let points = s["points"].as_array().unwrap();
    assert_eq!(
        points[0]["inputs"][0],
        serde_json::json!(["friction_law", "coulomb"])
    );
    assert_eq!(
        points[1]["inputs"][0],
        serde_json::json!(["friction_law", "slip"])
    );
    for (p, law) in points.iter().zip(["coulomb", "slip"]) {
        let key = p["key"].as_str().unwrap();
        let toml = std::fs::read_to_string(out.join("points").join(format!("{key}.toml"))).unwrap();
        let sc: toml::Table = toml.parse().unwrap();
        assert_eq!(sc["friction"]["law"].as_str(), Some(law), "{toml}");
    }
    let (t0, t1) = (num(&points[0], "torque_nm"), num(&points[1], "torque_nm"));
    assert!(t0 != t1, "the laws gave the same torque {t0}");
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(csv.contains(",slip,ok,"), "{csv}");
    let single = study(
        &dir,
        "single.toml",
        "engine = \"transient\"\n[set]\nduration_s = 1e-4\nfriction_law = \"slip\"\n[[sweep]]\nparameter = \"duration_s\"\nvalues = [1e-4]\n",
    );
    let out1 = dir.join("single");
    let (code, stdout, err) = study_timed("the slip law set", &single, "1", &out1);
    assert_eq!(code, 0, "{stdout}{err}");
    assert_eq!(summary(&out1)["points"][0]["key"], points[1]["key"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A steady speed cycle: each point is followed from the previous one's
/// state along its branch. On a branch without folds the quasi-static
/// cycle has no history: every point is the state `usm steady --speed-rpm`
/// finds on its own (to the Newton tolerance), the same going down and up,
/// and no point jumped.
#[test]
fn steady_speed_cycle_points_are_the_single_point_states() {
    let dir = tmp("steady-cycle");
    let base = format!("{ROOT}/scenarios/usr60-operation-one-wave.toml");
    let speeds = [363.5791, 250.0, 150.0];
    let path = dir.join("c.toml");
    std::fs::write(
        &path,
        format!(
            "base = \"{base}\"\nengine = \"steady\"\nprotocol = \"speed_cycle\"\n[set]\nfrequency_hz = 41000.0\n[[sweep]]\nparameter = \"speed_rpm\"\nvalues = {speeds:?}\n"
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let (code, stdout, err) =
        study_timed("steady 5-point cycle", path.to_str().unwrap(), "1", &out);
    assert_eq!(code, 0, "{stdout}{err}");
    let s = summary(&out);
    let points = s["points"].as_array().unwrap();
    assert_eq!(points.len(), 5);
    // The same speeds as single points, each solved cold.
    let single = dir.join("single.toml");
    std::fs::write(
        &single,
        format!(
            "base = \"{base}\"\nengine = \"steady\"\n[set]\nfrequency_hz = 41000.0\n[[sweep]]\nparameter = \"speed_rpm\"\nvalues = {speeds:?}\n"
        ),
    )
    .unwrap();
    let out1 = dir.join("single");
    let (code, stdout, err) = study_timed(
        "3 single steady points",
        single.to_str().unwrap(),
        "2",
        &out1,
    );
    assert_eq!(code, 0, "{stdout}{err}");
    let single = summary(&out1);
    let single = single["points"].as_array().unwrap();
    for p in points {
        let followed = if p["index"] == 0 { None } else { Some(false) };
        assert_eq!(p["jumped"].as_bool(), followed, "{p}");
        let v = p["inputs"][0][1].as_f64().unwrap();
        let one = single
            .iter()
            .find(|q| q["inputs"][0][1].as_f64() == Some(v))
            .unwrap();
        let (t, t1) = (num(p, "torque_nm"), num(one, "torque_nm"));
        // Both Newton solves end below a scaled residual of 1e-10; the
        // torque scale is 0.5 N m.
        assert!(
            (t - t1).abs() < 1e-7,
            "{v} rpm: cycle {t} N m, single point {t1} N m"
        );
        let (a, a1) = (
            num(p, "operating_amplitude_m"),
            num(one, "operating_amplitude_m"),
        );
        assert!((a / a1 - 1.0).abs() < 1e-7, "{v} rpm: {a} vs {a1}");
    }
    let h = &s["hysteresis"];
    assert!(num(h, "largest_abs_difference_nm") < 1e-7, "{h}");
    // `one_way = true`: the way down only, the cycle's first three points
    // to the bit (the same scenarios, so the same keys).
    let one_way = dir.join("one-way.toml");
    std::fs::write(
        &one_way,
        format!(
            "base = \"{base}\"\nengine = \"steady\"\nprotocol = \"speed_cycle\"\none_way = true\n[set]\nfrequency_hz = 41000.0\n[[sweep]]\nparameter = \"speed_rpm\"\nvalues = {speeds:?}\n"
        ),
    )
    .unwrap();
    let out2 = dir.join("one-way");
    let (code, stdout, err) = study_timed(
        "steady one-way cycle",
        one_way.to_str().unwrap(),
        "1",
        &out2,
    );
    assert_eq!(code, 0, "{stdout}{err}");
    let down = summary(&out2);
    let down = down["points"].as_array().unwrap();
    assert_eq!(down.len(), speeds.len());
    for (d, p) in down.iter().zip(points) {
        assert_eq!(d["path"], "down", "{d}");
        assert_eq!(d["key"], p["key"]);
        assert_eq!(d["torque_nm"], p["torque_nm"]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two `usm study` runs into one folder would write the same points' files
/// at once: the second is refused while the first runs (naming its pid),
/// the first finishes normally and removes its lock, and a lock left by a
/// process that is gone (killed) is taken over.
#[test]
fn a_second_study_into_the_same_folder_is_refused_while_one_runs() {
    let dir = tmp("lock");
    // Two transient points of 1 ms: seconds of work.
    let file = study(
        &dir,
        "t.toml",
        &TRANSIENT.replace("duration_s = 1e-4", "duration_s = 1e-3"),
    );
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let mut first = std::process::Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(["study", &file, "--out", o, "--quiet", "--jobs", "1"])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let lock = out.join(".usm-study.lock");
    let t0 = std::time::Instant::now();
    while !lock.is_file() {
        assert!(t0.elapsed().as_secs() < 60, "no lock appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let (code, stdout, err) = usm(&["study", &file, "--out", o]);
    assert_eq!(code, 2, "{stdout}{err}");
    assert!(
        err.contains(&format!(
            "another usm study (pid {}) is running into this folder",
            first.id()
        )),
        "{err}"
    );
    assert!(first.wait().unwrap().success());
    assert!(!lock.exists(), "the lock outlived its run");
    // A stale lock: the pid of a process that has exited.
    let mut gone = std::process::Command::new("true").spawn().unwrap();
    gone.wait().unwrap();
    std::fs::write(&lock, format!("{}\n", gone.id())).unwrap();
    let (code, again, err) = usm(&["study", &file, "--out", o]);
    assert_eq!(code, 0, "{again}{err}");
    assert_eq!(again.matches(" cached: ").count(), 2, "{again}");
    assert!(!lock.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A sweep paired with the one before it (`paired = true`) shares its axis:
/// two pairs are two points, not the four of the grid, each carrying both
/// values into its scenario; crossed with a third sweep the pairs repeat
/// for each of its values, the first axis outermost.
#[test]
fn a_paired_sweep_takes_its_values_together() {
    let dir = tmp("paired");
    let pairs = "[[sweep]]\nparameter = \"layer_shear_stiffness_n_m3\"\nvalues = [2.5e11, 3e11]\n[[sweep]]\nparameter = \"interface_roughness_m\"\npaired = true\nvalues = [3.016e-7, 3.905e-7]\n";
    let file = study(
        &dir,
        "paired.toml",
        &format!("engine = \"transient\"\n[set]\nduration_s = 1e-4\n{pairs}"),
    );
    let out = dir.join("paired");
    let (code, stdout, err) = study_timed("2 pairs, 0.1 ms each", &file, "2", &out);
    assert_eq!(code, 0, "{stdout}{err}");
    let s = summary(&out);
    let points = s["points"].as_array().unwrap();
    assert_eq!(points.len(), 2, "{s}");
    for (p, (k, r)) in points.iter().zip([(2.5e11, 3.016e-7), (3e11, 3.905e-7)]) {
        assert_eq!(
            p["inputs"],
            serde_json::json!([
                ["layer_shear_stiffness_n_m3", k],
                ["interface_roughness_m", r]
            ])
        );
        let key = p["key"].as_str().unwrap();
        let toml = std::fs::read_to_string(out.join("points").join(format!("{key}.toml"))).unwrap();
        let sc: toml::Table = toml.parse().unwrap();
        assert_eq!(
            sc["overrides"]["layer_shear_stiffness_n_m3"].as_float(),
            Some(k),
            "{toml}"
        );
        assert_eq!(
            sc["motor"]["interface_roughness_m"].as_float(),
            Some(r),
            "{toml}"
        );
    }
    // Crossed with the voltage: 2 x 2 points, the pair outermost.
    let crossed = study(
        &dir,
        "crossed.toml",
        &format!("engine = \"transient\"\n[set]\nduration_s = 1e-4\n{pairs}[[sweep]]\nparameter = \"voltage_v\"\nvalues = [300.0, 400.0]\n"),
    );
    let (code, stdout, err) = usm(&[
        "study",
        &crossed,
        "--out",
        dir.join("crossed").to_str().unwrap(),
        "--slurm",
        dir.join("sl").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}{err}");
    let script = std::fs::read_to_string(dir.join("sl").join("study.sbatch")).unwrap();
    assert!(script.contains("--array=0-3"), "{script}");
    let _ = std::fs::remove_dir_all(&dir);
}
