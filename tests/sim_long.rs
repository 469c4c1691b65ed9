//! Long physics runs (minutes): `cargo test --release --test long sim_long:: -- --ignored`.
//! CI runs them in a separate step after the default suite.

use usm::model::Model;
use usm::record::read_messages;
use usm::scenario::Scenario;
use usm::sim::RunOptions;

fn run(sc: &Scenario, name: &str, duration_s: f64) -> Vec<(f64, f64)> {
    run_with(sc, name, duration_s, "speed_rpm")
}

fn run_with(sc: &Scenario, name: &str, duration_s: f64, field: &str) -> Vec<(f64, f64)> {
    let model = Model::build(sc).unwrap();
    let mut o = RunOptions::from_model(&model);
    o.duration_s = duration_s;
    o.show_progress = false;
    let path = std::env::temp_dir().join(format!("usm-long-{}-{name}.mcap", std::process::id()));
    if !path.exists() {
        let s = usm::sim::run(&model, &o, &path).unwrap();
        assert_eq!(s.status, "completed");
    }
    read_messages(&path, "/rotor/state")
        .unwrap()
        .into_iter()
        .map(|(t, v)| (t as f64 * 1e-9, v[field].as_f64().unwrap()))
        .collect()
}

/// Mean over whole excitation periods in `[t0, t1)`.
fn mean_speed(samples: &[(f64, f64)], t0: f64, t1: f64) -> f64 {
    let v: Vec<f64> = samples
        .iter()
        .filter(|s| s.0 >= t0 && s.0 < t1)
        .map(|s| s.1)
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}

/// The 400 V start-up on the smooth interface these tests were written on
/// (`scenarios/usr60-startup.toml`).
fn startup_400v() -> Scenario {
    Scenario::from_toml_str(
        include_str!("../scenarios/usr60-startup.toml"),
        "usr60-startup",
    )
    .unwrap()
}

#[test]
#[ignore]
fn start_up_turns_and_standing_wave_does_not() {
    let startup = startup_400v();
    let duration = 2.0e-3;
    let running = run(&startup, "startup", duration);
    let mut standing = startup.clone();
    standing.excitation.phase_deg = 90.0;
    let still = run(&standing, "standing", duration);
    let v_travel = mean_speed(&running, 1.5e-3, duration);
    let v_standing = mean_speed(&still, 1.5e-3, duration);
    // Forward travelling wave: the rotor turns forward (seed Section 1.1).
    assert!(v_travel > 50.0, "travelling-wave speed {v_travel} rpm");
    // Standing wave: no mean rotation, below 1 % of the travelling-wave speed.
    assert!(
        v_standing.abs() < 0.01 * v_travel,
        "standing-wave speed {v_standing} rpm vs {v_travel}"
    );
    // Run-up with the smoothed law: the speed averaged over 0.1 ms windows rises monotonically.
    let windows: Vec<f64> = (1..20)
        .map(|k| mean_speed(&running, k as f64 * 1e-4, (k + 1) as f64 * 1e-4))
        .collect();
    for w in windows.windows(2) {
        assert!(
            w[1] >= w[0] - 1e-3 * w[0].abs(),
            "run-up not monotone: {windows:?}"
        );
    }
    // Speed bounds (same run, read back): in every 0.1 ms window the mean
    // speed stays below the mean of the largest speed at which a layer point
    // could stick, max_x (a_s w_s_dot' + b_r w_r_dot'). The seed's
    // rigid-rotor bound (3.55) leaves out the rotor face's own motion
    // (b_r w_r_dot'); the flexible rotor bends with the stator under the
    // contact and its face moves against the stator surface, so the rotor
    // can exceed (3.55): measured and printed, not asserted.
    let flexible = run_with(&startup, "startup", duration, "flexible_speed_bound_rpm");
    let rigid = run_with(&startup, "startup", duration, "speed_bound_rpm");
    for k in 5..20 {
        let (t0, t1) = (k as f64 * 1e-4, (k + 1) as f64 * 1e-4);
        let (v, vf, vr) = (
            mean_speed(&running, t0, t1),
            mean_speed(&flexible, t0, t1),
            mean_speed(&rigid, t0, t1),
        );
        assert!(
            v < vf,
            "window {t0}: speed {v} rpm above the flexible bound {vf}"
        );
        println!("window {t0:.1e} s: speed {v:.1} rpm, flexible bound {vf:.1}, rigid bound (3.55) {vr:.1}");
    }
}

