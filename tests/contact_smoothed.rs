//! Smoothed friction law: the collocation with defect control converges to
//! a tight-tolerance reference, and the law's stresses satisfy the layer
//! equation tau = p mu(g) at sampled points.
use crate::contact_common;
use contact_common::*;
use usm::contact::{ContactOptions, ContactSolver, LayerState};
use usm::friction::{smoothed_coefficient, FrictionLaw};

#[test]
fn smoothed_law_converges_to_tight_reference() {
    let b = basis(HARMONICS);
    let vw = wave_speed();
    let mut worst = 0.0f64;
    for (mu0, a, alpha) in [(0.2, 0.0, 1e2), (0.2, 0.0, 1e3), (0.18, 0.05, 1e4)] {
        let law = FrictionLaw::Smoothed { mu0, a, alpha };
        for &c in &[-0.1, -0.25, -0.36] {
            let (qs, qsd) = wave(&b, 1.5e-6, 0.0, vw);
            let (qr, qrd) = rigid_rotor(&b, 1.0e-6);
            let inp = inputs(&b, &b, &qs, &qsd, &qr, &qrd, c, vw, 0.0);
            let tight = ContactOptions {
                collocation_tolerance: 1e-12,
                collocation_quadrature_tolerance: 1e-16,
                collocation_stages: 12,
                ..ContactOptions::default()
            };
            let mut s_ref = ContactSolver::new(params(law, 4e-7), tight, HARMONICS).unwrap();
            let mut s_def =
                ContactSolver::new(params(law, 4e-7), ContactOptions::default(), HARMONICS)
                    .unwrap();
            let mut r = s_ref.new_solution();
            let mut d = s_def.new_solution();
            s_ref.solve(&inp, &mut r).unwrap();
            s_def.solve(&inp, &mut d).unwrap();
            let et = rel(d.tangential_resultant(), r.tangential_resultant());
            let en = rel(d.normal_resultant(), r.normal_resultant());
            let ef = rel(d.rotor_rigid_force(), r.rotor_rigid_force());
            let es = rel(d.summary().slip_loss_w, r.summary().slip_loss_w);
            worst = worst.max(et).max(en).max(ef).max(es);
            assert!(
                et < 1e-8 && en < 1e-12 && ef < 1e-8 && es < 1e-8,
                "{law:?} c {c}: T {et:e} N {en:e} F {ef:e} slip {es:e}"
            );
            // Stresses at points: tau = p mu(g) opposes the slip, |tau| < mu_max p.
            let mut smooth_points = 0;
            for i in 0..200 {
                let st = d.stresses_at(length() * (i as f64 + 0.5) / 200.0);
                if st.state == LayerState::Smooth {
                    let (mu, _) = smoothed_coefficient(mu0, a, alpha, st.slip_speed_m_s);
                    assert!(
                        (st.shear_stress_pa - st.pressure_pa * mu).abs()
                            <= 1e-12 * st.pressure_pa.abs() + 1e-6
                    );
                    assert!(st.shear_stress_pa * st.slip_speed_m_s >= 0.0);
                    assert!(
                        st.shear_stress_pa.abs()
                            <= (mu0 + a * st.slip_speed_m_s.powi(2)) * st.pressure_pa + 1e-6
                    );
                    smooth_points += 1;
                }
            }
            assert!(smooth_points > 10);
        }
    }
    eprintln!("smoothed law: worst relative deviation from the tight reference {worst:.2e}");
}
