//! Viscous layer (theta > 0): zone shift, pressure law at sampled points,
//! downstream relaxation of the free layer.
use crate::contact_common;
use contact_common::*;
use usm::contact::LayerState;
use usm::friction::FrictionLaw;
use usm::model::basis::FourierBasis;

const AMP: f64 = 1.5e-6;
const W0: f64 = 1.1e-6;

fn signed_offset(x: f64, crest: f64) -> f64 {
    (x - crest + 0.5 * length()).rem_euclid(length()) - 0.5 * length()
}

#[test]
fn zones_shift_towards_entry_and_pressure_follows_kelvin_voigt() {
    let b = basis(HARMONICS);
    let mut worst = 0.0f64;
    for law in [
        FrictionLaw::coulomb(0.2),
        FrictionLaw::Slip { mu: 0.2 },
        FrictionLaw::Smoothed {
            mu0: 0.2,
            a: 0.0,
            alpha: 1e3,
        },
    ] {
        for &vw in &[wave_speed(), -wave_speed()] {
            let c = -0.1 * vw.signum();
            let (qs, qsd) = wave(&b, AMP, 0.0, vw);
            let (qr, qrd) = rigid_rotor(&b, W0);
            let inp = inputs(&b, &b, &qs, &qsd, &qr, &qrd, c, vw, 0.0);
            let elastic_law = if matches!(law, FrictionLaw::Smoothed { .. }) {
                FrictionLaw::coulomb(0.2)
            } else {
                law
            };
            let mut se = solver(elastic_law, 0.0, HARMONICS);
            let mut sol_e = se.new_solution();
            se.solve(&inp, &mut sol_e).unwrap();
            let theta = 4e-7;
            let mut sv = solver(law, theta, HARMONICS);
            let mut sol_v = sv.new_solution();
            sv.solve(&inp, &mut sol_v).unwrap();
            assert_eq!(sol_v.zones().len(), WAVES);
            let dir = sol_v.downstream_direction();
            for zv in sol_v.zones() {
                let crest = ((zv.entry_x_m + 0.5 * dir * zv.length_m) / LAMBDA).round() * LAMBDA;
                let ze = sol_e
                    .zones()
                    .iter()
                    .find(|z| signed_offset(z.entry_x_m, crest).abs() < 0.25 * LAMBDA)
                    .unwrap();
                let mid = |z: &usm::contact::ContactZone| {
                    signed_offset(z.entry_x_m, crest) + 0.5 * dir * z.length_m
                };
                // The viscous zone moves upstream (towards its entry side) ...
                let shift = dir * (mid(zv) - mid(ze));
                assert!(shift < -1e-5, "shift {shift}");
                // ... because the exit comes earlier; the entry stays where the
                // relaxed free face meets the stator (eps ~ 0).
                let exit_shift =
                    dir * (signed_offset(zv.exit_x_m, crest) - signed_offset(ze.exit_x_m, crest));
                let entry_shift =
                    dir * (signed_offset(zv.entry_x_m, crest) - signed_offset(ze.entry_x_m, crest));
                assert!(exit_shift < -2e-5, "exit shift {exit_shift}");
                assert!(entry_shift.abs() < 1e-15, "entry shift {entry_shift}");
                assert!(zv.exit_compression_m > 0.0);
            }
            // p = k_N (eps + theta R_N) at sampled points, from the fields directly.
            let p = params(law, theta);
            let pmax = p.normal_stiffness_n_m3 * (AMP - W0) * 2.0;
            let mut checked = 0;
            for i in 0..600 {
                let x = length() * (i as f64 + 0.5) / 600.0;
                let st = sol_v.stresses_at(x);
                if st.state == LayerState::Free {
                    assert_eq!(st.pressure_pa, 0.0);
                    continue;
                }
                let (eps, rate) = eps_and_rate(&b, &qs, &qsd, W0, c, x);
                let expected = p.normal_stiffness_n_m3 * (eps + theta * rate);
                worst = worst.max((st.pressure_pa - expected).abs() / pmax);
                assert!(
                    (st.pressure_pa - expected).abs() < 1e-12 * pmax,
                    "x {x}: {} vs {expected}",
                    st.pressure_pa
                );
                assert!(st.pressure_pa >= -1e-12 * pmax);
                assert!((st.compression_m - eps).abs() < 1e-12 * AMP);
                checked += 1;
            }
            assert!(checked > 50);
        }
    }
    eprintln!("viscous: worst pressure error relative to p_max {worst:.2e}");
}