/// Records located topology changes (bracket and both states).
#[derive(Default)]
/// Located signature changes: bracket, signatures (zone count, full contact
/// in bit 32) before and after, states before and after.
#[allow(clippy::type_complexity)]
struct Changes(Vec<(f64, f64, u64, u64, Vec<f64>, Vec<f64>)>);

impl usm::integrate::Observer for Changes {
    fn on_signature_change(&mut self, c: &usm::integrate::SignatureChange<'_>) {
        self.0.push((
            c.t_before,
            c.t,
            c.before,
            c.after,
            c.state_before.to_vec(),
            c.state_after.to_vec(),
        ));
    }
}

/// `(max|eps_dot|, max|v_s| + max|v_r|)` over the ring (m/s), on a fine grid.
fn surface_rates(sys: &usm::sim::MotorSystem, y: &[f64]) -> (f64, f64) {
    let model = sys.model;
    let l = sys.layout;
    let (sb, rb) = (&model.stator_basis, &model.rotor_basis);
    let cd = y[l.cd()];
    let length = model.geometry.model_length_m;
    let (mut gap, mut vs_max, mut vr_max) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..20_000 {
        let x = i as f64 * length / 20_000.0;
        let d1 = sb.eval(&y[l.qs()], x).d1 - rb.eval(&y[l.qr()], x).d1;
        let (vs, vr) = (sb.value(&y[l.vs()], x), rb.value(&y[l.vr()], x));
        gap = gap.max((vs - vr + cd * d1).abs());
        vs_max = vs_max.max(vs.abs());
        vr_max = vr_max.max(vr.abs());
    }
    (gap, vs_max + vr_max)
}

/// Smallest zone indicator `min(k_N eps, p)` over the ring, computed
/// independently of the layer's bracketing grid: a fine scan of the modal
/// fields refined by golden sections (Pa).
fn min_indicator(sys: &usm::sim::MotorSystem, y: &[f64]) -> f64 {
    let model = sys.model;
    let l = sys.layout;
    let (sb, rb) = (&model.stator_basis, &model.rotor_basis);
    let kn = sys.layer.normal_stiffness_n_m3;
    let theta = sys.layer.relaxation_time_s;
    let cd = y[l.cd()];
    let h = |x: f64| {
        let eps = sys.layer.precompression_m + sb.value(&y[l.qs()], x) - rb.value(&y[l.qr()], x);
        let d1 = sb.eval(&y[l.qs()], x).d1 - rb.eval(&y[l.qr()], x).d1;
        let rate = sb.value(&y[l.vs()], x) - rb.value(&y[l.vr()], x) + cd * d1;
        (kn * eps).min(kn * (eps + theta * rate))
    };
    let length = model.geometry.model_length_m;
    let n = 20_000;
    let (mut best_x, mut best) = (0.0, f64::INFINITY);
    for i in 0..n {
        let x = i as f64 * length / n as f64;
        let v = h(x);
        if v < best {
            (best_x, best) = (x, v);
        }
    }
    let (mut a, mut b) = (best_x - length / n as f64, best_x + length / n as f64);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..80 {
        let (c, d) = (b - g * (b - a), a + g * (b - a));
        if h(c) < h(d) {
            b = d;
        } else {
            a = c;
        }
    }
    best.min(h(0.5 * (a + b)))
}

