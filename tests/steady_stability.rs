//! Linear stability of steady states (`usm::steady::stability`): the Floquet
//! multipliers of the transient's material-point motor about them.
//!
//! * Rotor lifted 100 um off the stator: the motor is linear, so the map is
//!   exactly the fixed-step Dormand-Prince propagator of the free modes.
//!   Each harmonic `j` of either body with modal mass `m`, damping `d`,
//!   stiffness `k` (diagonal on the uniform ring) has `lambda = -a +- i w_d`,
//!   `a = d / 2m`; DOPRI5 turns `e^{lambda h}` into its stability
//!   polynomial `R(lambda h) = sum_{k<=5} z^k/k! + z^6/600`, and the wave
//!   frame turns harmonic `j` by `-+ j Omega T / n`: the multipliers are
//!   `R(lambda h)^s e^{-+ i j Omega T / n}` to rounding (1e-9), and the
//!   free layer points relax with `R(-h/theta)^s`.
//! * The operating point of `usr60-operation-400v` (41 kHz, 0.1 N m): the motion
//!   along the orbit has multiplier 1 to the integration error (which falls
//!   with the steps), and the growing mode is the parametric pair of
//!   docs/instabilities.md (stator 2 with rotor 1 or stator 1: `j_a + j_b = n`,
//!   lab frequencies adding up to the drive's).
//! * The same motor on one wavelength (no harmonic below the operating
//!   one) is stable, as its transient, which settles, shows.

use crate::steady_common;

use nalgebra::Complex;
use steady_common::*;
use usm::model::FourierBasis;
use usm::steady::stability::{analyze, StabilityOptions};
use usm::steady::{SteadyLoad, SteadyOptions, SteadySolver};

fn dopri5_polynomial(z: Complex<f64>) -> Complex<f64> {
    let mut sum = Complex::new(1.0, 0.0);
    let mut term = Complex::new(1.0, 0.0);
    for k in 1..=5 {
        term = term * z / k as f64;
        sum += term;
    }
    sum + z.powi(6) / 600.0
}

