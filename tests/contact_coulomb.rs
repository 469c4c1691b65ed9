//! Coulomb friction with stick and slip on a pure travelling wave.
use crate::contact_common;
use contact_common::*;
use usm::contact::SubzoneKind;
use usm::friction::FrictionLaw;

const AMP: f64 = 1.5e-6;
const W0: f64 = 1.0e-6;

fn laws() -> [FrictionLaw; 2] {
    [
        FrictionLaw::coulomb(0.2),
        FrictionLaw::Coulomb {
            mu_static: 0.26,
            mu_kinetic: 0.2,
        },
    ]
}

fn solve_at(law: FrictionLaw, theta: f64, vw: f64, c: f64) -> usm::contact::ContactSolution {
    solve_at_offset(law, theta, vw, c, W0)
}

fn solve_at_offset(
    law: FrictionLaw,
    theta: f64,
    vw: f64,
    c: f64,
    w0: f64,
) -> usm::contact::ContactSolution {
    let b = basis(HARMONICS);
    let mut s = solver(law, theta, HARMONICS);
    let mut sol = s.new_solution();
    let (qs, qsd) = wave(&b, AMP, 0.1, vw);
    let (qr, qrd) = rigid_rotor(&b, w0);
    let inp = inputs(&b, &b, &qs, &qsd, &qr, &qrd, c, vw, 0.0);
    s.solve(&inp, &mut sol).unwrap();
    sol
}

/// Rigid-rotor speed bound of seed eq. (3.55): a v_w max|w_s''| = a k^2 A |v_w|.
fn speed_limit() -> f64 {
    params(FrictionLaw::coulomb(0.2), 0.0).stator_surface_offset_m
        * km()
        * km()
        * AMP
        * wave_speed()
}

#[test]
fn rotor_at_the_rigid_speed_limit_is_braked() {
    for law in laws() {
        for theta in [0.0, 4e-7] {
            for &vw in &[wave_speed(), -wave_speed()] {
                let drive = -vw.signum();
                let sol = solve_at(law, theta, vw, drive * speed_limit());
                let t = sol.tangential_resultant();
                assert!(
                    drive * t <= 1e-12 * sol.normal_resultant(),
                    "{law:?} theta {theta}: T {t}"
                );
                assert!(drive * sol.rotor_rigid_force() <= 1e-9 * sol.normal_resultant());
                // And slightly faster than the limit it brakes clearly.
                let sol = solve_at(law, theta, vw, 1.1 * drive * speed_limit());
                assert!(drive * sol.tangential_resultant() < 0.0);
            }
        }
    }
}

#[test]
fn stall_force_never_exceeds_mu_n() {
    for law in laws() {
        let mu_k = match law {
            FrictionLaw::Coulomb { mu_kinetic, .. } => mu_kinetic,
            _ => unreachable!(),
        };
        for theta in [0.0, 4e-7] {
            for &vw in &[wave_speed(), -wave_speed()] {
                let sol = solve_at(law, theta, vw, 0.0);
                let t = sol.tangential_resultant();
                let n = sol.normal_resultant();
                // |tau| <= mu_s p pointwise; at stall the slip subzones carry mu_k p.
                let mu_s = match law {
                    FrictionLaw::Coulomb { mu_static, .. } => mu_static,
                    _ => unreachable!(),
                };
                assert!(
                    t.abs() <= mu_s * n * (1.0 + 1e-12),
                    "{law:?} theta {theta}: |T| {} > mu N {}",
                    t.abs(),
                    mu_s * n
                );
                assert!(-vw.signum() * t > 0.0, "stall force drives");
                for i in 0..300 {
                    let st = sol.stresses_at(length() * (i as f64 + 0.5) / 300.0);
                    assert!(
                        st.shear_stress_pa.abs() <= mu_s * st.pressure_pa * (1.0 + 1e-12) + 1e-9
                    );
                    if matches!(
                        st.state,
                        usm::contact::LayerState::SlipPositive
                            | usm::contact::LayerState::SlipNegative
                    ) {
                        assert!(
                            (st.shear_stress_pa.abs() - mu_k * st.pressure_pa).abs()
                                <= 1e-12 * mu_k * st.pressure_pa + 1e-9
                        );
                        assert!(st.slip_speed_m_s * st.shear_stress_pa >= 0.0);
                    }
                }
            }
        }
    }
}

#[test]
fn driving_force_decreases_with_rotor_speed() {
    // Equal coefficients (the default law): with mu_s > mu_k the growing stick
    // share can raise the force at low speed (static friction > kinetic).
    for law in [FrictionLaw::coulomb(0.2)] {
        for (&vw, w0) in [wave_speed(), -wave_speed()].iter().zip([W0, 0.0]) {
            let drive = -vw.signum();
            let mut prev = f64::INFINITY;
            let mut first = 0.0;
            let mut saw_stick = false;
            let mut saw_mixed = false;
            for i in 0..20 {
                let v = speed_limit() * i as f64 / 19.0;
                let sol = solve_at_offset(law, 0.0, vw, drive * v, w0);
                let f = drive * sol.tangential_resultant();
                // Non-increasing (flat while the whole zone slips forward).
                assert!(
                    f <= prev + 1e-12 * prev.abs(),
                    "{law:?}: driving force grows at speed {v}: {f} > {prev}"
                );
                if i == 0 {
                    first = f;
                } else if i > 4 {
                    assert!(
                        f < prev,
                        "{law:?}: driving force not decreasing at speed {v}"
                    );
                }
                prev = f;
                let kinds: Vec<SubzoneKind> = sol
                    .subzones_of(&sol.zones()[0])
                    .iter()
                    .map(|s| s.kind)
                    .collect();
                saw_stick |= kinds.contains(&SubzoneKind::Stick);
                saw_mixed |= kinds.len() >= 3;
                // Power balance: rotor power + losses = power from the stator.
                let sm = sol.summary();
                let losses = sm.slip_loss_w + sm.viscous_loss_zone_w + sm.viscous_loss_free_w;
                assert!((sm.mechanical_power_w + losses).abs() <= 1e-11 * losses.abs().max(1e-30));
                assert!(sm.slip_loss_w >= 0.0);
            }
            assert!(saw_stick);
            assert!(saw_mixed || w0 > 0.0);
            assert!(prev < 0.0 && first > 0.0);
        }
    }
}
