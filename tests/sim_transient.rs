//! Transient simulator: power balance, stability at rest, determinism, failure paths.
//! Runs are short (a few excitation periods) to keep the suite fast; longer
//! physics runs are `#[ignore]`d and run in CI's separate long step.

use crate::sim_common;
use sim_common::{active_scenario, assert_balance, options, out};

use usm::integrate::{Integrator, Method, Settings};
use usm::model::Model;
use usm::record::{read_messages, McapSummary, RunStatus};
use usm::scenario::{FrictionLawName, LoadMode, Scenario};
use usm::sim::drive::{DriveWaveform, Excitation, Signal};
use usm::sim::layer::{TransientFriction, MODE_STICK};
use usm::sim::{Load, MotorSystem};

#[test]
fn energy_balance_closes_for_each_friction_law() {
    for (law, mu_static) in [
        (FrictionLawName::Smoothed, 0.2),
        (FrictionLawName::Coulomb, 0.2),
        (FrictionLawName::Coulomb, 0.3),
        (FrictionLawName::Slip, 0.2),
    ] {
        let mut sc = active_scenario(law);
        sc.friction.mu_static = mu_static;
        let model = Model::build(&sc).unwrap();
        let path = out(&format!("balance-{law:?}-{mu_static}.mcap"));
        let summary = usm::sim::run(&model, &options(&model, 1.0e-4), &path).unwrap();
        assert_eq!(summary.status, "completed");
        // Electrical input = change of stored energy (layer included) +
        // dissipation + output work, to 1e-6 of the input energy, at every sample.
        let (samples, input_final) = assert_balance(&path, 1e-6);
        assert!(samples > 100);
        let energy = read_messages(&path, "/energy").unwrap();
        assert!(input_final > 0.0, "{law:?}: the source did work");
        // The contact slipped (the balance then includes the friction work).
        // Coulomb and smoothed dissipate; the `slip` law takes its sign from the
        // surfaces' speed without the layer's shear rate, so its work on the true
        // slip speed can have either sign (docs/model.md, the slip law): only non-zero is asserted.
        let slip: f64 = energy.last().unwrap().1["slip_j"].as_f64().unwrap();
        if law == FrictionLawName::Slip {
            assert!(
                slip.abs() > 1e-9 * input_final,
                "{law:?}: friction work {slip}"
            );
        } else {
            assert!(slip > 0.0, "{law:?}: slip losses {slip}");
        }
    }
}

#[test]
fn energy_balance_in_the_dragging_and_braking_quadrants() {
    for speed_rpm in [150.0, -100.0] {
        balance_at_prescribed_speed(speed_rpm);
    }
}

/// Speed-controlled rig: dragging (faster than the stator drives) or
/// braking (turned against the wave): the rig's work is the output.
fn balance_at_prescribed_speed(speed_rpm: f64) {
    let mut sc = active_scenario(FrictionLawName::Smoothed);
    sc.load.mode = LoadMode::Speed;
    sc.load.speed_rpm = speed_rpm;
    let model = Model::build(&sc).unwrap();
    let path = out(&format!("prescribed-{speed_rpm}.mcap"));
    let summary = usm::sim::run(&model, &options(&model, 1.5e-4), &path).unwrap();
    assert_eq!(summary.status, "completed");
    let energy = read_messages(&path, "/energy").unwrap();
    for (t, e) in &energy {
        let input = e["input_j"].as_f64().unwrap();
        let out = e["output_j"].as_f64().unwrap();
        let residual = e["balance_residual_j"].as_f64().unwrap();
        let scale = input.abs().max(out.abs());
        if scale > 1e-12 {
            assert!(
                residual.abs() < 1e-6 * scale,
                "t = {t}: residual {residual} of {scale}"
            );
        }
    }
    // Dragged faster than the stator drives it, or turned against the wave,
    // the rotor receives power from the rig: the output work is negative.
    let out_final = energy.last().unwrap().1["output_j"].as_f64().unwrap();
    assert!(out_final < 0.0, "{speed_rpm} rpm: output work {out_final}");
    // The recorded energy supplied is the electrical input, the rig's work
    // (the negative part of the output work) and the preload work, to 1e-12.
    for (t, e) in &energy {
        let f = |k: &str| e[k].as_f64().unwrap();
        let rig = (-f("output_j")).max(0.0);
        assert_eq!(f("rig_work_j"), rig, "t = {t}");
        let want = f("input_j").abs() + rig + f("preload_work_j").abs();
        assert!(
            (f("supplied_j") - want).abs() <= 1e-12 * want.max(1e-300),
            "t = {t}"
        );
    }
    // In the dragging and braking quadrants the rig supplies most of it.
    let last = &energy.last().unwrap().1;
    assert!(last["rig_work_j"].as_f64().unwrap() > 0.0);
    let rotor = read_messages(&path, "/rotor/state").unwrap();
    let speed = rotor.last().unwrap().1["speed_rpm"].as_f64().unwrap();
    assert!((speed - speed_rpm).abs() < 1e-9, "prescribed speed {speed}");
}

