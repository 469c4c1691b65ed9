//! Warm starts: a run continued from a checkpoint is the uninterrupted run.

use crate::sim_common;

use std::ops::ControlFlow;
use std::path::Path;
use std::process::Command;

use sim_common::{active_scenario, options, out};
use usm::model::Model;
use usm::record::for_each_message;
use usm::scenario::{FrictionLawName, Scenario};
use usm::sim::run::read_checkpoint;

/// Every message after `after_s` (ns), except checkpoints: `(topic, time, bytes)`.
fn messages_after(path: &Path, after_ns: u64) -> Vec<(String, u64, Vec<u8>)> {
    let mut v = Vec::new();
    for_each_message(path, None, |m| {
        if m.time_ns > after_ns && m.topic != "/checkpoint" {
            v.push((m.topic.to_string(), m.time_ns, m.data.to_vec()));
        }
        ControlFlow::Continue(())
    })
    .unwrap();
    v
}

fn continued_run_is_the_uninterrupted_run(law: FrictionLawName, name: &str) {
    continued_run_is_the_uninterrupted_run_with(law, usm::scenario::LayerPressure::Cell, name);
}

fn continued_run_is_the_uninterrupted_run_with(
    law: FrictionLawName,
    pressure: usm::scenario::LayerPressure,
    name: &str,
) {
    let d = 5e-5;
    let mut sc = active_scenario(law);
    sc.simulation.layer_pressure = pressure;
    sc.output.checkpoint_every_s = Some(d);
    let model = Model::build(&sc).unwrap();
    let whole = out(&format!("{name}-whole.mcap"));
    usm::sim::run(&model, &options(&model, 2.0 * d), &whole).unwrap();
    let first = out(&format!("{name}-first.mcap"));
    usm::sim::run(&model, &options(&model, d), &first).unwrap();
    let c = read_checkpoint(&first, None).unwrap();
    assert_eq!(c.t_s, d);
    c.compatible(&model, 96).unwrap();
    let mut o = options(&model, d);
    o.warm_start = Some(c);
    let second = out(&format!("{name}-second.mcap"));
    usm::sim::run(&model, &o, &second).unwrap();

    let after = (d * 1e9).round() as u64;
    let a = messages_after(&whole, after);
    let b = messages_after(&second, after);
    assert!(a.len() > 100, "{} messages", a.len());
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.0, y.0);
        assert_eq!(x.1, y.1);
        assert!(
            x.2 == y.2,
            "{} at {} ns differs:\n{}\n{}",
            x.0,
            x.1,
            String::from_utf8_lossy(&x.2),
            String::from_utf8_lossy(&y.2)
        );
    }
    // And the two end states are the same bits.
    let end_a = read_checkpoint(&whole, None).unwrap();
    let end_b = read_checkpoint(&second, None).unwrap();
    assert_eq!(end_a.t_s, end_b.t_s);
    assert_eq!(end_a.integrator, end_b.integrator);
}

#[test]
fn continued_smoothed_run_is_bit_identical() {
    continued_run_is_the_uninterrupted_run(FrictionLawName::Smoothed, "smoothed");
    // Replaying the warm-started file starts from its checkpoint again.
    let (second, third) = (out("smoothed-second.mcap"), out("smoothed-third.mcap"));
    let o = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(["replay", "--quiet"])
        .arg(&second)
        .arg("-o")
        .arg(&third)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(messages_after(&second, 0), messages_after(&third, 0));
}

#[test]
fn continued_switched_coulomb_run_is_bit_identical() {
    continued_run_is_the_uninterrupted_run(FrictionLawName::Coulomb, "coulomb");
}

/// With point pressures the contact modes are part of the state, and a
/// continued run is the uninterrupted one to the bit.
#[test]
fn continued_point_pressure_run_is_bit_identical() {
    continued_run_is_the_uninterrupted_run_with(
        FrictionLawName::Smoothed,
        usm::scenario::LayerPressure::Point,
        "point",
    );
}

