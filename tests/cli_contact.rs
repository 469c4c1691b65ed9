//! `usm contact`: the quasi-static speed-torque characteristic of the preset.

use std::process::Command;

const SMOOTH: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/scenarios/usr60-smooth-interface.toml"
);

fn contact_json(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_usm"))
        .arg("contact")
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn speed_torque_table_at_one_and_two_micrometres() {
    for amp in ["1", "2"] {
        // The smooth interface keeps the zones within the crests' forward-moving
        // quarters at 1-2 um, the premise of the stall check below.
        let v = contact_json(&[SMOOTH, "--amplitude-um", amp, "--sweep-speed"]);
        let rows = v["points"].as_array().unwrap();
        assert_eq!(rows.len(), 21);
        let limit = v["rigid_rotor_speed_limit_rpm"].as_f64().unwrap();
        // Normal force per wave = preload / 9 waves, at every speed (axial position solved).
        for r in rows {
            let n = r["normal_force_per_wave_n"].as_f64().unwrap();
            assert!(
                (n - 250.0 / 9.0).abs() < 1e-9 * n,
                "normal force per wave {n}"
            );
        }
        // Stall: every point slips towards driving, T = mu N; torque below T_max = r mu F (Section 1.1).
        let stall = &rows[0];
        let t = stall["tangential_force_per_wave_n"].as_f64().unwrap();
        assert!(
            (t - 0.2 * 250.0 / 9.0).abs() < 1e-9 * t,
            "stall tangential force {t}"
        );
        let torque0 = stall["torque_nm"].as_f64().unwrap();
        let t_max = 0.2 * 250.0 * 0.028_647_889_756_541_16;
        assert!(
            torque0 > 0.0 && torque0 <= t_max * (1.0 + 1e-12),
            "{torque0} vs {t_max}"
        );
        // Torque falls with speed and changes sign before the rigid-rotor limit (3.55).
        let torques: Vec<f64> = rows
            .iter()
            .map(|r| r["torque_nm"].as_f64().unwrap())
            .collect();
        for w in torques.windows(2) {
            assert!(
                w[1] <= w[0] + 1e-12 * t_max,
                "torque not monotone: {torques:?}"
            );
        }
        assert!(
            *torques.last().unwrap() <= 0.0,
            "braking at the rigid-rotor limit {limit} rpm"
        );
        let no_load = rows
            .iter()
            .find(|r| r["torque_nm"].as_f64().unwrap() <= 0.0)
            .unwrap();
        assert!(no_load["speed_rpm"].as_f64().unwrap() <= limit);
    }
}

#[test]
fn bad_amplitude_is_rejected() {
    let out = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(["contact", "--amplitude-um=-1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("--amplitude-um = -1") && err.contains("> 0"),
        "{err}"
    );
}
