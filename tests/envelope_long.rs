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

/// The rig (40.8 kHz, 170 V, 150 N) at five loads along its speed-torque
/// curve: started on the steady state 0.005 N m lighter and run for 15 ms,
/// the envelope settles on `usm steady`'s state at the load, speed, torque,
/// operating amplitude and current amplitude within 1e-6. Under load the
/// slowest slow mode decays at about 900 1/s (measured from a start 0.02 N m
/// lighter: 2.8e-6 of the speed left after 10 ms), which takes the start's
/// offset below 1e-7 in 15 ms.
#[test]
#[ignore]
fn the_envelope_settles_on_five_points_of_the_speed_torque_curve() {
    use usm::envelope::{Engine, EnvelopeOptions};
    use usm::steady::{OperatingPoint, SteadyLoad, SteadyOptions, SteadySolver};
    let mut sc =
        Scenario::from_file(std::path::Path::new("scenarios/usr60-rig-startup.toml")).unwrap();
    sc.schedule.clear();
    sc.excitation.frequency_hz = 40_800.0;
    sc.load.mode = usm::scenario::LoadMode::Torque;
    let steady_at = |torque_nm: f64| {
        let mut s = sc.clone();
        s.load.torque_nm = torque_nm;
        let model = Model::build(&s).unwrap();
        let op = OperatingPoint::from_scenario(&s);
        assert!(matches!(op.load, SteadyLoad::Torque { .. }));
        let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
        solver.solve_swept_down(&op, 3000.0).unwrap()
    };
    for torque_nm in [0.02, 0.05, 0.08, 0.11, 0.14] {
        let target = steady_at(torque_nm);
        let start = steady_at(torque_nm - 0.005);
        let mut s = sc.clone();
        s.load.torque_nm = torque_nm;
        let model = Model::build(&s).unwrap();
        let mut options = EnvelopeOptions::from_model(&model);
        options.duration_s = 1.5e-2;
        options.start_unknowns = Some(start.unknowns.clone());
        let mut engine = Engine::new(&model, &options).unwrap();
        let mut last = engine.start().unwrap();
        while !engine.finished() {
            last = engine.step(&mut ()).unwrap();
        }
        let (a, b) = (&last.state.report, &target.report);
        let pairs = [
            ("speed", a.speed_rpm, b.speed_rpm),
            ("torque", a.torque_nm, b.torque_nm),
            (
                "amplitude",
                a.operating_amplitude_m,
                b.operating_amplitude_m,
            ),
            ("current", a.current_a.amplitude_a, b.current_a.amplitude_a),
        ];
        eprintln!(
            "{torque_nm} N m: {}",
            pairs
                .iter()
                .map(|(n, x, y)| format!("{n} {x:.6} / {y:.6} ({:.1e})", (x / y - 1.0).abs()))
                .collect::<Vec<_>>()
                .join(", ")
        );
        for (name, x, y) in pairs {
            assert!(
                (x / y - 1.0).abs() <= 1e-6,
                "{torque_nm} N m: {name} {x} against {y}"
            );
        }
    }
}