/// A changed drive frequency keeps the drive phase: the voltage at the
/// restart equals the one the first run ended with.
#[test]
fn changed_frequency_keeps_the_drive_phase() {
    let d = 4e-5;
    let sc = active_scenario(FrictionLawName::Smoothed);
    let model = Model::build(&sc).unwrap();
    let first = out("phase-first.mcap");
    usm::sim::run(&model, &options(&model, d), &first).unwrap();
    let mut changed = sc.clone();
    changed.excitation.frequency_hz = 42_000.0;
    let model2 = Model::build(&changed).unwrap();
    let c = read_checkpoint(&first, None).unwrap();
    c.compatible(&model2, 96).unwrap();
    // The first run's drive phase at the checkpoint, from its own excitation.
    let phase = c.drive_phase_rad;
    let mut o = options(&model2, d);
    o.warm_start = Some(c);
    let second = out("phase-second.mcap");
    usm::sim::run(&model2, &o, &second).unwrap();
    let va = |p: &Path| -> Vec<(u64, f64)> {
        usm::record::read_messages(p, "/electrical")
            .unwrap()
            .into_iter()
            .map(|(t, v)| (t, v["voltage_a_v"].as_f64().unwrap()))
            .collect()
    };
    let (tb, start) = va(&second)[0];
    assert_eq!(tb, (d * 1e9).round() as u64);
    // V_A = 400 V sin(phi): phases agree to the rounding of phi ~ 2 pi f t (11 rad).
    let want = 400.0 * phase.sin();
    assert!((start - want).abs() < 1e-10 * 400.0, "{start} vs {want}");
    // And the new frequency drives the rest of the run.
    let f = usm::record::read_messages(&second, "/electrical").unwrap();
    assert_eq!(
        f.last().unwrap().1["frequency_hz"].as_f64().unwrap(),
        42_000.0
    );
}

#[test]
fn changed_model_is_refused_with_the_field() {
    let d = 2e-5;
    let sc = active_scenario(FrictionLawName::Smoothed);
    let model = Model::build(&sc).unwrap();
    let first = out("refuse-first.mcap");
    usm::sim::run(&model, &options(&model, d), &first).unwrap();
    let c = read_checkpoint(&first, None).unwrap();
    let mut changed: Scenario = sc.clone();
    changed.motor.rotor_height_m = Some(3.5e-3);
    let e = c
        .compatible(&Model::build(&changed).unwrap(), 96)
        .unwrap_err();
    assert!(e.starts_with("motor.rotor_height_m = 3.5e-3 m"), "{e}");
    assert!(e.contains("has 3e-3"), "{e}");
    // A preset value written out explicitly is the same model.
    let mut explicit = sc.clone();
    explicit.motor.rotor_height_m = Some(3e-3);
    c.compatible(&Model::build(&explicit).unwrap(), 96).unwrap();
    let mut law = sc.clone();
    law.friction.law = FrictionLawName::Coulomb;
    let e = c.compatible(&Model::build(&law).unwrap(), 96).unwrap_err();
    assert!(e.starts_with("friction.law = coulomb"), "{e}");
    let e = c.compatible(&model, 192).unwrap_err();
    assert!(e.contains("layer points = 192"), "{e}");
    // The layer's pressure sampling changes the state (the contact modes).
    let mut point = sc.clone();
    point.simulation.layer_pressure = usm::scenario::LayerPressure::Point;
    let e = c
        .compatible(&Model::build(&point).unwrap(), 96)
        .unwrap_err();
    assert!(
        e.starts_with("simulation.layer_pressure = point: the checkpoint's run has cell"),
        "{e}"
    );

    // On the command line: exit 2 and one line naming the field.
    let file = out("refuse.toml");
    std::fs::write(&file, changed.to_toml_string()).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args([
            "run",
            "--quiet",
            "--layer-points",
            "96",
            "--duration-s",
            "1e-5",
        ])
        .arg(&file)
        .arg("--from")
        .arg(&first)
        .arg("-o")
        .arg(out("refuse-out.mcap"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("motor.rotor_height_m"), "{err}");

    // A file without checkpoints.
    let o = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(["run", "--quiet", "--from"])
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}