#[test]
fn lifted_rotor_multipliers_are_the_free_modes() {
    let model = operation_model();
    let options = SteadyOptions {
        lifted_rotor: true,
        ..SteadyOptions::default()
    };
    let mut solver = SteadySolver::new(&model, options).unwrap();
    let op = point(&model, 41e3, 100.0);
    let mut st = solver.solve(&op, None).unwrap();
    // Lift the rotor clear of the stator's 3.5 um wave.
    st.rotor_q_m[0] += 100e-6;
    // The lifted motor is linear: central differences are exact for any
    // step, and a large one keeps the rounding of the 100 um offset
    // (eps_mach 1e-4 / (1e-3 * 3.5e-6) ~ 1e-11) below the 1e-9 asserted.
    let so = StabilityOptions {
        settle_shifts: Some(0),
        relative_perturbation: 1e-3,
        scheme: usm::integrate::Method::Dopri5,
        ..Default::default()
    };
    let rep = analyze(&model, &st, &so).unwrap();
    let t = rep.map_time_s;
    let steps = rep.steps_per_map as f64;
    let h = t / steps;
    let omega = 2.0 * std::f64::consts::PI * 41e3;
    let n = model.geometry.n_waves as f64;
    let mus: Vec<Complex<f64>> = rep
        .multipliers
        .iter()
        .map(|&(re, im)| Complex::new(re, im))
        .collect();
    let nearest = |target: Complex<f64>| {
        mus.iter()
            .map(|m| (m - target).norm())
            .fold(f64::INFINITY, f64::min)
    };
    let mut checked = 0;
    for (body, mats) in [
        ("stator", &model.stator_matrices),
        ("rotor", &model.rotor_matrices),
    ] {
        for j in 0..=6usize {
            let i = if j == 0 {
                0
            } else {
                FourierBasis::cos_index(j)
            };
            let (m, d, k) = (
                mats.mass[(i, i)],
                mats.damping[(i, i)],
                mats.stiffness[(i, i)],
            );
            let a = d / (2.0 * m);
            let wd2 = k / m - a * a;
            let lambdas = if wd2 > 0.0 {
                vec![Complex::new(-a, wd2.sqrt()), Complex::new(-a, -wd2.sqrt())]
            } else {
                vec![
                    Complex::new(-a + (-wd2).sqrt(), 0.0),
                    Complex::new(-a - (-wd2).sqrt(), 0.0),
                ]
            };
            let turns: Vec<f64> = if j == 0 {
                vec![0.0]
            } else {
                let phi = j as f64 * omega * t / n;
                vec![phi, -phi]
            };
            for lambda in &lambdas {
                for turn in &turns {
                    let target =
                        dopri5_polynomial(lambda * h).powf(steps) * Complex::new(0.0, *turn).exp();
                    let err = nearest(target);
                    assert!(
                        err < 1e-9,
                        "{body} harmonic {j}: multiplier {target} not found (nearest {err:.2e})"
                    );
                    // And the exact flow, to DOPRI5's truncation: per step
                    // e^z - R(z) = z^6 (1/720 - 1/600) + O(z^7) = -z^6/3600.
                    let exact = (lambda * t).exp() * Complex::new(0.0, *turn).exp();
                    let bound = 2.0 * steps * (lambda * h).norm().powi(6) / 3600.0 + 1e-12;
                    assert!(
                        (exact - target).norm() < bound,
                        "{body} harmonic {j}: DOPRI5 propagator off the exact flow"
                    );
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 2 * (2 + 6 * 4));
    // The free layer points: all of them, each decaying by R(-h/theta)^s.
    let theta = model.layer.relaxation_time_s;
    let point_modulus = dopri5_polynomial(Complex::new(-h / theta, 0.0))
        .powf(steps)
        .norm();
    assert_eq!(rep.free_points, rep.layer_points);
    assert!((rep.free_point_multiplier - point_modulus).abs() < 1e-9);
    assert_eq!(mus.len(), rep.state_dimension);
    // Everything decays but the rigid rotor's two neutral coordinates.
    assert!(
        rep.stable,
        "largest growth {}",
        rep.largest_growth_rate_per_s
    );
}

fn operating_state(model: &usm::model::Model) -> usm::steady::SteadyState {
    let mut solver = SteadySolver::new(model, SteadyOptions::default()).unwrap();
    let mut op = usm::steady::OperatingPoint::from_scenario(&model.scenario);
    op.load = SteadyLoad::Torque { torque_nm: 0.1 };
    solver.solve_swept_down(&op, 5e3).unwrap()
}

#[test]
fn operating_point_has_a_neutral_orbit_mode_and_the_parametric_pair() {
    let model = operation_model();
    let st = operating_state(&model);
    let coarse = analyze(&model, &st, &StabilityOptions::default()).unwrap();
    let fine = analyze(
        &model,
        &st,
        &StabilityOptions {
            steps_per_shift: 16,
            ..Default::default()
        },
    )
    .unwrap();
    // The motion along the orbit: multiplier 1 up to the integration
    // error, which falls with the step. Its sign changes between 8 and 16
    // steps (measured at Q = 272: -2.84e-7, +4.1e-8, -4e-9 at 8, 16, 32), so
    // one halving is no order estimate; over two halvings the observed order
    // is 3.1, and at least 2.5 (a factor 32) is required.
    let finest = analyze(
        &model,
        &st,
        &StabilityOptions {
            steps_per_shift: 32,
            ..Default::default()
        },
    )
    .unwrap();
    let e8 = (coarse.neutral_multiplier - 1.0).abs();
    let e16 = (fine.neutral_multiplier - 1.0).abs();
    let e32 = (finest.neutral_multiplier - 1.0).abs();
    assert!(coarse.neutral_alignment > 0.99 && fine.neutral_alignment > 0.99);
    assert!(
        e16 < e8 && e32 < e8 / 32.0,
        "neutral multiplier error {e8:.2e} -> {e16:.2e} -> {e32:.2e}"
    );
    // Its equivalent rate is far below the leading growth rate.
    assert!(e16.ln_1p().abs() / fine.map_time_s < 1e-3 * fine.largest_growth_rate_per_s);
    // The leading rate has converged in the step to the coarse one's
    // difference (observed order >= 3 makes the fine one's error below it).
    let g8 = coarse.largest_growth_rate_per_s;
    let g16 = fine.largest_growth_rate_per_s;
    assert!((g8 - g16).abs() < 1e-3 * g16, "growth {g8} vs {g16}");

    // The leading mode: the three-wave pair (j_a + j_b = n), growing.
    let m = &fine.modes[0];
    assert!(fine.reliable && !fine.stable && m.growth_rate_per_s > 0.0);
    let n = model.geometry.n_waves;
    let (js, jr) = (m.stator_part.harmonic, m.rotor_part.harmonic);
    assert!(
        js + jr == n && js > 0 && jr > 0,
        "pair harmonics stator {js}, rotor {jr}"
    );
    let sum = m.stator_part.lab_frequency_hz + m.rotor_part.lab_frequency_hz;
    assert!(
        rel(sum, st.point.frequency_hz) < 1e-9,
        "pair frequencies add to {sum}"
    );
    println!(
        "growth {g16:.1} 1/s; stator {js} at {:.1} Hz, rotor {jr} at {:.1} Hz; neutral {:.3e}",
        m.stator_part.lab_frequency_hz, m.rotor_part.lab_frequency_hz, e16
    );
}

#[test]
fn one_wavelength_operating_point_is_stable() {
    let model = one_wave_model();
    let st = operating_state(&model);
    let rep = analyze(&model, &st, &StabilityOptions::default()).unwrap();
    assert!(
        rep.reliable && rep.stable,
        "largest growth {} 1/s: {:?}",
        rep.largest_growth_rate_per_s,
        rep.modes[0]
    );
    assert!(rep.neutral_alignment > 0.99);
    assert!((rep.neutral_multiplier - 1.0).abs() < 1e-5);
}

/// Under a prescribed speed the rotor's angle is a second neutral: the
/// bodies are uniform, so shifting the rotor moves nothing, and its
/// multiplier is 1 to round-off, as the orbit's own is to the integration
/// error (both within `NEUTRAL_TIE`). Their eigenvectors span a plane that
/// holds the orbit's tangent, so neither need be parallel to it: the one
/// better aligned is the neutral, the other is reported neither as the
/// neutral nor as a mode, and the verdict is the one-wavelength state's
/// under its torque load: stable.
#[test]
fn under_a_prescribed_speed_the_rotor_angle_is_a_second_neutral() {
    use usm::steady::stability::NEUTRAL_TIE;
    let model = one_wave_model();
    let loaded = operating_state(&model);
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let mut op = loaded.point;
    op.load = SteadyLoad::Speed {
        speed_rpm: loaded.report.speed_rpm,
    };
    let st = solver.solve(&op, Some(&loaded.unknowns)).unwrap();
    assert!(
        rel(st.report.torque_nm, 0.1) < 1e-6,
        "{}",
        st.report.torque_nm
    );
    let rep = analyze(&model, &st, &StabilityOptions::default()).unwrap();
    let near_one: Vec<_> = rep
        .multipliers
        .iter()
        .filter(|(re, im)| (re - 1.0).hypot(*im) < NEUTRAL_TIE)
        .collect();
    assert_eq!(near_one.len(), 2, "{near_one:?}");
    let tied: Vec<_> = rep
        .neutral_candidates
        .iter()
        .filter(|c| (c.multiplier - 1.0).abs() < NEUTRAL_TIE)
        .collect();
    assert_eq!(tied.len(), 2, "{:?}", rep.neutral_candidates);
    let best = tied.iter().map(|c| c.alignment).fold(0.0, f64::max);
    assert_eq!(rep.neutral_alignment, best, "{:?}", rep.neutral_candidates);
    assert!((rep.neutral_multiplier - 1.0).abs() < NEUTRAL_TIE);
    assert!(
        rep.modes
            .iter()
            .all(|m| (m.multiplier_re - 1.0).hypot(m.multiplier_im) >= NEUTRAL_TIE),
        "{:?}",
        rep.modes.first()
    );
    assert!(
        rep.reliable && rep.stable,
        "largest growth {} 1/s",
        rep.largest_growth_rate_per_s
    );
}

/// `SteadyState::scenario` starts the transient exactly on the steady
/// state: its initial state vector is the state's coordinates, velocities
/// and rotor speed, bit for bit, the drive at phase 0 and without schedule.
#[test]
fn steady_scenario_starts_the_transient_on_the_state() {
    let model = one_wave_model();
    let st = operating_state(&model);
    let sc = st.scenario(&model.scenario);
    assert!(sc.schedule.is_empty());
    assert_eq!(sc.excitation.frequency_hz, st.point.frequency_hz);
    let started = usm::model::Model::build(&sc).unwrap();
    let (excitation, load) = usm::sim::system::drive_from_scenario(&sc);
    let mut system = usm::sim::MotorSystem::new(&started, excitation, load, 64).unwrap();
    let y = system.initial_state();
    let l = system.layout;
    assert_eq!(&y[l.qs()], &st.stator_q_m[..]);
    assert_eq!(&y[l.vs()], &st.stator_qdot_m_s[..]);
    assert_eq!(&y[l.qr()], &st.rotor_q_m[..]);
    assert_eq!(&y[l.vr()], &st.rotor_qdot_m_s[..]);
    assert!(rel(y[l.cd()], st.rotor_speed_m_s) < 1e-15);
    // Written and read back as TOML, the same.
    let back =
        usm::scenario::Scenario::from_toml_str(&toml::to_string(&sc).unwrap(), "steady").unwrap();
    assert_eq!(back.initial, sc.initial);
}