#[test]
fn perturbation_at_rest_decays() {
    // Preload, zero voltage: a small perturbation of every modal coordinate decays.
    let model = Model::build(&Scenario::preset("usr60").unwrap()).unwrap();
    let excitation = Excitation {
        frequency_hz: Signal::constant(40e3),
        voltage_a_v: Signal::constant(0.0),
        voltage_b_v: Signal::constant(0.0),
        phase_deg: Signal::constant(0.0),
        start_phase_rad: 0.0,
        waveform: DriveWaveform::Sine,
    };
    let mut system =
        MotorSystem::new(&model, excitation, Load::Torque(Signal::constant(0.0)), 96).unwrap();
    let l = system.layout;
    let mut y = system.initial_state();
    for (k, i) in l.qs().chain(l.qr()).enumerate() {
        y[i] = 1e-9 * (1.0 + 0.1 * (k % 7) as f64) * if k % 2 == 0 { 1.0 } else { -1.0 };
    }
    let mut integrator =
        Integrator::new(Settings::new(Method::Dop853).with_tolerances(1e-8, 1e-15));
    let e0 = system.stored_energy(0.0, &y);
    assert!(e0 > 0.0);
    let mut energies = Vec::new();
    let mut t = 0.0;
    for _ in 0..4 {
        let t1 = t + 2.5e-4;
        integrator
            .integrate(&mut system, t, &y, t1, &mut ())
            .unwrap();
        y.copy_from_slice(integrator.state());
        t = t1;
        energies.push(system.stored_energy(t, &y));
    }
    // Energy never grows (dissipative system at rest, up to integration error)...
    let mut prev = e0;
    for &e in &energies {
        assert!(e <= prev * (1.0 + 1e-6), "energy grew: {prev} -> {e}");
        prev = e;
    }
    // ...and decays: the stator's Q = 500 alone gives exp(-omega t / Q) ~ 0.3 of the
    // operating mode's energy in 1 ms; with the contact damping far less remains.
    assert!(energies[3] < 0.5 * e0, "{:?} of {e0}", energies);
    // The rotor does not start turning from a perturbation.
    assert!(y[l.cd()].abs() < 1e-6, "rotor speed {}", y[l.cd()]);
}

#[test]
fn same_scenario_gives_identical_payloads() {
    let model = Model::build(&active_scenario(FrictionLawName::Coulomb)).unwrap();
    let (a, b) = (out("det-a.mcap"), out("det-b.mcap"));
    usm::sim::run(&model, &options(&model, 5e-5), &a).unwrap();
    usm::sim::run(&model, &options(&model, 5e-5), &b).unwrap();
    for topic in [
        "/stator/modes",
        "/rotor/state",
        "/electrical",
        "/contact",
        "/energy",
    ] {
        let (ma, mb) = (
            read_messages(&a, topic).unwrap(),
            read_messages(&b, topic).unwrap(),
        );
        assert_eq!(ma.len(), mb.len());
        assert!(ma == mb, "{topic} differs");
    }
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "files are byte-identical"
    );
}

#[test]
fn non_finite_state_stops_with_a_readable_file() {
    // A drive of 1e300 V makes the state non-finite at once. The scenario
    // check refuses it (the piezo layer's field limit), so it is set on the
    // built model: the run must still fail cleanly if a state blows up.
    let sc = Scenario::preset("usr60").unwrap();
    let mut model = Model::build(&sc).unwrap();
    model.scenario.excitation.voltage_a_v = 1e300;
    model.scenario.excitation.voltage_b_v = 1e300;
    let path = out("fail.mcap");
    let summary = usm::sim::run(&model, &options(&model, 1e-4), &path).unwrap();
    assert_eq!(summary.status, "failed");
    let reason = summary.reason.unwrap();
    assert!(
        reason.contains("integration failed") && reason.contains("t ="),
        "{reason}"
    );
    let s = McapSummary::read(&path).unwrap();
    match s.run_status() {
        Some(RunStatus::Failed { reason: r }) => assert!(r.contains("integration failed")),
        other => panic!("status {other:?}"),
    }
    assert!(s.topics().contains(&"/energy"));
    // The scenario and parameters travel with the file.
    assert!(s.attachment_names().contains(&"scenario.toml"));
}

