//! The envelope engine (`usm::envelope`): its fixed points are the steady
//! engine's states.

use usm::envelope::{run, EnvelopeOptions};
use usm::model::Model;
use usm::scenario::{LoadMode, Scenario};
use usm::steady::{OperatingPoint, SteadyOptions, SteadySolver};

/// The rig at its drive (120 V rms, 150 N, 40.8 kHz) under 0.1 N m, no schedule.
fn rig_under_load() -> Scenario {
    let mut sc =
        Scenario::from_file(std::path::Path::new("scenarios/usr60-rig-startup.toml")).unwrap();
    sc.schedule.clear();
    sc.excitation.frequency_hz = 40_800.0;
    sc.load.mode = LoadMode::Torque;
    sc.load.torque_nm = 0.1;
    sc
}

/// The rig under 0.1 N m and its steady state (the branch a downward sweep reaches).
fn rig_steady_state() -> (Scenario, usm::steady::SteadyState) {
    let sc = rig_under_load();
    let model = Model::build(&sc).unwrap();
    let op = OperatingPoint::from_scenario(&sc);
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let steady = solver.solve_swept_down(&op, 3000.0).unwrap();
    (sc, steady)
}

/// Started on the steady state, the slow flow stays on it: speed and
/// operating amplitude within 1e-6 of the steady engine's at every sample
/// over 2 ms (the contact's noise floor is 1e-9 of the residual, the step's
/// tolerance 1e-6 of the state).
#[test]
fn the_steady_state_is_a_fixed_point_of_the_slow_flow() {
    let (sc, steady) = rig_steady_state();
    let model = Model::build(&sc).unwrap();
    let mut options = EnvelopeOptions::from_model(&model);
    options.duration_s = 2e-3;
    options.start_unknowns = Some(steady.unknowns.clone());
    let envelope = run(&model, &options).unwrap();
    assert_eq!(envelope.samples.len(), 21);
    let (speed, amplitude) = (steady.report.speed_rpm, steady.report.operating_amplitude_m);
    for s in &envelope.samples {
        assert!(
            (s.speed_rpm - speed).abs() <= 1e-6 * speed,
            "t {} s: {} rpm against {speed}",
            s.t_s,
            s.speed_rpm
        );
        assert!(
            (s.operating_amplitude_m - amplitude).abs() <= 1e-6 * amplitude,
            "t {} s: {} m against {amplitude}",
            s.t_s,
            s.operating_amplitude_m
        );
    }
}

/// `usm run --engine envelope` from the steady state (its `[initial]`
/// section): the lab-frame topics are the steady motion turned by the
/// drive's phase. Every sample's speed and operating amplitude equal the
/// steady engine's to 1e-6 (the fixed point, as above), the instantaneous
/// input power `V_A i_A + V_B i_B` of the reconstructed currents equals the
/// steady engine's active power from its current phasors to 1e-6 (a
/// travelling wave's two phases carry a constant power: a wrong sense of
/// rotation or phase of the reconstruction breaks it at first order), and
/// the energy balance closes to the scenario's bound.
#[test]
fn the_recorded_envelope_run_is_the_steady_motion_in_the_lab_frame() {
    let (base, steady) = rig_steady_state();
    let mut sc = steady.scenario(&base);
    sc.simulation.engine = usm::scenario::SimulationEngine::Envelope;
    let model = Model::build(&sc).unwrap();
    let mut options = usm::sim::RunOptions::from_model(&model);
    options.duration_s = 2e-4;
    options.show_progress = false;
    let path = std::env::temp_dir().join(format!("usm-envelope-lab-{}.mcap", std::process::id()));
    let summary = usm::sim::run(&model, &options, &path).unwrap();
    assert_eq!(summary.status, "completed");
    let r = &steady.report;
    let read = |topic: &str| usm::record::read_messages(&path, topic).unwrap();
    let (rotor, electrical, modes) = (
        read("/rotor/state"),
        read("/electrical"),
        read("/stator/modes"),
    );
    assert_eq!(rotor.len() as u64, summary.samples);
    let mut worst = (0.0_f64, 0.0_f64, 0.0_f64);
    for ((_, rs), ((_, el), (_, md))) in rotor.iter().zip(electrical.iter().zip(&modes)) {
        let speed = rs["speed_rpm"].as_f64().unwrap();
        let power = el["input_power_w"].as_f64().unwrap();
        let amplitude = md["operating_amplitude_m"].as_f64().unwrap();
        worst.0 = worst.0.max((speed / r.speed_rpm - 1.0).abs());
        worst.1 = worst.1.max((power / r.active_power_w - 1.0).abs());
        worst.2 = worst
            .2
            .max((amplitude / r.operating_amplitude_m - 1.0).abs());
    }
    eprintln!(
        "speed {:.3e}, input power {:.3e}, amplitude {:.3e}; balance {:.3e} (worst {:.3e}); {} samples",
        worst.0, worst.1, worst.2, summary.energy_balance_residual, summary.energy_balance_worst, summary.samples
    );
    let envelope = read("/envelope");
    assert!(!envelope.is_empty());
    let _ = std::fs::remove_file(&path);
    assert!(
        worst.0 <= 1e-6 && worst.1 <= 1e-6 && worst.2 <= 1e-6,
        "{worst:?}"
    );
    assert!(
        summary.energy_balance_worst <= sc.simulation.balance_tolerance,
        "{}",
        summary.energy_balance_worst
    );
}

