//! Steady states with contact on the usr60 operation scenario (48 kHz, 400 V,
//! smoothed friction), rotor held at 50 rpm (the dragging quadrant there).

use crate::steady_common;

use steady_common::*;
use usm::contact::{ContactInputs, ContactSolver};
use usm::model::Model;
use usm::steady::{contact_parameters, SteadyLoad, SteadyOptions, SteadySolver, SteadyState};

const F_HZ: f64 = 48e3;
const SPEED_RPM: f64 = 50.0;

#[test]
fn contact_forces_and_residuals_at_the_converged_state() {
    let model = operation_model();
    let options = SteadyOptions::default();
    let mut solver = SteadySolver::new(&model, options).unwrap();
    let st = solver.solve(&point(&model, F_HZ, SPEED_RPM), None).unwrap();
    let (fs, fr, fc) = solver.contact_forces();

    // The contact module on the same fields, cold.
    assert_forces_and_residuals(&model, &options, &mut solver, &st, (&fs, &fr, fc));
    assert!(st.report.residual <= 1e-10);
    // The axial balance: the contact carries the preload plus the disc
    // spring's change, K_r00 times the rotor's axial deviation (model strip).
    let frac = model.geometry.ring_fraction;
    let expected = model.model_preload_n
        + model.rotor_matrices.stiffness[(0, 0)] * st.report.rotor_axial_deviation_m;
    assert!(rel(st.report.normal_force_n * frac, expected) < 1e-10);
}

/// `P_in = P_out + losses` holds identically for the exact steady state; at
/// the converged one it is off by `sum_i |qdot_i R_i|` (the velocities times
/// the equations' residuals: the balance is `qdot . R`), plus rounding.
#[test]
fn power_balance_within_the_residual_bound() {
    let model = operation_model();
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let st = solver.solve(&point(&model, F_HZ, SPEED_RPM), None).unwrap();
    let (r, _) = solver.residuals(&st).unwrap();
    let frac = model.geometry.ring_fraction;
    let ns = solver.stator_coordinates().len();
    let mut bound = 0.0;
    for (k, &i) in solver.stator_coordinates().iter().enumerate() {
        bound += (st.stator_qdot_m_s[i] * r[k]).abs();
    }
    for (k, &i) in solver.rotor_coordinates().iter().enumerate() {
        bound += (st.rotor_qdot_m_s[i] * r[ns + k]).abs();
    }
    let rep = &st.report;
    let magnitudes = rep.active_power_w.abs()
        + rep.output_power_w.abs()
        + rep.stator_damping_loss_w
        + rep.rotor_damping_loss_w
        + rep.slip_loss_w
        + rep.layer_viscous_zone_loss_w
        + rep.layer_viscous_free_loss_w;
    let tol = bound / frac + 1e-12 * magnitudes;
    assert!(
        rep.power_balance_residual_w.abs() <= tol,
        "balance {:e} W, bound {:e} W (input {} W)",
        rep.power_balance_residual_w,
        tol,
        rep.active_power_w
    );
    // The bound itself is tight: far below the powers.
    assert!(tol < 1e-8 * magnitudes);
}

#[test]
fn reversed_wave_mirrors_speed_and_torque() {
    let model = operation_model();
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let fwd = solver.solve(&point(&model, F_HZ, SPEED_RPM), None).unwrap();
    let mut op = point(&model, F_HZ, -SPEED_RPM);
    op.phase_deg = 180.0;
    let bwd = solver.solve(&op, None).unwrap();
    assert_eq!(fwd.wave_direction, -bwd.wave_direction);
    let (a, b) = (&fwd.report, &bwd.report);
    assert!(
        rel(a.torque_nm, -b.torque_nm) < 1e-10,
        "{} vs {}",
        a.torque_nm,
        b.torque_nm
    );
    assert!(rel(a.operating_amplitude_m, b.operating_amplitude_m) < 1e-10);
    assert!(rel(a.active_power_w, b.active_power_w) < 1e-10);
    // Driving and braking swap with the wave: the share is mirror-invariant.
    assert!(
        (a.braking_stress_share - b.braking_stress_share).abs() < 1e-9,
        "{} vs {}",
        a.braking_stress_share,
        b.braking_stress_share
    );

    // Torque mode at the mirrored torques: opposite speeds.
    let mut tf = fwd.point;
    tf.load = SteadyLoad::Torque {
        torque_nm: a.torque_nm,
    };
    let mut tb = bwd.point;
    tb.load = SteadyLoad::Torque {
        torque_nm: b.torque_nm,
    };
    let sf = solver.solve(&tf, Some(&fwd.unknowns)).unwrap();
    let sb = solver.solve(&tb, Some(&bwd.unknowns)).unwrap();
    assert!(
        rel(sf.report.speed_rpm, -sb.report.speed_rpm) < 1e-10,
        "{} vs {}",
        sf.report.speed_rpm,
        sb.report.speed_rpm
    );
}