#[test]
fn replayed_scenario_attachment_rebuilds_the_same_model() {
    let model = Model::build(&active_scenario(FrictionLawName::Smoothed)).unwrap();
    let path = out("replay.mcap");
    usm::sim::run(&model, &options(&model, 2e-5), &path).unwrap();
    let text =
        String::from_utf8(usm::record::read_attachment(&path, "scenario.toml").unwrap()).unwrap();
    let again = Scenario::from_toml_str(&text, "attachment").unwrap();
    assert_eq!(again, model.scenario);
}

#[test]
fn sigint_finishes_the_file_as_interrupted() {
    let path = out("sigint.mcap");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_usm"))
        .args([
            "run",
            "--quiet",
            "--duration-s",
            "1",
            "-o",
            path.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Let it write a few segments, then interrupt.
    let start = std::time::Instant::now();
    while start.elapsed() < std::time::Duration::from_secs(60) {
        std::thread::sleep(std::time::Duration::from_millis(200));
        if McapSummary::read(&path)
            .map(|s| s.message_count > 200)
            .unwrap_or(false)
            || start.elapsed().as_secs() > 3
        {
            break;
        }
    }
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("interrupted"), "{err}");
    let s = McapSummary::read(&path).unwrap();
    match s.run_status() {
        Some(RunStatus::Interrupted { reason }) => assert!(reason.contains("SIGINT")),
        other => panic!("status {other:?}"),
    }
    assert!(s.message_count > 0);
}

#[test]
fn plots_of_a_run_are_written() {
    let model = Model::build(&active_scenario(FrictionLawName::Smoothed)).unwrap();
    let path = out("plot.mcap");
    usm::sim::run(&model, &options(&model, 2e-5), &path).unwrap();
    let dir = out("plots");
    let files = usm::cli::plot::plot_run(&path, &dir).unwrap();
    // Five time-series figures (the run is too short for the analysis's), SVG and PNG.
    assert_eq!(files.len(), 10);
    for f in files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "png"))
    {
        let bytes = std::fs::read(f).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", f.display());
    }
    for f in files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "svg"))
    {
        let text = std::fs::read_to_string(f).unwrap();
        // One polyline per series, with as many points as samples.
        assert!(
            text.starts_with("<svg") && text.contains("<polyline"),
            "{}",
            f.display()
        );
    }
}

#[test]
fn reversed_phase_mirrors_the_motion() {
    // Phase 180 deg with the switch-on phase shifted by 180 deg is the exact
    // mirror image x -> -x of phase 0: the rotor turns the other way, at the
    // same speed, sample by sample.
    let forward = active_scenario(FrictionLawName::Smoothed);
    let mut reverse = forward.clone();
    reverse.excitation.phase_deg = 180.0;
    reverse.excitation.start_phase_deg = 180.0;
    let speeds = |sc: &Scenario, name: &str| {
        let model = Model::build(sc).unwrap();
        let path = out(name);
        usm::sim::run(&model, &options(&model, 1.2e-4), &path).unwrap();
        read_messages(&path, "/rotor/state")
            .unwrap()
            .into_iter()
            .map(|(_, v)| v["speed_rpm"].as_f64().unwrap())
            .collect::<Vec<_>>()
    };
    let (a, b) = (speeds(&forward, "fwd.mcap"), speeds(&reverse, "rev.mcap"));
    assert_eq!(a.len(), b.len());
    let vmax = a.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    assert!(vmax > 1.0, "the rotor started: {vmax} rpm");
    for (va, vb) in a.iter().zip(&b) {
        assert!((va + vb).abs() <= 1e-6 * vmax, "{va} vs {vb}");
    }
    assert!(
        *a.last().unwrap() > 0.0,
        "forward wave drives the rotor forward"
    );
}

/// (time, fired points, state before the switch, state after)
type Switch = (f64, Vec<usize>, Vec<f64>, Vec<f64>);

/// States at the sampling grid and the located events of one integration.
#[derive(Default)]
struct Trace {
    samples: Vec<(f64, Vec<f64>)>,
    events: Vec<Switch>,
}

