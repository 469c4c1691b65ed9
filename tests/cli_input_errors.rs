//! Bad input: non-zero exit and one clear line naming the field, the value and what is allowed.

use std::path::PathBuf;
use std::process::Command;

fn usm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_usm"))
}

fn scenario_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("usm-cli-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `usm <args>` and returns (exit code, stderr).
fn run(args: &[&str]) -> (i32, String) {
    let out = usm().args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8(out.stderr).unwrap(),
    )
}

/// Asserts exit code 2 and a single stderr line containing every fragment.
fn assert_one_line_error(name: &str, toml: &str, fragments: &[&str]) {
    let path = scenario_file(name, toml);
    for cmd in [
        vec!["modes", path.to_str().unwrap()],
        vec!["scenario", "check", path.to_str().unwrap()],
    ] {
        let (code, err) = run(&cmd);
        assert_single_line(&format!("{name} {cmd:?}"), code, &err, fragments);
    }
}

/// Exit code 2 and a single stderr line containing every fragment.
fn assert_single_line(what: &str, code: i32, err: &str, fragments: &[&str]) {
    assert_eq!(code, 2, "{what}: exit code; stderr: {err}");
    let lines: Vec<_> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{what}: one line expected, got {err:?}");
    for f in fragments {
        assert!(lines[0].contains(f), "{what}: {:?} lacks {f:?}", lines[0]);
    }
}

#[test]
fn unknown_key() {
    assert_one_line_error(
        "unknown.toml",
        "[motor]\nstator_hieght_m = 0.005\n",
        &[
            "unknown field `stator_hieght_m`",
            "unknown.toml:2",
            "stator_height_m",
        ],
    );
    assert_one_line_error(
        "unknown_top.toml",
        "bogus = 1\n",
        &["unknown field `bogus`", "motor"],
    );
}

#[test]
fn zero_and_negative_thickness() {
    assert_one_line_error(
        "zero.toml",
        "[motor]\npiezo_height_m = 0.0\n",
        &["motor.piezo_height_m", "= 0", "> 0"],
    );
    assert_one_line_error(
        "negative.toml",
        "[motor]\nlayer_height_m = -1e-4\n",
        &["motor.layer_height_m", "-0.0001", "> 0"],
    );
}

#[test]
fn poisson_ratio_at_or_above_one_half() {
    assert_one_line_error(
        "poisson.toml",
        "[motor]\nlayer_poisson_ratio = 0.5\n",
        &["motor.layer_poisson_ratio", "0.5", "< 0.5"],
    );
    assert_one_line_error(
        "poisson2.toml",
        "[motor]\nlayer_poisson_ratio = 0.7\n",
        &["motor.layer_poisson_ratio", "0.7", "< 0.5"],
    );
}

#[test]
fn harmonics_below_n_waves() {
    assert_one_line_error(
        "harmonics.toml",
        "[model]\nn_waves = 3\nharmonics = 2\n",
        &["model.harmonics", "= 2", ">= model.n_waves = 3"],
    );
}

#[test]
fn non_finite_numbers() {
    assert_one_line_error(
        "nan.toml",
        "[excitation]\nfrequency_hz = nan\n",
        &["excitation.frequency_hz", "NaN", "finite"],
    );
    assert_one_line_error(
        "inf.toml",
        "[motor]\nrotor_youngs_modulus_pa = inf\n",
        &["motor.rotor_youngs_modulus_pa", "inf", "finite"],
    );
}