/// Speed mode at 50 rpm gives a torque; torque mode at that torque, started
/// away from it, gives back 50 rpm.
#[test]
fn torque_mode_agrees_with_speed_mode() {
    let model = operation_model();
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let sp = solver.solve(&point(&model, F_HZ, SPEED_RPM), None).unwrap();
    let mut op = sp.point;
    op.load = SteadyLoad::Torque {
        torque_nm: sp.report.torque_nm,
    };
    let mut guess = sp.unknowns.clone();
    let last = guess.len() - 1;
    guess[last] *= 0.9;
    let tq = solver.solve(&op, Some(&guess)).unwrap();
    assert!(
        rel(tq.report.speed_rpm, SPEED_RPM) < 1e-9,
        "{} rpm",
        tq.report.speed_rpm
    );
    assert!(
        rel(
            tq.report.operating_amplitude_m,
            sp.report.operating_amplitude_m
        ) < 1e-9
    );
}

/// The steady state is periodic over one wavelength: the motor modelled on
/// one wavelength with harmonics 1..5 carries exactly the stationary
/// harmonics 3, 6, .., 15 of the three-wave model, and every modal quantity
/// scales with the length like the ring fraction. Full-ring outputs agree
/// to the Newton tolerance.
#[test]
fn one_wavelength_model_gives_the_same_steady_state() {
    let three = operation_model();
    let one = one_wave_model();
    let mut s3 = SteadySolver::new(&three, SteadyOptions::default()).unwrap();
    let mut s1 = SteadySolver::new(&one, SteadyOptions::default()).unwrap();
    let a = s3
        .solve(&point(&three, F_HZ, SPEED_RPM), None)
        .unwrap()
        .report;
    let b = s1
        .solve(&point(&one, F_HZ, SPEED_RPM), None)
        .unwrap()
        .report;
    for (name, x, y) in [
        ("torque", a.torque_nm, b.torque_nm),
        (
            "amplitude",
            a.operating_amplitude_m,
            b.operating_amplitude_m,
        ),
        ("current", a.current_a.amplitude_a, b.current_a.amplitude_a),
        ("input power", a.active_power_w, b.active_power_w),
        ("slip loss", a.slip_loss_w, b.slip_loss_w),
        ("normal force", a.normal_force_n, b.normal_force_n),
    ] {
        assert!(rel(x, y) < 1e-8, "{name}: {x} vs {y}");
    }
}

/// The operating point (41 kHz, 0.1 N m, reached by sweeping down from
/// 46 kHz): three zones over 14 % of the length, where the zone edges, the
/// free relaxation and the layer's viscous losses all act (the 48 kHz state
/// above is in full contact). The same checks: contact forces equal the
/// contact module's, residuals, power balance within its bound; and the
/// mirror: the state reflected `x -> -x` (sin coefficients and `c_dot`
/// negated) solves the reversed drive (phase 180 deg) at the opposite load
/// torque; Newton from it returns the opposite speed and the same amplitude
/// and input power to 1e-10.
#[test]
fn operating_point_with_contact_zones() {
    let model = operation_model();
    let options = SteadyOptions::default();
    let mut solver = SteadySolver::new(&model, options).unwrap();
    let op = usm::steady::OperatingPoint::from_scenario(&model.scenario);
    let st = solver.solve_swept_down(&op, 5e3).unwrap();
    let rep = &st.report;
    assert_eq!(rep.zones.len(), 3);
    assert!(rep.contact_fraction > 0.05 && rep.contact_fraction < 0.5);
    assert!(rep.layer_viscous_free_loss_w > 0.0);
    let (fs, fr, fc) = solver.contact_forces();

    assert_forces_and_residuals(&model, &options, &mut solver, &st, (&fs, &fr, fc));
    let (r, _) = solver.residuals(&st).unwrap();
    let frac = model.geometry.ring_fraction;
    let ns = solver.stator_coordinates().len();
    let mut bound = 0.0;
    for (k, &i) in solver.stator_coordinates().iter().enumerate() {
        bound += (st.stator_qdot_m_s[i] * r[k]).abs();
    }
    for (k, &i) in solver.rotor_coordinates().iter().enumerate() {
        bound += (st.rotor_qdot_m_s[i] * r[ns + k]).abs();
    }
    let magnitudes = rep.active_power_w.abs()
        + rep.output_power_w.abs()
        + rep.stator_damping_loss_w
        + rep.rotor_damping_loss_w
        + rep.slip_loss_w
        + rep.layer_viscous_zone_loss_w
        + rep.layer_viscous_free_loss_w;
    let tol = bound / frac + 1e-12 * magnitudes;
    assert!(
        rep.power_balance_residual_w.abs() <= tol,
        "balance {:e} W, bound {tol:e} W",
        rep.power_balance_residual_w
    );

    // Mirror: reflecting x -> -x maps the forward forcing f_A V_A + f_B V_B
    // onto the reversed one if f_B reflects to -f_B (a sin electrode);
    // if f_B reflects to itself (a cos electrode) onto its negative, i.e.
    // the reversed drive half a period later: then also shift by T/2, which
    // turns harmonic j = m n by m pi (negates the odd multiples).
    let n = model.geometry.n_waves;
    let b_on_cos = model.piezo.forcing_b[usm::model::FourierBasis::cos_index(n)] != 0.0;
    let map = |i: usize, v: f64| {
        let j = usm::model::FourierBasis::harmonic_of(i);
        let mut v = if i > 0 && i % 2 == 0 { -v } else { v };
        if b_on_cos && (j / n) % 2 == 1 {
            v = -v;
        }
        v
    };
    let mut mirrored = st.unknowns.clone();
    for (k, &i) in solver.stator_coordinates().iter().enumerate() {
        mirrored[k] = map(i, mirrored[k]);
    }
    for (k, &i) in solver.rotor_coordinates().iter().enumerate() {
        mirrored[ns + k] = map(i, mirrored[ns + k]);
    }
    let last = mirrored.len() - 1;
    mirrored[last] = -mirrored[last];
    let mut rev = op;
    rev.phase_deg = 180.0;
    rev.load = SteadyLoad::Torque {
        torque_nm: -rep.torque_nm,
    };
    let m = solver.solve(&rev, Some(&mirrored)).unwrap().report;
    assert!(
        m.newton_iterations <= 3,
        "{} iterations",
        m.newton_iterations
    );
    assert!(
        rel(m.speed_rpm, -rep.speed_rpm) < 1e-10,
        "{} vs {}",
        m.speed_rpm,
        rep.speed_rpm
    );
    assert!(rel(m.operating_amplitude_m, rep.operating_amplitude_m) < 1e-10);
    assert!(rel(m.active_power_w, rep.active_power_w) < 1e-10);
}