impl usm::integrate::Observer for Trace {
    fn on_sample(&mut self, t: f64, y: &[f64]) {
        self.samples.push((t, y.to_vec()));
    }
    fn on_event(&mut self, e: &usm::integrate::EventReport<'_>) {
        self.events.push((
            e.t,
            e.fired.to_vec(),
            e.state_before.to_vec(),
            e.state_after.to_vec(),
        ));
    }
}

fn trace(
    model: &Model,
    friction: Option<TransientFriction>,
    duration_s: f64,
) -> (MotorSystem<'_>, Trace) {
    let (exc, load) = usm::sim::system::drive_from_scenario(&model.scenario);
    let mut sys = match friction {
        Some(f) => MotorSystem::with_friction(model, exc, load, 96, f).unwrap(),
        None => MotorSystem::new(model, exc, load, 96).unwrap(),
    };
    let o = options(model, duration_s);
    let settings = usm::sim::integrator_settings(model, &sys.layout, &o);
    let mut integ = Integrator::new(settings);
    let mut tr = Trace::default();
    let y0 = sys.initial_state();
    integ
        .integrate(&mut sys, 0.0, &y0, duration_s, &mut tr)
        .unwrap();
    (sys, tr)
}

/// Switched Coulomb (mu_s = 0.3 > mu_k = 0.2): every located switch sits on
/// its switching surface, and between switches every point obeys its mode:
/// sticking points inside the static cone |tau| <= mu_s p, slipping points
/// with the slip speed in their direction (seed eqs. 3.42, 3.46 per point).
#[test]
fn coulomb_point_switches_are_located_on_their_surfaces() {
    let mut sc = active_scenario(FrictionLawName::Coulomb);
    sc.friction.mu_static = 0.3;
    let model = Model::build(&sc).unwrap();
    let (mut sys, tr) = trace(&model, None, 1.0e-4);
    let l = sys.layout;
    assert_eq!(l.modes, l.points);
    assert!(tr.events.len() > 20, "{} switch events", tr.events.len());
    // Scales: the static pressure and a surface speed of 0.1 m/s.
    let p_scale = sys.layer.normal_stiffness_n_m3 * sys.layer.precompression_m;
    let v_scale = 0.1;
    let mut dy = vec![0.0; l.dim()];
    let (mut sticks, mut slips) = (0, 0);
    for (t, fired, before, after) in &tr.events {
        sys.evaluate(*t, before, &mut dy);
        for &i in fired {
            let mode = before[l.modes().start + i];
            let (p, tau, w) = (
                sys.ws.point_pressure_pa[i],
                sys.ws.point_stick_stress_pa[i],
                sys.ws.point_slip_m_s[i],
            );
            // The dense output carries the integration error (rtol 1e-7):
            // the switching functions vanish to that level of their scales.
            if mode == MODE_STICK {
                assert!(
                    (0.3 * p - tau.abs()).abs() < 1e-6 * 0.3 * p_scale,
                    "t {t} point {i}: {p} {tau}"
                );
                assert_eq!(after[l.modes().start + i], tau.signum());
                slips += 1;
            } else {
                assert!(w.abs() < 1e-6 * v_scale, "t {t} point {i}: slip speed {w}");
                if p > 0.0 {
                    assert_eq!(after[l.modes().start + i], MODE_STICK);
                    sticks += 1;
                }
            }
        }
    }
    assert!(sticks > 0 && slips > 0, "stick {sticks}, slip {slips}");
    for (t, y) in &tr.samples {
        sys.evaluate(*t, y, &mut dy);
        for i in 0..l.points {
            let mode = y[l.modes().start + i];
            let (p, tau, w) = (
                sys.ws.point_pressure_pa[i],
                sys.ws.point_stick_stress_pa[i],
                sys.ws.point_slip_m_s[i],
            );
            if mode == MODE_STICK && p > 0.0 {
                assert!(
                    tau.abs() <= 0.3 * p + 1e-6 * 0.3 * p_scale,
                    "t {t} point {i} outside the cone"
                );
            } else if mode != MODE_STICK {
                assert!(
                    mode * w >= -1e-6 * v_scale,
                    "t {t} point {i}: slips against its direction ({w})"
                );
            }
        }
    }
}