/// Driven well below its resonance (36 kHz), the stator's free response in
/// contact rotates in the wave frame at `lambda = (omega_m^2 - Omega^2) / (2
/// Omega)` in the first-order flow, so the engine's averaging error
/// estimate reaches `|lambda| / (2 Omega) = (f_m^2 - f^2) / (4 f^2)`, with
/// `f_m` the operating mode in stuck full contact (`usm modes` block (d):
/// the start from rest sticks). Measured 0.114 against 0.109: within 10 %
/// (the layer's viscous damping adds to the rotation). It is past the
/// warning's 0.05, so the run warns once, in `/log`, naming the
/// material-point engine; the default start-up stays below it (long test).
#[test]
fn the_averaging_error_warns_far_below_resonance() {
    let mut sc = rig_under_load();
    sc.excitation.frequency_hz = 36_000.0;
    sc.load.torque_nm = 0.0;
    sc.simulation.engine = usm::scenario::SimulationEngine::Envelope;
    let model = Model::build(&sc).unwrap();
    let tables = usm::model::modes::mode_tables(&model).unwrap();
    let f_m = tables.stuck_lower[model.geometry.n_waves].frequency_hz;
    let f = sc.excitation.frequency_hz;
    let expected = (f_m * f_m - f * f) / (4.0 * f * f);
    let mut options = usm::sim::RunOptions::from_model(&model);
    options.duration_s = 1e-4;
    options.show_progress = false;
    let path = std::env::temp_dir().join(format!("usm-envelope-warn-{}.mcap", std::process::id()));
    let summary = usm::sim::run(&model, &options, &path).unwrap();
    let log = usm::record::read_messages(&path, "/log").unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(summary.status, "completed");
    let worst = summary.averaging_error_worst;
    eprintln!("averaging error {worst:.4} against {expected:.4} (f_m {f_m:.1} Hz)");
    assert!(
        (worst / expected - 1.0).abs() <= 0.1,
        "{worst} against {expected}"
    );
    assert!(worst > usm::envelope::AVERAGING_WARNING);
    let warnings: Vec<_> = log
        .iter()
        .filter_map(|(_, m)| m["message"].as_str())
        .filter(|m| m.contains("averaging error") && m.contains("material_point"))
        .collect();
    assert_eq!(warnings.len(), 1, "{log:?}");
}

