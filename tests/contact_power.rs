//! Power identity: sum Q qdot + F_c c_dot = -(slip loss + viscous losses)
//! for random admissible fields (several harmonics, flexible rotor on its
//! own basis, qdot = -v_w dq/dx) and each friction law.
use crate::contact_common;
use contact_common::*;
use usm::contact::{travelling_rate, ContactOptions, ContactSolver};
use usm::friction::FrictionLaw;
use usm::model::basis::FourierBasis;

/// Deterministic generator (64-bit LCG, top bits).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64) / ((1u64 << 53) as f64)
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

fn random_field(
    rng: &mut Lcg,
    b: &FourierBasis,
    main: f64,
    rest: f64,
    harmonics: usize,
) -> Vec<f64> {
    let mut q = vec![0.0; b.dim()];
    let ph = rng.range(0.0, 6.3);
    q[2 * WAVES - 1] = main * ph.cos();
    q[2 * WAVES] = main * ph.sin();
    for j in 1..=harmonics.min(b.harmonics) {
        if j != WAVES {
            q[2 * j - 1] += rest * rng.range(-1.0, 1.0) / j as f64;
            q[2 * j] += rest * rng.range(-1.0, 1.0) / j as f64;
        }
    }
    q
}

fn laws() -> Vec<(FrictionLaw, bool)> {
    // (law, allows theta = 0)
    vec![
        (FrictionLaw::coulomb(0.2), true),
        (
            FrictionLaw::Coulomb {
                mu_static: 0.28,
                mu_kinetic: 0.18,
            },
            true,
        ),
        (FrictionLaw::Slip { mu: 0.2 }, true),
        (
            FrictionLaw::Smoothed {
                mu0: 0.2,
                a: 0.0,
                alpha: 1e3,
            },
            false,
        ),
        (
            FrictionLaw::Smoothed {
                mu0: 0.18,
                a: 0.05,
                alpha: 1e2,
            },
            false,
        ),
    ]
}

#[test]
fn power_balance_closes_for_random_fields() {
    let sb = basis(12);
    let rb = basis(7);
    let mut rng = Lcg(0x5eed_1234);
    let mut worst = 0.0f64;
    let mut cases = 0;
    let mut full_cases = 0;
    let mut no_contact = 0;
    for (law, elastic_ok) in laws() {
        for case in 0..14 {
            let theta = match case % 3 {
                0 if elastic_ok => 0.0,
                1 => 2e-6,
                _ => 4e-7,
            };
            let vw = if case % 2 == 0 {
                wave_speed()
            } else {
                -wave_speed()
            };
            let amp = rng_amp(&mut rng);
            // Some cases fill every harmonic (moments at the Gauss nodes), the
            // others leave the upper basis empty (moments in closed form).
            let full_spectrum = case % 4 == 3;
            let qs = random_field(
                &mut rng,
                &sb,
                amp,
                0.3e-6,
                if full_spectrum { 12 } else { 6 },
            );
            let mut qr = random_field(
                &mut rng,
                &rb,
                0.0,
                0.1e-6,
                if full_spectrum { 7 } else { 5 },
            );
            // Axial position: from deep (full) contact to light contact.
            qr[0] = if case >= 12 {
                -3.5e-6
            } else {
                rng.range(0.2e-6, 1.3e-6)
            };
            let qsd = travelling_rate(&sb, &qs, vw);
            let qrd = travelling_rate(&rb, &qr, vw);
            let c = rng.range(-0.35, 0.35);
            let mut s =
                ContactSolver::new(params(law, theta), ContactOptions::default(), 12).unwrap();
            let mut sol = s.new_solution();
            let inp = inputs(&sb, &rb, &qs, &qsd, &qr, &qrd, c, vw, 0.0);
            s.solve(&inp, &mut sol)
                .unwrap_or_else(|e| panic!("{law:?} case {case}: {e}"));
            let sm = *sol.summary();
            let power = mechanical_power(&sol, &inp);
            assert!((power - sm.mechanical_power_w).abs() <= 1e-12 * power.abs());
            let losses = sm.slip_loss_w + sm.viscous_loss_zone_w + sm.viscous_loss_free_w;
            if sm.zone_count == 0 {
                assert!(power == 0.0 && losses == 0.0);
                no_contact += 1;
                continue;
            }
            let err = (power + losses).abs() / losses.abs();
            worst = worst.max(err);
            assert!(
                err < 1e-10,
                "{law:?} case {case} theta {theta}: power {power} losses {losses} rel {err:e}"
            );
            assert!(sm.viscous_loss_zone_w >= 0.0 && sm.viscous_loss_free_w >= -1e-12 * losses);
            if matches!(
                law,
                FrictionLaw::Coulomb { .. } | FrictionLaw::Smoothed { .. }
            ) {
                // Friction always dissipates for a monotone law.
                assert!(
                    sm.slip_loss_w >= -1e-12 * losses,
                    "{law:?} case {case}: slip loss {}",
                    sm.slip_loss_w
                );
            }
            if theta == 0.0 {
                assert!(sm.viscous_loss_zone_w == 0.0 && sm.viscous_loss_free_w == 0.0);
            }
            full_cases += usize::from(sm.full_contact);
            cases += 1;
            // Warm start from the previous solution gives the same answer.
            let t0 = sm.tangential_resultant_n;
            s.solve(&inp, &mut sol).unwrap();
            assert!(rel(sol.tangential_resultant(), t0) < 1e-11);
        }
    }
    assert!(full_cases >= 3);
    assert!(no_contact <= 5, "{no_contact} cases without contact");
    eprintln!("power identity: {cases} cases, worst relative residual {worst:.2e}");
}

fn rng_amp(rng: &mut Lcg) -> f64 {
    rng.range(1.0e-6, 2.0e-6)
}