/// Two formulations of Coulomb with equal coefficients agree: the per-point
/// modes with located switches (what `usm run` uses) and the continuous clamp
/// `tau = clamp(tau_stick, -mu p, mu p)`, which needs no events. The
/// tangential resultant agrees at every sample to the integration error
/// (rtol 1e-8; measured 5e-6 of mu N): asserted to 1e-4 of mu N.
#[test]
fn switched_coulomb_agrees_with_the_continuous_clamp() {
    let mut sc = active_scenario(FrictionLawName::Coulomb);
    sc.simulation.relative_tolerance = 1e-8;
    let model = Model::build(&sc).unwrap();
    let (mut sw, tr_sw) = trace(&model, None, 1.0e-4);
    let (mut cl, tr_cl) = trace(&model, Some(TransientFriction::Coulomb { mu: 0.2 }), 1.0e-4);
    assert_eq!(cl.layout.modes, 0);
    assert!(!tr_sw.events.is_empty() && tr_cl.events.is_empty());
    let mu_n = 0.2 * model.model_preload_n;
    let mut dy = vec![0.0; sw.layout.dim()];
    let mut dy2 = vec![0.0; cl.layout.dim()];
    let mut worst: f64 = 0.0;
    let mut peak: f64 = 0.0;
    for ((t, a), (t2, b)) in tr_sw.samples.iter().zip(&tr_cl.samples) {
        assert_eq!(t, t2);
        sw.evaluate(*t, a, &mut dy);
        cl.evaluate(*t, b, &mut dy2);
        let (fa, fb) = (sw.ws.tangential_resultant_n, cl.ws.tangential_resultant_n);
        worst = worst.max((fa - fb).abs());
        peak = peak.max(fa.abs());
    }
    assert!(
        peak > 0.05 * mu_n,
        "the contact slipped: peak {peak} of mu N {mu_n}"
    );
    assert!(
        worst < 1e-4 * mu_n,
        "formulations differ by {worst} N (mu N = {mu_n} N)"
    );
}

/// For a pure forward travelling wave w_s = A cos(k x - Omega t) on the
/// The bounded exit release: the normal layer energy's rate,
/// by central differences along the trajectory, equals the elastic power
/// into the zones minus the energy carried out across the viscous exit
/// edges at their speeds (Leibniz's rule over moving zones), to the
/// difference's O((Omega dt)^2) error. A travelling wave of 2 um on the
/// preloaded stack at 400 rpm: three zones, each with a viscous exit edge.
#[test]
fn exit_release_satisfies_leibniz_over_the_moving_zones() {
    let mut sc = active_scenario(FrictionLawName::Smoothed);
    sc.load.mode = LoadMode::Speed;
    sc.load.speed_rpm = 400.0;
    let model = Model::build(&sc).unwrap();
    let (exc, load) = usm::sim::system::drive_from_scenario(&sc);
    let mut sys = MotorSystem::new(&model, exc, load, 96).unwrap();
    let l = sys.layout;
    let n = model.geometry.n_waves;
    let omega = 2.0 * std::f64::consts::PI * sc.excitation.frequency_hz;
    let amp = 2e-6;
    let mut y = sys.initial_state();
    y[l.qs().start + usm::model::FourierBasis::cos_index(n)] = amp;
    y[l.vs().start + usm::model::FourierBasis::sin_index(n)] = amp * omega;
    let t = 1e-4;
    let mut dydt = vec![0.0; l.dim()];
    sys.evaluate(t, &y, &mut dydt);
    let elastic = sys.ws.normal_elastic_power_w;
    assert_eq!(sys.ws.zones.len(), n, "zones {:?}", sys.ws.zones);
    let exit = sys.exit_flux_power(t, &y);
    let dt = 1e-9;
    let energy_at = |sys: &mut MotorSystem, sign: f64| {
        let ys: Vec<f64> = y
            .iter()
            .zip(&dydt)
            .map(|(v, d)| v + sign * dt * d)
            .collect();
        sys.normal_layer_energy(t + sign * dt, &ys)
    };
    let rate = (energy_at(&mut sys, 1.0) - energy_at(&mut sys, -1.0)) / (2.0 * dt);
    eprintln!("dE_n/dt {rate:.9e} W, elastic {elastic:.9e} W, exit {exit:.9e} W");
    assert!(exit > 0.0, "exit release {exit}");
    // Central difference on y + dt y' (not the exact path): O(dt^2 |y''|)
    // in the state, (Omega dt)^2 = 7e-8 relative to the elastic swing.
    assert!(
        (rate - (elastic - exit)).abs() < 1e-5 * elastic.abs().max(exit.abs()),
        "rate {rate} vs {}",
        elastic - exit
    );
}

