//! Mirror symmetry: reversing the wave (v_w -> -v_w), mirroring the fields
//! (x -> -x) and reversing the rotor speed mirrors the zones and reverses
//! the tangential force.
use crate::contact_common;
use contact_common::*;
use usm::contact::{travelling_rate, ContactSolution, SubzoneKind};
use usm::friction::FrictionLaw;
use usm::model::basis::FourierBasis;

/// Coefficients of `w(-x)`: cosines stay, sines flip.
fn mirror(b: &FourierBasis, q: &[f64]) -> Vec<f64> {
    let mut m = q.to_vec();
    for j in 1..=b.harmonics {
        m[2 * j] = -m[2 * j];
    }
    m
}

fn wrap_dist(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(length());
    d.min(length() - d)
}

fn flip(k: SubzoneKind) -> SubzoneKind {
    match k {
        SubzoneKind::SlipPositive => SubzoneKind::SlipNegative,
        SubzoneKind::SlipNegative => SubzoneKind::SlipPositive,
        other => other,
    }
}

#[test]
fn mirrored_problem_has_mirrored_solution() {
    let sb = basis(HARMONICS);
    let rb = basis(6);
    let laws = [
        (FrictionLaw::coulomb(0.2), 0.0),
        (FrictionLaw::coulomb(0.2), 4e-7),
        (
            FrictionLaw::Coulomb {
                mu_static: 0.25,
                mu_kinetic: 0.2,
            },
            4e-7,
        ),
        (FrictionLaw::Slip { mu: 0.2 }, 4e-7),
        (
            FrictionLaw::Smoothed {
                mu0: 0.2,
                a: 0.0,
                alpha: 1e3,
            },
            4e-7,
        ),
    ];
    let mut worst = 0.0f64;
    for (law, theta) in laws {
        for &c in &[-0.05, -0.2, 0.3] {
            let vw = wave_speed();
            let mut qs = vec![0.0; sb.dim()];
            sb.travelling_wave(&mut qs, WAVES, 1.5e-6, 0.4);
            qs[1] += 0.1e-6;
            qs[2 * 5] += 0.08e-6;
            qs[2 * 2 - 1] -= 0.05e-6;
            let mut qr = vec![0.0; rb.dim()];
            qr[0] = 0.9e-6;
            qr[2 * 2] = 0.04e-6;
            qr[2 * 3 - 1] = -0.03e-6;
            let qsd = travelling_rate(&sb, &qs, vw);
            let qrd = travelling_rate(&rb, &qr, vw);
            let solve = |qs: &[f64],
                         qsd: &[f64],
                         qr: &[f64],
                         qrd: &[f64],
                         c: f64,
                         vw: f64|
             -> ContactSolution {
                let mut s = solver(law, theta, HARMONICS);
                let mut sol = s.new_solution();
                s.solve(&inputs(&sb, &rb, qs, qsd, qr, qrd, c, vw, 0.0), &mut sol)
                    .unwrap();
                sol
            };
            let a = solve(&qs, &qsd, &qr, &qrd, c, vw);
            let (mqs, mqsd, mqr, mqrd) = (
                mirror(&sb, &qs),
                mirror(&sb, &qsd),
                mirror(&rb, &qr),
                mirror(&rb, &qrd),
            );
            // Consistency: the mirrored rate is the rate of the mirrored field at -v_w.
            let check = travelling_rate(&sb, &mqs, -vw);
            for (x, y) in check.iter().zip(&mqsd) {
                assert!((x - y).abs() <= 1e-15 * x.abs().max(1e-20));
            }
            let m = solve(&mqs, &mqsd, &mqr, &mqrd, -c, -vw);
            let ta = a.tangential_resultant();
            let tm = m.tangential_resultant();
            let e_t = rel(-tm, ta);
            let e_n = rel(m.normal_resultant(), a.normal_resultant());
            worst = worst.max(e_t).max(e_n);
            assert!(e_t < 1e-12, "{law:?} c {c}: T {ta} vs mirrored {tm}");
            assert!(e_n < 1e-12);
            assert!(rel(-m.rotor_rigid_force(), a.rotor_rigid_force()) < 1e-12);
            assert_eq!(a.zones().len(), m.zones().len());
            for za in a.zones() {
                // The mirror of zone a: entry at -entry.
                let zm = m
                    .zones()
                    .iter()
                    .min_by(|p, q| {
                        wrap_dist(p.entry_x_m, -za.entry_x_m)
                            .partial_cmp(&wrap_dist(q.entry_x_m, -za.entry_x_m))
                            .unwrap()
                    })
                    .unwrap();
                assert!(wrap_dist(zm.entry_x_m, -za.entry_x_m) < 1e-12 * length());
                assert!(wrap_dist(zm.exit_x_m, -za.exit_x_m) < 1e-12 * length());
                let ka: Vec<SubzoneKind> = a.subzones_of(za).iter().map(|s| flip(s.kind)).collect();
                let km: Vec<SubzoneKind> = m.subzones_of(zm).iter().map(|s| s.kind).collect();
                assert_eq!(ka, km);
                for (sa, sm) in a.subzones_of(za).iter().zip(m.subzones_of(zm)) {
                    assert!((sa.length_m - sm.length_m).abs() < 1e-12 * length());
                }
            }
            // Stresses at mirrored points.
            for i in 0..50 {
                let x = length() * (i as f64 + 0.3) / 50.0;
                let pa = a.stresses_at(x);
                let pm = m.stresses_at(-x);
                assert!(
                    (pa.pressure_pa - pm.pressure_pa).abs()
                        <= 1e-10 * pa.pressure_pa.abs().max(1.0)
                );
                assert!(
                    (pa.shear_stress_pa + pm.shear_stress_pa).abs()
                        <= 1e-9 * pa.pressure_pa.abs().max(1.0)
                );
            }
        }
    }
    eprintln!("symmetry: worst relative mismatch {worst:.2e}");
}
