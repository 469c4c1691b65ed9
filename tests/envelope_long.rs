//! The envelope engine against the material-point engine on the README's
//! start-up (`scenarios/usr60-rig-startup.toml`, 10 ms from rest), both
//! through `usm run`'s MCAP file.

use usm::model::Model;
use usm::record::read_messages;
use usm::scenario::{Scenario, SimulationEngine};
use usm::sim::RunOptions;

/// The speed trace `(t, rpm)` of the start-up run with `engine`, and the run's summary.
fn speed_trace(model: &Model, engine: SimulationEngine) -> (Vec<(f64, f64)>, usm::sim::RunSummary) {
    let mut o = RunOptions::from_model(model);
    o.show_progress = false;
    o.engine = engine;
    let path = std::env::temp_dir().join(format!(
        "usm-envelope-{}-{}.mcap",
        engine.name(),
        std::process::id()
    ));
    let s = usm::sim::run(model, &o, &path).unwrap();
    assert_eq!(s.status, "completed");
    let trace = read_messages(&path, "/rotor/state")
        .unwrap()
        .into_iter()
        .map(|(t, v)| (t as f64 * 1e-9, v["speed_rpm"].as_f64().unwrap()))
        .collect();
    let _ = std::fs::remove_file(&path);
    (trace, s)
}

fn mean_from(trace: &[(f64, f64)], t0: f64) -> f64 {
    let v: Vec<f64> = trace.iter().filter(|s| s.0 >= t0).map(|s| s.1).collect();
    v.iter().sum::<f64>() / v.len() as f64
}

/// The start-up of the seed's simplified layer (no time derivatives in the
/// contact) in the wave frame follows the full transient: its mean speed over
/// the last 20 % is within 1 % of the material-point engine's, and from
/// 0.5 ms on every envelope sample differs from the material-point
/// engine's sample at the same time by at most 5 % of its final speed (the
/// overshoot and the ringing included); its averaging error estimate stays
/// below the warning (measured 0.023).
#[test]
#[ignore]
fn the_start_up_follows_the_material_point_engine() {
    let sc = Scenario::from_file(std::path::Path::new("scenarios/usr60-rig-startup.toml")).unwrap();
    let model = Model::build(&sc).unwrap();
    let (env_trace, envelope) = speed_trace(&model, SimulationEngine::Envelope);
    let (material, _) = speed_trace(&model, SimulationEngine::MaterialPoint);
    let duration = sc.simulation.duration_s;
    let (env_final, mp_final) = (
        mean_from(&env_trace, 0.8 * duration),
        mean_from(&material, 0.8 * duration),
    );
    eprintln!(
        "envelope {env_final:.3} rpm, material points {mp_final:.3} rpm; envelope {} steps, {} rhs, {:.2} s",
        envelope.accepted_steps, envelope.rhs_evaluations, envelope.wall_s
    );
    assert!(
        (env_final - mp_final).abs() <= 0.01 * mp_final,
        "settled {env_final} rpm against {mp_final}"
    );
    // The start-up is the envelope's own regime: no averaging warning.
    assert!(
        envelope.averaging_error_worst < usm::envelope::AVERAGING_WARNING,
        "{}",
        envelope.averaging_error_worst
    );
    // Both engines write the same sample grid.
    assert_eq!(env_trace.len(), material.len());
    let mut worst = 0.0_f64;
    for (&(t, rpm), &(tm, rpm_m)) in env_trace.iter().zip(&material) {
        assert!((t - tm).abs() < 1e-12);
        if t < 5e-4 {
            continue;
        }
        worst = worst.max((rpm - rpm_m).abs());
        assert!(
            (rpm - rpm_m).abs() <= 0.05 * mp_final,
            "t {t} s: {rpm} rpm against {rpm_m} rpm"
        );
    }
    eprintln!("largest difference from 0.5 ms on: {worst:.3} rpm");
}