/// stator and a rotor at rest, both speed bounds equal the crest speed of
/// the stator surface a_s k A Omega (seed eq. 3.55), to rounding: the crest
/// sits on the evaluation grid (t = 0, crest at x = 0).
#[test]
fn speed_bounds_of_a_travelling_wave_are_the_crest_speed() {
    let sc = active_scenario(FrictionLawName::Smoothed);
    let model = Model::build(&sc).unwrap();
    let (exc, load) = usm::sim::system::drive_from_scenario(&sc);
    let mut sys = MotorSystem::new(&model, exc, load, 96).unwrap();
    let l = sys.layout;
    let n = model.geometry.n_waves;
    let k = 2.0 * std::f64::consts::PI / model.geometry.wavelength_m;
    let omega = 2.0 * std::f64::consts::PI * sc.excitation.frequency_hz;
    let amp = 2e-6;
    let mut y = sys.initial_state();
    // w = A cos(kx - Omega t): at t = 0 q_cos = A, w_dot = A Omega sin(kx): v_sin = A Omega.
    y[l.qs().start + usm::model::FourierBasis::cos_index(n)] = amp;
    y[l.vs().start + usm::model::FourierBasis::sin_index(n)] = amp * omega;
    let (rigid, flexible) = sys.speed_bounds_rpm(0.0, &y);
    let want = sys.layer.stator_offset_m * k * amp * omega * 60.0
        / (2.0 * std::f64::consts::PI * sys.radius_m);
    assert!((rigid - want).abs() < 1e-12 * want, "{rigid} vs {want}");
    assert!(
        (flexible - want).abs() < 1e-12 * want,
        "{flexible} vs {want}"
    );
}

/// The Foxglove layout shipped in `tools/` only refers to what `usm run`
/// writes: every plotted path is a recorded topic with that field (and
/// array index), the raw-message panel's topic exists, and the layout tree
/// uses exactly the configured panels.
#[test]
fn foxglove_layout_matches_the_recorded_topics() {
    let mut sc = active_scenario(FrictionLawName::Smoothed);
    sc.output.scene_every_samples = Some(4);
    let model = Model::build(&sc).unwrap();
    let path = out("layout.mcap");
    usm::sim::run(&model, &options(&model, 1e-5), &path).unwrap();
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/foxglove-layout.json"),
    )
    .unwrap();
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let configs = layout["configById"].as_object().unwrap();
    let summary = McapSummary::read(&path).unwrap();
    let topics = summary.topics();
    let mut checked = 0;
    for (id, cfg) in configs {
        if id.starts_with("Plot!") {
            for p in cfg["paths"].as_array().unwrap() {
                let value = p["value"].as_str().unwrap();
                let (topic, rest) = value.split_at(value.rfind('.').unwrap());
                let field = &rest[1..];
                assert!(topics.contains(&topic), "{id}: topic {topic} not recorded");
                let (name, index) = match field.find('[') {
                    Some(i) => (
                        &field[..i],
                        Some(field[i + 1..field.len() - 1].parse::<usize>().unwrap()),
                    ),
                    None => (field, None),
                };
                let msgs = read_messages(&path, topic).unwrap();
                let v = &msgs[0].1[name];
                match index {
                    Some(i) => assert!(v.as_array().is_some_and(|a| i < a.len()), "{id}: {value}"),
                    None => assert!(v.is_number(), "{id}: {value} is not a recorded number"),
                }
                checked += 1;
            }
        } else if id.starts_with("RawMessages!") {
            let topic = cfg["topicPath"].as_str().unwrap();
            assert!(topics.contains(&topic), "{id}: topic {topic}");
        } else if id.starts_with("RosOut!") {
            let topic = cfg["topicToRender"].as_str().unwrap();
            assert!(topics.contains(&topic), "{id}: topic {topic}");
        } else if id.starts_with("3D!") {
            for topic in cfg["topics"].as_object().unwrap().keys() {
                assert!(
                    summary
                        .message_counts
                        .get(topic.as_str())
                        .copied()
                        .unwrap_or(0)
                        > 0,
                    "{id}: {topic}"
                );
            }
        } else {
            panic!("{id}: a panel this test does not check");
        }
    }
    assert!(checked >= 10, "{checked} plotted paths");
    // Every topology event is also a foxglove.Log line, and the run's end is the last.
    let count = |t: &str| summary.message_counts.get(t).copied().unwrap_or(0);
    assert_eq!(count("/log"), count("/events") + 1);
    let logs = read_messages(&path, "/log").unwrap();
    let last = &logs.last().unwrap().1;
    assert!(last["message"]
        .as_str()
        .unwrap()
        .starts_with("run completed at t = "));
    assert_eq!(last["timestamp"]["nsec"].as_u64().unwrap(), 10_000);
    // Every panel of the tree is configured and every configured panel is placed.
    fn leaves(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::String(s) => out.push(s.clone()),
            serde_json::Value::Object(o) => {
                leaves(&o["first"], out);
                leaves(&o["second"], out);
            }
            _ => panic!("layout node {v}"),
        }
    }
    let mut placed = Vec::new();
    leaves(&layout["layout"], &mut placed);
    placed.sort();
    let mut ids: Vec<String> = configs.keys().cloned().collect();
    ids.sort();
    assert_eq!(placed, ids);
}

