//! Pure-slip law in the shear-rigid limit: tau = mu p sign(V0), the zones
//! split into driving and braking parts where V0 = 0; the tangential
//! resultant against the closed-form integral of mu |p| with those signs.
use crate::contact_common;
use contact_common::*;
use usm::contact::SubzoneKind;
use usm::friction::FrictionLaw;

const AMP: f64 = 1.5e-6;
const W0: f64 = 0.9e-6;

/// int p dx over [-x1, x1] about a crest, p = k_N (A cos(k x) - w0).
fn centered_integral(kn: f64, k: f64, x1: f64) -> f64 {
    2.0 * kn * (AMP * (k * x1).sin() / k - W0 * x1)
}

#[test]
fn tangential_resultant_splits_at_v0_zero() {
    let b = basis(HARMONICS);
    let k = km();
    let mu = 0.2;
    let law = FrictionLaw::Slip { mu };
    let mut worst = 0.0f64;
    for &vw in &[wave_speed(), -wave_speed()] {
        let p = params(law, 0.0);
        let a = p.stator_surface_offset_m;
        let v_lim = a * k * k * AMP * vw.abs();
        let th = (W0 / AMP).acos();
        let half = th / k;
        let mut seen_split = false;
        for frac in [0.0, 0.1, 0.3, 0.5, 0.62, 0.8, 0.95, 1.2] {
            // Rotor moving the way the wave drives it (against v_w).
            let c = -vw.signum() * frac * v_lim;
            let mut pr = params(law, 0.0);
            pr.shear_stiffness_n_m3 *= 1e4; // shear-rigid layer
            let mut s = usm::contact::ContactSolver::new(
                pr,
                usm::contact::ContactOptions::default(),
                HARMONICS,
            )
            .unwrap();
            let mut sol = s.new_solution();
            let (qs, qsd) = wave(&b, AMP, 0.0, vw);
            let (qr, qrd) = rigid_rotor(&b, W0);
            let inp = inputs(&b, &b, &qs, &qsd, &qr, &qrd, c, vw, 0.0);
            s.solve(&inp, &mut sol).unwrap();
            // V0 = a v_w w_s'' - c = -a v_w A k^2 cos(kx) - c vanishes at cos(kx) = gamma.
            let gamma = -c / (a * vw * AMP * k * k);
            let total = centered_integral(p.normal_stiffness_n_m3, k, half);
            // Sign of V0 at the crest and near the edges.
            let s_crest = (-a * vw * AMP * k * k - c).signum();
            let t_expected = if gamma > W0 / AMP && gamma < 1.0 {
                seen_split = true;
                let x_g = gamma.acos() / k;
                let center = centered_integral(p.normal_stiffness_n_m3, k, x_g);
                p.strip_width_m
                    * mu
                    * WAVES as f64
                    * (s_crest * center - s_crest * (total - center))
            } else {
                p.strip_width_m * mu * WAVES as f64 * s_crest * total
            };
            let t = sol.tangential_resultant();
            worst = worst.max(rel(t, t_expected));
            assert!(
                rel(t, t_expected) < 1e-10,
                "frac {frac}: T {t} vs {t_expected}"
            );
            // Subzones: split at V0 = 0, signs as V0.
            for z in sol.zones() {
                let subs = sol.subzones_of(z);
                if gamma > W0 / AMP && gamma < 1.0 {
                    assert_eq!(subs.len(), 3);
                    let x_g = gamma.acos() / k;
                    assert!(rel(subs[1].length_m, 2.0 * x_g) < 1e-11);
                    let crest_kind = if s_crest > 0.0 {
                        SubzoneKind::SlipPositive
                    } else {
                        SubzoneKind::SlipNegative
                    };
                    assert_eq!(subs[1].kind, crest_kind);
                    assert_ne!(subs[0].kind, crest_kind);
                    assert_eq!(subs[0].kind, subs[2].kind);
                } else {
                    assert_eq!(subs.len(), 1);
                }
            }
        }
        assert!(seen_split);
    }
    eprintln!("slip law: worst tangential resultant error {worst:.2e}");
}