/// The start-up's opening (the topology change from full contact into one
/// zone per wave) is located where the smallest indicator over the ring
/// crosses zero, to within the bracket and the restart state's integration
/// error: it is >= 0 just before and <= 0 at the restart point, and the
/// bracket is the event tolerance (1e-12 of the time). The state stays
/// n_waves-periodic (the other harmonics at round-off, below 1e-12 of the
/// operating family), so the n_waves gaps open together. The opening
/// grazes: the smallest indicator reaches zero with a small rate, so
/// differences between the gaps' indicators at the level of round-off and
/// of the dense output's error can let some gaps open a few picoseconds
/// ahead and close again (measured: two of three, for 1.2e-16 s, 4e-12 s
/// before the opening); such excursions come in pairs and end before it.
#[test]
#[ignore]
fn topology_change_is_located_where_the_contact_opens() {
    use usm::integrate::Integrator;
    let sc = startup_400v();
    let model = Model::build(&sc).unwrap();
    let (exc, load) = usm::sim::system::drive_from_scenario(&sc);
    let mut sys = usm::sim::MotorSystem::new(&model, exc, load, 96).unwrap();
    let mut o = RunOptions::from_model(&model);
    o.layer_points = 96;
    let mut settings = usm::sim::integrator_settings(&model, &sys.layout, &o);
    settings.sampling = usm::integrate::Sampling::None;
    let mut integ = Integrator::new(settings);
    let mut changes = Changes::default();
    let y0 = sys.initial_state();
    // The run settings pause every 2,000 accepted steps (the recorder's
    // flush); continue until the contact has opened or 1 ms has passed. The
    // signature also changes where layer points switch between stick and
    // slip under full contact: the opening is the first change that leaves
    // full contact, as the integrator located it.
    const FULL: u64 = 1 << 32;
    let t_end = 1.0e-3;
    let mut stats = integ
        .integrate(&mut sys, 0.0, &y0, t_end, &mut changes)
        .unwrap();
    let n_waves = model.geometry.n_waves as u64;
    let opened = |c: &Changes| c.0.iter().position(|ch| ch.3 == n_waves);
    while stats.paused && stats.t_final < t_end && opened(&changes).is_none() {
        stats = integ.continue_to(&mut sys, t_end, &mut changes).unwrap();
    }
    let k = opened(&changes).expect("the contact opens into one zone per wave within 1 ms");
    let (t0, t1, sig_before, _, before, after) = &changes.0[k];
    eprintln!(
        "opening at {t1} s (signature change {} of {})",
        k + 1,
        changes.0.len()
    );
    assert!(t1 - t0 <= 1e-12 * 2.0 * t1, "bracket [{t0}, {t1}]");
    assert_eq!(*sig_before, FULL | 1, "full contact, one zone, before");
    // Earlier excursions out of full contact come in pairs that return to it.
    let out_of_full = changes.0[..k].iter().filter(|c| c.3 & FULL == 0).count();
    let back_to_full = changes.0[..k].iter().filter(|c| c.3 == FULL | 1).count();
    assert_eq!(out_of_full, back_to_full, "excursions before the opening");
    let q = &after[sys.layout.qs()];
    let (mut family, mut other) = (0.0f64, 0.0f64);
    for j in 1..=(q.len() - 1) / 2 {
        let a = q[2 * j - 1].hypot(q[2 * j]);
        if j as u64 % n_waves == 0 {
            family = family.max(a);
        } else {
            other = other.max(a);
        }
    }
    eprintln!(
        "harmonics outside the operating family: {:.1e} of it",
        other / family
    );
    assert!(other <= 1e-12 * family, "{other} vs {family}");
    // How close to zero the fine scan's minimum must be at either end of the
    // bracket, on its side: (1) over the bracket the indicator moves by at
    // most k_N max|eps_dot| (t1 - t0), 1.2 x for the viscous branch's theta
    // d(eps_dot)/dt ~ theta Omega = 0.1 of it; (2) the restart state carries
    // the integrator's error, rtol of the surface velocities, which enters
    // eps_dot (their difference) unreduced and is amplified by the viscous
    // branch: k_N theta rtol (max|v_s| + max|v_r|) (0.6 Pa here). Measured:
    // the velocities at the two ends of the bracket differ by 1.7e-10 m/s
    // (1e-9 of them) and the minimum by 5e-3 Pa.
    let scale = sys.layer.normal_stiffness_n_m3 * sys.layer.precompression_m;
    let (kn, theta) = (sys.layer.normal_stiffness_n_m3, sys.layer.relaxation_time_s);
    let (gap_rate, surface_speed) = surface_rates(&sys, after);
    let drift = 1.2 * kn * gap_rate * (t1 - t0)
        + kn * theta * sc.simulation.relative_tolerance * surface_speed;
    let (hb, ha) = (min_indicator(&sys, before), min_indicator(&sys, after));
    eprintln!("indicator before {hb:.3e} Pa, after {ha:.3e} Pa, bracket drift {drift:.3e} Pa");
    assert!(hb >= -drift, "before: {hb} Pa");
    assert!(ha <= drift, "after: {ha} Pa");
    assert!(
        hb.abs().max(ha.abs()) < 1e-6 * scale,
        "{hb} {ha} vs {scale}"
    );
}