/// The free stator (`model.free_stator`: no rotor, a linear system) driven
/// from rest by the travelling wave at 39 kHz, near its 38.7 kHz operating
/// mode. Its operating pair `z = q_cos + i q_sin` obeys
/// `m z'' + d z' + k z = F0 e^(i s Omega t)`; the wave-frame envelope `Z = z
/// e^(-i s Omega t)` of the first-order flow is `A (1 - e^(mu t))`, with the
/// forced response `A = F0 / (k - m Omega^2 + i s Omega d)` and `mu = -(k - m
/// Omega^2 + i s Omega d) / (2 i s m Omega + d)`. The engine follows it to
/// 1e-6 of `|A|` (its step tolerance) over 5 ms. Against the exact forced
/// response (the free vibration at the damped natural frequencies) it
/// deviates only by the averaging's own error, computed here in closed form:
/// within 1e-6 of `|A|` of it at every sample.
#[test]
fn the_free_stator_follows_its_forced_response() {
    use nalgebra::Complex;
    let mut sc = rig_under_load();
    sc.model.free_stator = true;
    sc.excitation.frequency_hz = 39_000.0;
    let model = Model::build(&sc).unwrap();
    let mut options = EnvelopeOptions::from_model(&model);
    options.duration_s = 5e-3;
    options.sample_interval_s = 5e-5;
    let mut engine = usm::envelope::Engine::new(&model, &options).unwrap();
    let s = engine.start().unwrap().state.wave_direction;
    let envelope = run(&model, &options).unwrap();
    let n = model.geometry.n_waves;
    let (c, si) = (
        usm::model::FourierBasis::cos_index(n),
        usm::model::FourierBasis::sin_index(n),
    );
    let mats = &model.stator_matrices;
    let (m, d, k) = (
        mats.mass[(c, c)],
        mats.damping[(c, c)],
        mats.stiffness[(c, c)],
    );
    let vb = sc.excitation.voltage_b_v;
    // Drive phase 0: V_A = 0, V_B = V_b.
    let f0 = Complex::new(
        model.piezo.forcing_b[c] * vb,
        model.piezo.forcing_b[si] * vb,
    );
    let omega = 2.0 * std::f64::consts::PI * sc.excitation.frequency_hz;
    let i = Complex::new(0.0, 1.0);
    let dynamic = Complex::new(k - m * omega * omega, s * omega * d);
    let a = f0 / dynamic;
    let mu = -dynamic / (2.0 * i * s * m * omega + d);
    // Exact: z = A e^(i s Omega t) + B1 e^(r1 t) + B2 e^(r2 t), z(0) = z'(0) = 0.
    let sigma = d / (2.0 * m);
    let wd = (k / m - sigma * sigma).sqrt();
    let (r1, r2) = (Complex::new(-sigma, wd), Complex::new(-sigma, -wd));
    let b1 = (-i * s * omega * a + r2 * a) / (r1 - r2);
    let b2 = -a - b1;
    let mut worst = (0.0_f64, 0.0_f64);
    for sample in &envelope.samples {
        let t = sample.t_s;
        let z_env = Complex::from_polar(sample.operating_amplitude_m, sample.operating_phase_rad);
        let z_flow = a * (1.0 - (mu * t).exp());
        let rot = (-i * s * omega * t).exp();
        let z_exact =
            (a * (i * s * omega * t).exp() + b1 * (r1 * t).exp() + b2 * (r2 * t).exp()) * rot;
        let flow_error = (z_env - z_flow).norm() / a.norm();
        let averaging = (z_flow - z_exact).norm() / a.norm();
        let exact_error = (z_env - z_exact).norm() / a.norm();
        worst.0 = worst.0.max(flow_error);
        worst.1 = worst.1.max(averaging);
        assert!(
            flow_error <= 1e-6,
            "t {t} s: {flow_error:e} from the first-order flow"
        );
        assert!(
            exact_error <= averaging + 1e-6,
            "t {t} s: {exact_error:e} from the exact response, the averaging's own {averaging:e}"
        );
    }
    eprintln!(
        "|A| {:.4e} m; the flow's error {:.2e}, the averaging's {:.2e} of |A|",
        a.norm(),
        worst.0,
        worst.1
    );
}

