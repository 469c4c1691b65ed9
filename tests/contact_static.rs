//! Full contact under a static preload: uniform pressure, no shear.
use crate::contact_common;
use contact_common::*;
use usm::contact::{indicators, LayerState, SubzoneKind};
use usm::friction::FrictionLaw;

#[test]
fn static_preload_gives_uniform_pressure_and_one_full_zone() {
    let b = basis(HARMONICS);
    let delta0 = 0.7e-6;
    let laws = [
        FrictionLaw::coulomb(0.2),
        FrictionLaw::Coulomb {
            mu_static: 0.3,
            mu_kinetic: 0.2,
        },
        FrictionLaw::Slip { mu: 0.2 },
        FrictionLaw::Smoothed {
            mu0: 0.2,
            a: 0.0,
            alpha: 1e3,
        },
    ];
    for law in laws {
        for theta in [0.0, 4e-7] {
            if theta == 0.0 && matches!(law, FrictionLaw::Smoothed { .. }) {
                continue;
            }
            let mut s = solver(law, theta, HARMONICS);
            let mut sol = s.new_solution();
            let zero = vec![0.0; b.dim()];
            let inp = inputs(
                &b,
                &b,
                &zero,
                &zero,
                &zero,
                &zero,
                0.0,
                wave_speed(),
                delta0,
            );
            s.solve(&inp, &mut sol)
                .unwrap_or_else(|e| panic!("{law:?} theta {theta}: {e}"));
            let p = params(law, theta);
            let p_expected = p.normal_stiffness_n_m3 * delta0;
            let n_expected = p.strip_width_m * length() * p_expected;
            assert!(sol.is_full_contact(), "{law:?}");
            assert_eq!(sol.zones().len(), 1);
            assert!(rel(sol.zones()[0].length_m, length()) < 1e-15);
            assert!(
                rel(sol.normal_resultant(), n_expected) < 1e-13,
                "N {} vs {}",
                sol.normal_resultant(),
                n_expected
            );
            assert!(sol.tangential_resultant().abs() < 1e-12 * n_expected);
            assert!(sol.summary().contact_fraction == 1.0);
            // Generalized forces: only the constant modes are loaded.
            assert!(rel(sol.stator_forces()[0], -n_expected) < 1e-13);
            assert!(rel(sol.rotor_forces()[0], n_expected) < 1e-13);
            for i in 1..b.dim() {
                assert!(sol.stator_forces()[i].abs() < 1e-12 * n_expected);
                assert!(sol.rotor_forces()[i].abs() < 1e-12 * n_expected);
            }
            for i in 0..40 {
                let x = length() * (i as f64 + 0.37) / 40.0;
                let st = sol.stresses_at(x);
                assert!(rel(st.pressure_pa, p_expected) < 1e-13);
                assert!(st.shear_stress_pa.abs() < 1e-12 * p_expected);
                assert!(st.shear_displacement_m.abs() < 1e-20);
                assert_ne!(st.state, LayerState::Free);
            }
            let kinds: Vec<SubzoneKind> = sol.subzones().iter().map(|z| z.kind).collect();
            if let FrictionLaw::Coulomb { .. } = law {
                assert_eq!(kinds, vec![SubzoneKind::Stick]);
                assert_eq!(sol.summary().stick_fraction, 1.0);
            }
            let losses = sol.summary().slip_loss_w
                + sol.summary().viscous_loss_zone_w
                + sol.summary().viscous_loss_free_w;
            assert!(losses.abs() < 1e-20);
            let mut ind = [0.0; 64];
            let n = indicators(&sol, &mut ind);
            assert!(n >= 2);
            assert!(ind[..n].iter().all(|v| *v > 0.0), "{:?}", &ind[..n]);
            // Full-contact indicator: the minimum pressure.
            assert!(rel(ind[0], p_expected) < 1e-12);
        }
    }
}