/// The dragging quadrant at 360 rpm with every non-operating
/// harmonic seeded at 1 nm, through the parasitic pair's growth and the
/// contact's zone changes (hundreds of topology events), at the default 192
/// layer points: the energy balance stays below 1e-6 of the energy supplied
/// (electrical input, preload work and the rig's work) at every sample.
/// Before the exit release took its bounded form (an exit edge turning
/// tangent had a 1/sqrt singular power) it reached -1.2e-6 at 2.3 ms.
#[test]
#[ignore]
fn dragging_at_360_rpm_keeps_the_balance_through_the_parasitic_growth() {
    let sc = Scenario::from_file(std::path::Path::new(
        "tests/scenarios/usr60-dragging-360-seeded.toml",
    ))
    .unwrap();
    let model = Model::build(&sc).unwrap();
    let mut o = RunOptions::from_model(&model);
    o.show_progress = false;
    let path = std::env::temp_dir().join(format!("usm-long-{}-360.mcap", std::process::id()));
    let s = usm::sim::run(&model, &o, &path).unwrap();
    assert_eq!(s.status, "completed");
    assert!(
        s.topology_events > 100,
        "{} topology events",
        s.topology_events
    );
    assert_balance_of_supplied(&path, 1e-6);
}

/// Asserts the balance residual below `tolerance` of the energy supplied at
/// every sample of `path`.
fn assert_balance_of_supplied(path: &std::path::Path, tolerance: f64) {
    let energy = read_messages(path, "/energy").unwrap();
    let mut worst: f64 = 0.0;
    for (t, e) in &energy {
        let supplied = e["supplied_j"].as_f64().unwrap();
        let residual = e["balance_residual_j"].as_f64().unwrap();
        if supplied > 1e-12 {
            assert!(
                residual.abs() < tolerance * supplied,
                "t = {t} ns: residual {residual} J of {supplied} J supplied"
            );
            worst = worst.max(residual.abs() / supplied);
        }
    }
    eprintln!(
        "{} samples, worst balance {worst:.2e} of the energy supplied",
        energy.len()
    );
}

/// The shipped standing-wave scenario (3 ms, about 1,200
/// topology events as the zones split and merge at the nodes) closes its
/// balance to 1e-7 of the energy supplied at every sample.
#[test]
#[ignore]
fn standing_wave_keeps_the_balance_below_1e_7() {
    let sc =
        Scenario::from_file(std::path::Path::new("scenarios/usr60-standing-wave.toml")).unwrap();
    let model = Model::build(&sc).unwrap();
    let mut o = RunOptions::from_model(&model);
    o.show_progress = false;
    let path = std::env::temp_dir().join(format!("usm-long-{}-sw.mcap", std::process::id()));
    let s = usm::sim::run(&model, &o, &path).unwrap();
    assert_eq!(s.status, "completed");
    assert!(
        s.topology_events > 500,
        "{} topology events",
        s.topology_events
    );
    assert_balance_of_supplied(&path, 1e-7);
}