/// Warm starts across engines, both ways, from the rig's steady state under
/// 0.1 N m: an envelope run's `/checkpoint` continues as a material-point
/// run, whose checkpoint continues as an envelope run. The next run's first
/// sample is the checkpoint's state: the same time, drive voltage (the
/// phase goes on), speed and operating amplitude (the operating pair turned
/// into the wave frame and back) to 1e-9. The material-point layer's shear is built from the wave-frame layer
/// field: its tangential force at the hand-over is within 1 % of `mu N` of
/// the envelope's (a point-wise discretization of the same field; a wrong
/// sign or position of the shear misses by the order of `mu N` itself).
#[test]
fn warm_starts_cross_between_the_engines() {
    use usm::scenario::SimulationEngine;
    let (base, steady) = rig_steady_state();
    let sc = steady.scenario(&base);
    let model = Model::build(&sc).unwrap();
    let dir = std::env::temp_dir();
    let file = |name: &str| dir.join(format!("usm-cross-{name}-{}.mcap", std::process::id()));
    let run = |engine: SimulationEngine,
               duration_s: f64,
               from: Option<&std::path::Path>,
               out: &std::path::Path| {
        let mut o = usm::sim::RunOptions::from_model(&model);
        o.duration_s = duration_s;
        o.show_progress = false;
        o.engine = engine;
        if let Some(f) = from {
            let c = usm::sim::run::read_checkpoint(f, None).unwrap();
            c.compatible(&model, o.layer_points).unwrap();
            o.warm_start = Some(c);
        }
        let s = usm::sim::run(&model, &o, out).unwrap();
        assert_eq!(s.status, "completed", "{:?}", s.reason);
    };
    let (envelope, material, envelope2) = (file("envelope"), file("material"), file("envelope2"));
    run(SimulationEngine::Envelope, 2e-4, None, &envelope);
    run(
        SimulationEngine::MaterialPoint,
        5e-5,
        Some(&envelope),
        &material,
    );
    run(
        SimulationEngine::Envelope,
        5e-5,
        Some(&material),
        &envelope2,
    );
    let read = |f: &std::path::Path, topic: &str| usm::record::read_messages(f, topic).unwrap();
    let mu_n = sc.friction.mu0 * sc.preload.force_n;
    let first_of = |f: &std::path::Path| {
        let at = |topic: &str, field: &str| {
            let m = read(f, topic);
            (m[0].0, m[0].1[field].as_f64().unwrap())
        };
        [
            at("/electrical", "voltage_a_v"),
            at("/rotor/state", "speed_rpm"),
            at("/stator/modes", "operating_amplitude_m"),
        ]
    };
    let close = |what: &str, x: (u64, f64), y: (u64, f64)| {
        assert_eq!(x.0, y.0, "{what}: the hand-over time");
        assert!(
            (x.1 - y.1).abs() <= 1e-9 * x.1.abs().max(1e-9),
            "{what}: {} then {}",
            x.1,
            y.1
        );
    };
    // The envelope ends with a sample at its end; the material-point run starts there.
    let last_of = |f: &std::path::Path, topic: &str, field: &str| {
        let m = read(f, topic);
        let l = m.last().unwrap();
        (l.0, l.1[field].as_f64().unwrap())
    };
    let ends = [
        last_of(&envelope, "/electrical", "voltage_a_v"),
        last_of(&envelope, "/rotor/state", "speed_rpm"),
        last_of(&envelope, "/stator/modes", "operating_amplitude_m"),
    ];
    for (k, (x, y)) in ends.iter().zip(first_of(&material)).enumerate() {
        close(&format!("envelope to material points, quantity {k}"), *x, y);
    }
    // The material-point checkpoint's state against the envelope's first sample.
    let c = usm::sim::run::read_checkpoint(&material, None).unwrap();
    let (excitation, load) = usm::sim::system::drive_from_scenario(&sc);
    let points = usm::sim::RunOptions::from_model(&model).layer_points;
    let system = usm::sim::MotorSystem::new(&model, excitation, load, points).unwrap();
    let l = system.layout;
    let y = &c.integrator.y;
    let t_ns = (c.t_s * 1e9).round() as u64;
    let state = [
        (t_ns, sc.excitation.voltage_a_v * c.drive_phase_rad.sin()),
        (
            t_ns,
            -y[l.cd()] / system.radius_m * 60.0 / (2.0 * std::f64::consts::PI),
        ),
        (t_ns, system.operating_amplitude(y)),
    ];
    for (k, (x, y)) in state.iter().zip(first_of(&envelope2)).enumerate() {
        close(&format!("material points to envelope, quantity {k}"), *x, y);
    }
    let tangential = |f: &std::path::Path, last: bool| {
        let m = read(f, "/contact");
        let msg = if last { m.last().unwrap() } else { &m[0] };
        msg.1["tangential_force_n"].as_f64().unwrap()
    };
    let (t_env, t_mp) = (tangential(&envelope, true), tangential(&material, false));
    eprintln!("tangential force {t_env:.4} N (envelope) then {t_mp:.4} N (material points), mu N = {mu_n} N");
    for f in [&envelope, &material, &envelope2] {
        let _ = std::fs::remove_file(f);
    }
    assert!((t_env - t_mp).abs() <= 0.01 * mu_n, "{t_env} then {t_mp}");
}