#[test]
fn missing_and_unreadable_file() {
    let (code, err) = run(&["modes", "/nonexistent/usm/scenario.toml"]);
    assert_eq!(code, 2);
    assert_eq!(err.lines().count(), 1);
    assert!(err.contains("/nonexistent/usm/scenario.toml") && err.contains("cannot read"));
    // A directory is not a readable scenario file.
    let dir = std::env::temp_dir();
    let (code, err) = run(&["scenario", "check", dir.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert_eq!(err.lines().count(), 1);
    assert!(err.contains("cannot read scenario file"));
}

#[test]
fn override_contradicting_calibration() {
    assert_one_line_error(
        "conflict.toml",
        "[overrides]\nstator_bending_stiffness_n_m = 300.0\n",
        &[
            "overrides.stator_bending_stiffness_n_m = 300",
            "calibration.enabled = true",
            "calibration.enabled = false",
        ],
    );
    // Without calibration the override is accepted and reported with its origin.
    let path = scenario_file(
        "override_ok.toml",
        "[calibration]\nenabled = false\n[overrides]\nstator_bending_stiffness_n_m = 300.0\n",
    );
    let out = usm()
        .args(["scenario", "check", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("stator.bending_stiffness_n_m"))
        .unwrap();
    assert!(
        line.contains("3.000000e2") && line.contains("scenario"),
        "{line}"
    );
}

#[test]
fn bad_enum_and_type() {
    assert_one_line_error(
        "enum.toml",
        "[friction]\nlaw = \"viscous\"\n",
        &["unknown variant `viscous`", "coulomb", "smoothed", "slip"],
    );
    assert_one_line_error(
        "type.toml",
        "[model]\nn_waves = \"three\"\n",
        &["invalid type", "u32"],
    );
}

#[test]
fn sector_must_divide_ring() {
    assert_one_line_error(
        "sector.toml",
        "[model]\nn_waves = 4\n",
        &["model.n_waves", "= 4", "divides model.ring_waves = 9"],
    );
}

#[test]
fn scenario_check_prints_values_with_units_and_origins() {
    let path = scenario_file("check.toml", "[motor]\nrotor_height_m = 0.0035\n");
    let out = usm()
        .args(["scenario", "check", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let find = |name: &str| {
        text.lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("{name} missing"))
    };
    assert!(find("motor.rotor_height_m ").contains("scenario"));
    assert!(find("motor.rotor_height_m ").contains(" m "));
    assert!(find("motor.stator_height_m ").contains("preset"));
    assert!(find("motor.stator_youngs_modulus_pa ").contains("calibrated"));
    assert!(find("rotor.bending_stiffness_n_m ").contains("derived"));
    assert!(find("stator.operating_mode_hz ").contains("3.870000e4"));
}

#[test]
fn modes_prints_three_tables_and_json() {
    let out = usm().arg("modes").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for t in [
        "(a) Free stator",
        "(b) Free rotor",
        "(c) Stator and rotor in full contact",
    ] {
        assert!(text.contains(t), "{t} missing");
    }
    let out = usm().args(["modes", "--json"]).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let op = &v["free_stator"][3];
    assert_eq!(op["m"], 3);
    assert!((op["frequency_hz"].as_f64().unwrap() - 38_700.0).abs() < 1e-5);
    assert_eq!(v["coupled_lower"].as_array().unwrap().len(), 16);
    assert_eq!(v["coupled_upper"].as_array().unwrap().len(), 16);
}

#[test]
fn a_drive_beyond_the_piezo_layers_field_limit() {
    // 1e9 V over the 1 mm layer is 1e6 kV/mm; the preset's limit is
    // 1 kV/mm (motor.piezo_max_field_v_m), so 1000 V.
    assert_one_line_error(
        "voltage.toml",
        "[excitation]\nvoltage_a_v = 1e9\n",
        &["excitation.voltage_a_v", "1000000000", "at most 1000 V"],
    );
    assert_one_line_error(
        "voltage_schedule.toml",
        "[[schedule]]\ntime_s = 1e-3\nquantity = \"voltage_b_v\"\nvalue = 1500.0\n",
        &["schedule[0].value", "1500", "at most 1000 V"],
    );
    // A thinner layer lowers it with the same field.
    assert_one_line_error(
        "voltage_thin.toml",
        "[motor]\npiezo_height_m = 2e-4\n[excitation]\nvoltage_a_v = 300.0\n",
        &["excitation.voltage_a_v", "at most 200 V"],
    );
}

#[test]
fn a_schedule_to_an_absurd_frequency_is_refused_before_it_runs() {
    // 1e15 Hz from 1 ms on: the period bound counts the scheduled
    // frequency, 4e12 periods in the preset's 5 ms.
    let text = "[[schedule]]\ntime_s = 1e-3\nquantity = \"frequency_hz\"\nvalue = 1e15\n";
    assert_one_line_error(
        "frequency_schedule.toml",
        text,
        &[
            "simulation.duration_s",
            "at most 1e7 excitation periods",
            "1e15 Hz",
        ],
    );
    let path = scenario_file("frequency_schedule_run.toml", text);
    let (code, err) = run(&["run", path.to_str().unwrap(), "--quiet", "-o", "/dev/null"]);
    assert_eq!((code, err.lines().count()), (2, 1), "{err}");
    // Within the period bound, the frequency bound: the free stator's
    // highest retained mode (harmonic 15 of the preset, 380.0 kHz).
    assert_one_line_error(
        "frequency_mode.toml",
        "[simulation]\nduration_s = 1e-3\n[[schedule]]\ntime_s = 1e-4\nquantity = \"frequency_hz\"\nvalue = 1e6\n",
        &["schedule[0].value", "at most 3.799895e5 Hz", "model.harmonics = 15"],
    );
    assert_one_line_error(
        "frequency_start.toml",
        "[excitation]\nfrequency_hz = 4e5\n",
        &["excitation.frequency_hz", "at most 3.799895e5 Hz"],
    );
    // --duration-s is held to the same count.
    let path = scenario_file(
        "frequency_ok.toml",
        "[[schedule]]\ntime_s = 1e-3\nquantity = \"frequency_hz\"\nvalue = 3e5\n",
    );
    let (code, err) = run(&[
        "run",
        path.to_str().unwrap(),
        "--duration-s",
        "40",
        "--quiet",
        "-o",
        "/dev/null",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--duration-s") && err.contains("at most 1e7 excitation periods"),
        "{err}"
    );
}

/// A reader that stops early (`usm modes | head -1`) ends `usm` by SIGPIPE,
/// as it ends `cat`, without a panic message: the pipe's read end is closed
/// before `usm modes` prints its first line.
#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_usm_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let mut child = usm()
        .arg("modes")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    // SIGPIPE is signal 13 on Linux and the BSDs.
    assert_eq!(out.status.signal(), Some(13), "{:?}", out.status);
}

/// `usm bench`'s layer options: one line naming the option, the value and
/// what is allowed, before any run; and `simulation.layer_pressure` in a
/// scenario names the allowed values.
#[test]
fn bench_layer_options_and_the_layer_pressure_key() {
    for (args, fragments) in [
        (
            vec!["bench", "--layer-pressure", "smeared"],
            vec!["--layer-pressure = smeared", "cell or point"],
        ),
        (
            vec!["bench", "--layer-points-per-wave", "4"],
            vec!["--layer-points-per-wave = 4", ">= 8"],
        ),
    ] {
        let (code, err) = run(&args);
        assert_single_line(&format!("{args:?}"), code, &err, &fragments);
    }
    assert_one_line_error(
        "layer_pressure.toml",
        "[simulation]\nlayer_pressure = \"pointy\"\n",
        &[
            "unknown variant `pointy`",
            "`cell` or `point`",
            "layer_pressure.toml:2",
        ],
    );
}