/// The converged state's contact forces equal a cold solve of the contact
/// module on the same fields to 1e-12 of the normal resultant, and every
/// residual is below 1e-10 of its scale.
fn assert_forces_and_residuals(
    model: &Model,
    options: &SteadyOptions,
    solver: &mut SteadySolver,
    st: &SteadyState,
    (fs, fr, fc): (&[f64], &[f64], f64),
) {
    let mut contact = ContactSolver::new(
        contact_parameters(model),
        options.contact,
        model
            .stator_basis
            .harmonics
            .max(model.rotor_basis.harmonics),
    )
    .unwrap();
    let mut sol = contact.new_solution();
    let inputs = ContactInputs {
        stator_basis: &model.stator_basis,
        rotor_basis: &model.rotor_basis,
        stator_q_m: &st.stator_q_m,
        stator_qdot_m_s: &st.stator_qdot_m_s,
        rotor_q_m: &st.rotor_q_m,
        rotor_qdot_m_s: &st.rotor_qdot_m_s,
        rotor_speed_m_s: st.rotor_speed_m_s,
        wave_speed_m_s: st.wave_speed_m_s,
        precompression_m: solver.precompression_m(),
    };
    contact.solve_cold(&inputs, &mut sol).unwrap();
    let scale = sol.normal_resultant();
    for (a, b) in fs.iter().zip(sol.stator_forces()) {
        assert!((a - b).abs() <= 1e-12 * scale, "stator {a} vs {b}");
    }
    for (a, b) in fr.iter().zip(sol.rotor_forces()) {
        assert!((a - b).abs() <= 1e-12 * scale, "rotor {a} vs {b}");
    }
    assert!((fc - sol.rotor_rigid_force()).abs() <= 1e-12 * scale);

    let (r, s) = solver.residuals(st).unwrap();
    for (i, (r, s)) in r.iter().zip(&s).enumerate() {
        assert!(
            r.abs() <= 1e-10 * s,
            "equation {i}: residual {r:e} of scale {s:e}"
        );
    }
}

/// The braking share's exact limits. At 48 kHz the wave is small
/// (0.16 um, full contact) and its surface points move at about 10 rpm: a
/// rotor dragged forward at 150 rpm slips one way everywhere, so every
/// shear stress on it brakes (share 1); driven backwards at 50 rpm, every
/// stress drives it (share 0).
#[test]
fn braking_share_is_one_when_dragged_past_every_surface_point_and_zero_when_reversed() {
    let model = operation_model();
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let mut share = |rpm: f64| {
        let st = solver.solve(&point(&model, F_HZ, rpm), None).unwrap();
        // The crest's horizontal speed Omega k e w, as a rotor speed.
        let crest_rpm = 2.0
            * std::f64::consts::PI
            * F_HZ
            * model.geometry.operating_wave_number()
            * model.stator.contact_offset_m
            * st.report.operating_amplitude_m
            * 60.0
            / (2.0 * std::f64::consts::PI * model.geometry.contact_radius_m);
        (st.report.braking_stress_share, crest_rpm)
    };
    let (dragged, crest_a) = share(150.0);
    let (reversed, crest_b) = share(-50.0);
    println!(
        "braking share: {dragged} at 150 rpm (crest {crest_a:.1} rpm), {reversed} at -50 rpm (crest {crest_b:.1} rpm)"
    );
    assert!(
        crest_a < 0.5 * 150.0 && crest_b < 0.5 * 50.0,
        "{crest_a} {crest_b}"
    );
    assert!(dragged > 1.0 - 1e-12, "{dragged}");
    assert!(reversed < 1e-12, "{reversed}");
}
