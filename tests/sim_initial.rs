//! `[initial]` (seeded and explicit perturbations) and `[imperfection]`
//! (frequency split of the operating pair, electrode phase error).

use crate::sim_common;

use std::process::Command;

use sim_common::{active_scenario, assert_balance, options, out};
use usm::model::{FourierBasis, Model};
use usm::record::read_messages;
use usm::scenario::{FrictionLawName, InitialMode, Scenario};

fn first_stator_sample(sc: &Scenario, name: &str) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let model = Model::build(sc).unwrap();
    let path = out(name);
    usm::sim::run(&model, &options(&model, 1e-6), &path).unwrap();
    let s = read_messages(&path, "/stator/modes").unwrap();
    let r = read_messages(&path, "/rotor/modes").unwrap();
    assert_eq!(s[0].0, 0);
    let v = |x: &serde_json::Value, k: &str| -> Vec<f64> {
        x[k].as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    (v(&s[0].1, "q_m"), v(&s[0].1, "v_m_s"), v(&r[0].1, "q_m"))
}

#[test]
fn explicit_initial_modes_are_the_first_sample() {
    let mut sc = active_scenario(FrictionLawName::Smoothed);
    sc.initial.stator.push(InitialMode {
        harmonic: 2,
        cos_m: 1e-9,
        sin_m: -2e-9,
        cos_velocity_m_s: 3e-4,
        sin_velocity_m_s: 0.0,
    });
    let (q, v, qr) = first_stator_sample(&sc, "initial-explicit.mcap");
    assert_eq!(q[FourierBasis::cos_index(2)], 1e-9);
    assert_eq!(q[FourierBasis::sin_index(2)], -2e-9);
    assert_eq!(v[FourierBasis::cos_index(2)], 3e-4);
    assert!(q
        .iter()
        .enumerate()
        .all(|(i, x)| i == 3 || i == 4 || *x == 0.0));
    assert!(qr.iter().all(|x| *x == 0.0));
}

#[test]
fn seeded_perturbation_has_its_amplitude_on_every_other_harmonic() {
    let mut sc = active_scenario(FrictionLawName::Smoothed);
    sc.initial.seed = Some(7);
    sc.initial.perturbation_m = 1e-9;
    let (q, _, qr) = first_stator_sample(&sc, "initial-seeded.mcap");
    let n_op = 3;
    for (body, c) in [("stator", &q), ("rotor", &qr)] {
        for j in 1..=(c.len() - 1) / 2 {
            let a = c[FourierBasis::cos_index(j)].hypot(c[FourierBasis::sin_index(j)]);
            if j == n_op {
                assert_eq!(a, 0.0, "{body} operating harmonic");
            } else {
                assert!((a - 1e-9).abs() < 1e-24, "{body} {j}: {a}");
            }
        }
    }
    // Same seed, same state; another seed, other phases.
    let (q2, _, _) = first_stator_sample(&sc, "initial-seeded-2.mcap");
    assert_eq!(q, q2);
    sc.initial.seed = Some(8);
    let (q3, _, _) = first_stator_sample(&sc, "initial-seeded-3.mcap");
    assert_ne!(q, q3);
}

/// The squeal pair perturbed by 1 nm (stator harmonic 2, rotor harmonic 1)
/// in an imperfect motor. (A seeded 1 nm on all 30 harmonics reaches 1.2e-6
/// of the input in the first 5 us: README, known limitations.)
#[test]
fn perturbed_imperfect_motor_closes_the_energy_balance() {
    let mut sc = active_scenario(FrictionLawName::Smoothed);
    let mode = |harmonic, cos_m, sin_m| InitialMode {
        harmonic,
        cos_m,
        sin_m,
        ..Default::default()
    };
    sc.initial.stator.push(mode(2, 1e-9, 0.0));
    sc.initial.rotor.push(mode(1, 0.0, 1e-9));
    sc.imperfection.frequency_split_hz = 300.0;
    sc.imperfection.electrode_phase_error_deg = 5.0;
    let model = Model::build(&sc).unwrap();
    let path = out("imperfect-balance.mcap");
    usm::sim::run(&model, &options(&model, 1e-4), &path).unwrap();
    let (samples, input) = assert_balance(&path, 1e-6);
    assert!(samples > 100 && input > 0.0);
}

#[test]
fn frequency_split_and_electrode_shift_are_exact() {
    let ideal = Model::build(&active_scenario(FrictionLawName::Smoothed)).unwrap();
    let mut sc = active_scenario(FrictionLawName::Smoothed);
    sc.imperfection.frequency_split_hz = 250.0;
    sc.imperfection.electrode_phase_error_deg = 4.0;
    let m = Model::build(&sc).unwrap();
    let (ic, is) = (FourierBasis::cos_index(3), FourierBasis::sin_index(3));
    let f = |m: &Model, i: usize| {
        (m.stator_matrices.stiffness[(i, i)] / m.stator_matrices.mass[(i, i)]).sqrt()
            / (2.0 * std::f64::consts::PI)
    };
    let f0 = f(&ideal, ic);
    assert!((f(&m, ic) - (f0 + 125.0)).abs() < 1e-9 * f0);
    assert!((f(&m, is) - (f0 - 125.0)).abs() < 1e-9 * f0);
    // Electrode B's forcing on the operating pair turns by the error; its length stays.
    let angle = |m: &Model| {
        let fb = &m.piezo.forcing_b;
        (fb[is].atan2(fb[ic]), fb[ic].hypot(fb[is]))
    };
    let (a0, l0) = angle(&ideal);
    let (a1, l1) = angle(&m);
    let turn = (a1 - a0)
        .rem_euclid(2.0 * std::f64::consts::PI)
        .to_degrees();
    assert!((turn - 4.0).abs() < 1e-9, "{a0} -> {a1}");
    assert!((l1 - l0).abs() < 1e-12 * l0);
    assert_eq!(m.piezo.forcing_a, ideal.piezo.forcing_a);
}

#[test]
fn bad_initial_and_imperfection_input_names_the_field() {
    let cases = [
        (
            "[[initial.stator]]\nharmonic = 16\ncos_m = 1e-9\n",
            "initial.stator[0].harmonic = 16",
        ),
        (
            "[[initial.rotor]]\nharmonic = 0\nsin_m = 1e-9\n",
            "initial.rotor[0].sin_m = 0.000000001",
        ),
        (
            "[initial]\nrotor_speed_rpm = nan\n",
            "initial.rotor_speed_rpm = NaN",
        ),
        (
            "[initial]\nperturbation_m = 1e-9\n",
            "initial.perturbation_m needs initial.seed",
        ),
        (
            "[initial]\nseed = 1\nperturbation_m = -1.0\n",
            "initial.perturbation_m = -1",
        ),
        (
            "[imperfection]\nfrequency_split_hz = 1e9\n",
            "imperfection.frequency_split_hz = 1000000000",
        ),
        (
            "[imperfection]\nelectrode_phase_error_deg = nan\n",
            "imperfection.electrode_phase_error_deg = NaN",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let file = out(&format!("bad-initial-{i}.toml"));
        std::fs::write(&file, format!("preset = \"usr60\"\n{text}")).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_usm"))
            .args(["scenario", "check"])
            .arg(&file)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{text}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(want), "{text}: {err}");
    }
}