fn eps_and_rate(b: &FourierBasis, qs: &[f64], qsd: &[f64], w0: f64, c: f64, x: f64) -> (f64, f64) {
    let w = b.eval(qs, x);
    let wd = b.eval(qsd, x);
    (w.value - w0, wd.value + c * w.d1)
}

#[test]
fn free_layer_relaxes_monotonically_downstream() {
    let b = basis(HARMONICS);
    let vw = wave_speed();
    // A long relaxation time makes the free decay visible across the gaps.
    for theta in [4e-7, 2e-5] {
        for law in [FrictionLaw::coulomb(0.2), FrictionLaw::Slip { mu: 0.2 }] {
            let (qs, qsd) = wave(&b, AMP, 0.0, vw);
            let (qr, qrd) = rigid_rotor(&b, W0);
            let inp = inputs(&b, &b, &qs, &qsd, &qr, &qrd, -0.1, vw, 0.0);
            let mut s = solver(law, theta, HARMONICS);
            let mut sol = s.new_solution();
            s.solve(&inp, &mut sol).unwrap();
            let dir = sol.downstream_direction();
            let ell = theta * (vw + 0.1);
            for (i, r) in sol.free_regions().iter().enumerate() {
                assert!(r.start_compression_m > 0.0);
                let mut prev_c = f64::INFINITY;
                let mut prev_u = f64::INFINITY;
                for j in 1..60 {
                    let d = r.length_m * j as f64 / 60.0;
                    let st = sol.stresses_at(r.start_x_m + dir * d);
                    assert_eq!(st.state, LayerState::Free);
                    assert!(st.compression_m > 0.0 || theta < 1e-6);
                    assert!(st.compression_m <= prev_c, "compression grows downstream");
                    assert!(
                        st.shear_displacement_m.abs() <= prev_u,
                        "shear grows downstream"
                    );
                    let dec = (-d / ell).exp();
                    assert!(
                        (st.compression_m - r.start_compression_m * dec).abs()
                            <= 1e-14 * r.start_compression_m
                    );
                    assert!(
                        (st.shear_displacement_m - r.start_shear_m * dec).abs()
                            <= 1e-14 * r.start_shear_m.abs() + 1e-300
                    );
                    prev_c = st.compression_m;
                    prev_u = st.shear_displacement_m.abs();
                }
                // Periodic layer state: what leaves a zone arrives (relaxed) at the next.
                let next = &sol.zones()[(i + 1) % sol.zones().len()];
                let dec = (-r.length_m / ell).exp();
                assert!(
                    (next.entry_compression_m - r.start_compression_m * dec).abs()
                        <= 1e-13 * r.start_compression_m
                );
                assert!(
                    (next.entry_shear_m - r.start_shear_m * dec).abs()
                        <= 1e-13 * r.start_shear_m.abs() + 1e-300
                );
                assert_eq!(r.start_compression_m, sol.zones()[i].exit_compression_m);
            }
            if theta > 1e-6 {
                // Non-negligible memory: entry compression > 0 and entry shear != 0.
                assert!(
                    sol.zones()[0].entry_compression_m > 1e-3 * sol.zones()[0].exit_compression_m
                );
                assert!(sol.summary().passes >= 2);
            }
        }
    }
}