/// Every shipped scenario runs (a few periods, a coarse layer) and its file
/// reads back with all topics, the replay attachment and a closed balance.
#[test]
fn every_shipped_scenario_runs_and_reads_back() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        // study-*.toml are study files (usm study), not scenarios.
        .filter(|p| {
            !p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("study-")
        })
        .collect();
    names.sort();
    assert!(names.len() >= 7, "{names:?}");
    for file in names {
        let text = std::fs::read_to_string(&file).unwrap();
        let sc = Scenario::from_toml_str(&text, &file.display().to_string()).unwrap();
        let model = Model::build(&sc).unwrap();
        let mut o = options(&model, 3.0 / sc.excitation.frequency_hz);
        o.layer_points = 16 * model.geometry.n_waves;
        let path = out(&format!(
            "shipped-{}.mcap",
            file.file_stem().unwrap().to_string_lossy()
        ));
        let summary = usm::sim::run(&model, &o, &path).unwrap();
        assert_eq!(summary.status, "completed", "{}", file.display());
        assert!(
            summary.energy_balance_residual.abs() < 1e-6,
            "{}: {}",
            file.display(),
            summary.energy_balance_residual
        );
        let s = McapSummary::read(&path).unwrap();
        for topic in [
            "/stator/modes",
            "/rotor/modes",
            "/rotor/state",
            "/electrical",
            "/probes",
            "/contact",
            "/energy",
            "/events",
        ] {
            assert!(s.topics().contains(&topic), "{}: {topic}", file.display());
        }
        assert!(s.attachment_names().contains(&"scenario.toml"));
        assert!(read_messages(&path, "/rotor/state").unwrap().len() >= 3 * 32);
    }
}

/// The ledger of a harmonic (`output.harmonic_powers`): the
/// powers the contact's normal elastic and viscous pressure, its tangential
/// stress and the damping feed into harmonic `j` of each body add up to the
/// rate of that harmonic's modal energy `(m v^2 + k q^2) / 2` (diagonal
/// matrices, no piezo forcing off the operating harmonic), to rounding; and
/// without friction the tangential part vanishes.
#[test]
fn harmonic_power_ledger_closes_and_splits_by_stress() {
    for mu in [0.2, 0.0] {
        let mut sc = active_scenario(FrictionLawName::Smoothed);
        sc.friction.mu0 = mu;
        sc.load.mode = LoadMode::Speed;
        sc.load.speed_rpm = 360.0;
        let model = Model::build(&sc).unwrap();
        let (exc, load) = usm::sim::system::drive_from_scenario(&sc);
        let mut sys = MotorSystem::new(&model, exc, load, 96).unwrap();
        let l = sys.layout;
        let n = model.geometry.n_waves;
        let omega = 2.0 * std::f64::consts::PI * sc.excitation.frequency_hz;
        let mut y = sys.initial_state();
        let (c, s) = (
            usm::model::FourierBasis::cos_index,
            usm::model::FourierBasis::sin_index,
        );
        y[l.qs().start + c(n)] = 2e-6;
        y[l.vs().start + s(n)] = 2e-6 * omega;
        // A parasitic pair's worth of motion on harmonics 1 and 2.
        y[l.qs().start + c(2)] = 2e-7;
        y[l.vs().start + s(2)] = 2e-7 * 0.47 * omega;
        y[l.qr().start + c(1)] = 1e-7;
        y[l.vr().start + c(1)] = -1e-7 * 0.52 * omega;
        y[l.vs().start + c(1)] = 1e-7 * 0.52 * omega;
        y[l.vr().start + s(2)] = 1e-7 * 0.47 * omega;
        let t = 1e-4;
        let p = sys.harmonic_powers(t, &y);
        let mut dydt = vec![0.0; l.dim()];
        sys.evaluate(t, &y, &mut dydt);
        for (body, b, m, q, v) in [
            ("stator", &p.stator, &model.stator_matrices, l.qs(), l.vs()),
            ("rotor", &p.rotor, &model.rotor_matrices, l.qr(), l.vr()),
        ] {
            for j in [1usize, 2] {
                let mut rate = 0.0;
                for i in [c(j), s(j)] {
                    let (qi, vi, ai) = (y[q.start + i], y[v.start + i], dydt[v.start + i]);
                    rate += m.mass[(i, i)] * vi * ai + m.stiffness[(i, i)] * qi * vi;
                }
                let frac = model.geometry.ring_fraction;
                let parts = [
                    b.normal_elastic_w[j - 1],
                    b.normal_viscous_w[j - 1],
                    b.tangential_w[j - 1],
                    b.damping_w[j - 1],
                ];
                let sum: f64 = parts.iter().sum();
                let scale = parts.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
                assert!(scale > 0.0, "{body} {j}: no power");
                assert!(
                    (sum - rate).abs() < 1e-10 * scale,
                    "mu {mu}, {body} harmonic {j}: parts {parts:?} sum {sum} vs dE/dt {rate} (model strip, ring fraction {frac})"
                );
                if mu == 0.0 {
                    assert!(
                        parts[2].abs() < 1e-12 * scale,
                        "{body} {j}: tangential {} without friction",
                        parts[2]
                    );
                }
            }
        }
    }
}