/// `scenarios/usr60-beating.toml` with the envelope engine: the slow pair
/// is unstable there (linearised `+3,703 +- 4,658 i` 1/s), so the operating
/// amplitude beats, its swing growing. When the swing takes the wave into
/// full contact the quasi-static harmonics have no solution near the last
/// state at any step: the run ends as failed, its file valid up to there,
/// and the reason names the material-point engine.
#[test]
fn the_envelope_beats_on_the_beating_scenario_until_it_cannot_go_on() {
    let mut sc = Scenario::from_file(std::path::Path::new("scenarios/usr60-beating.toml")).unwrap();
    sc.simulation.engine = usm::scenario::SimulationEngine::Envelope;
    let model = Model::build(&sc).unwrap();
    let mut options = usm::sim::RunOptions::from_model(&model);
    options.duration_s = 4e-3;
    options.show_progress = false;
    let path = std::env::temp_dir().join(format!("usm-envelope-beat-{}.mcap", std::process::id()));
    let summary = usm::sim::run(&model, &options, &path).unwrap();
    let envelope = usm::record::read_messages(&path, "/envelope").unwrap();
    let rotor = usm::record::read_messages(&path, "/rotor/state").unwrap();
    let _ = std::fs::remove_file(&path);
    // The swing of the operating amplitude after the first millisecond.
    let amplitudes: Vec<f64> = envelope
        .iter()
        .filter(|(t, _)| *t >= 1_000_000)
        .map(|(_, m)| m["operating_amplitude_m"].as_f64().unwrap())
        .collect();
    let (lo, hi) = amplitudes
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(a, b), &v| (a.min(v), b.max(v)));
    let depth = (hi - lo) / (hi + lo);
    eprintln!(
        "amplitude {lo:.3e} to {hi:.3e} m (depth {depth:.3}); {} at {:.4e} s: {:?}",
        summary.status, summary.simulated_s, summary.reason
    );
    assert!(depth > 0.2, "depth {depth}");
    if summary.status != "completed" {
        assert_eq!(summary.status, "failed");
        assert!(summary
            .reason
            .as_deref()
            .unwrap_or("")
            .contains("material_point"));
        let last_ns = rotor.last().unwrap().0;
        assert!(last_ns as f64 * 1e-9 <= summary.simulated_s + 1e-12);
    }
}

/// `usm replay` of an envelope run reruns it with the envelope engine (the
/// file's metadata names it, whatever the scenario's `simulation.engine`):
/// every recorded message is the same.
#[test]
fn an_envelope_run_replays_exactly() {
    let (base, steady) = rig_steady_state();
    let sc = steady.scenario(&base);
    let dir = std::env::temp_dir();
    let id = std::process::id();
    let scenario = dir.join(format!("usm-envelope-replay-{id}.toml"));
    std::fs::write(&scenario, sc.to_toml_string()).unwrap();
    let (first, second) = (
        dir.join(format!("usm-envelope-replay-{id}-a.mcap")),
        dir.join(format!("usm-envelope-replay-{id}-b.mcap")),
    );
    let usm = |args: &[&str]| {
        let (code, _, err) = crate::usm_cli::usm(args);
        assert_eq!(code, 0, "{err}");
    };
    let path = |p: &std::path::Path| p.to_str().unwrap().to_string();
    usm(&[
        "run",
        &path(&scenario),
        "--engine",
        "envelope",
        "--duration-s",
        "1e-4",
        "--quiet",
        "-o",
        &path(&first),
    ]);
    usm(&["replay", &path(&first), "--quiet", "-o", &path(&second)]);
    for topic in ["/rotor/state", "/electrical", "/envelope", "/energy"] {
        let (a, b) = (
            usm::record::read_messages(&first, topic).unwrap(),
            usm::record::read_messages(&second, topic).unwrap(),
        );
        assert!(!a.is_empty());
        assert_eq!(a, b, "{topic}");
    }
    for f in [&scenario, &first, &second] {
        let _ = std::fs::remove_file(f);
    }
}