/// The active scenario with point pressures (`simulation.layer_pressure =
/// "point"`) and the law given.
fn point_pressure_model(law: FrictionLawName) -> Model {
    let mut sc = active_scenario(law);
    sc.simulation.layer_pressure = usm::scenario::LayerPressure::Point;
    Model::build(&sc).unwrap()
}

/// With point pressures the smoothed and slip laws carry contact modes, and
/// a point's entry is a located event: every fired free point sits on its
/// zone's edge (`min(k_N eps, p)` vanishes to the dense output's error,
/// rtol 1e-7 of the static pressure), and at every sample no point that a
/// zone covers is left free (its pressure would be missing from its friction).
#[test]
fn point_entries_are_located_on_the_zone_edges() {
    use usm::integrate::OdeSystem;
    use usm::sim::layer::{CONTACT_FREE, CONTACT_IN};
    let model = point_pressure_model(FrictionLawName::Smoothed);
    let (mut sys, tr) = trace(&model, None, 2.5e-4);
    let l = sys.layout;
    assert_eq!(l.modes, l.points);
    let p_scale = sys.layer.normal_stiffness_n_m3 * sys.layer.precompression_m;
    let o = l.modes().start;
    let mut g = vec![0.0; l.points];
    let mut entries = 0;
    for (t, fired, before, _) in &tr.events {
        // The event functions fill the points' k_N eps and p.
        sys.events(*t, before, &mut g);
        for &i in fired {
            if before[o + i] == CONTACT_FREE {
                let (e, p) = (
                    sys.ws.point_compression_pa[i],
                    sys.ws.point_field_pressure_pa[i],
                );
                assert!(
                    e.min(p).abs() < 1e-6 * p_scale,
                    "t {t} point {i}: k_N eps {e}, p {p}"
                );
                entries += 1;
            }
        }
    }
    // Each point meets about one zone per period once the start's full
    // contact has opened: 96 points give hundreds of entries in 11 periods.
    assert!(
        entries > 96,
        "{entries} entries of {} events",
        tr.events.len()
    );
    for (t, y) in &tr.samples {
        sys.events(*t, y, &mut g);
        for i in 0..l.points {
            let (e, p) = (
                sys.ws.point_compression_pa[i],
                sys.ws.point_field_pressure_pa[i],
            );
            if e.min(p) > 1e-6 * p_scale {
                assert_eq!(y[o + i], CONTACT_IN, "t {t} point {i}");
            }
        }
    }
}

/// The power balance with point pressures, for each law (the switched
/// Coulomb law keeps its stick/slip modes; its entries are not located):
/// to 1e-6 of the input energy at every sample.
#[test]
fn energy_balance_closes_with_point_pressures() {
    for law in [
        FrictionLawName::Smoothed,
        FrictionLawName::Slip,
        FrictionLawName::Coulomb,
    ] {
        let model = point_pressure_model(law);
        let path = out(&format!("balance-point-{law:?}.mcap"));
        let summary = usm::sim::run(&model, &options(&model, 1.0e-4), &path).unwrap();
        assert_eq!(summary.status, "completed");
        let (samples, input_final) = assert_balance(&path, 1e-6);
        assert!(samples > 100 && input_final > 0.0, "{law:?}");
    }
}
