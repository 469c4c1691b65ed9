//! Elastic layer (theta = 0), rigid rotor at offset w0, pure travelling
//! wave: eps = A cos(k x) - w0. Zones, normal resultant and the axial offset
//! against closed forms.
use crate::contact_common;
use contact_common::*;
use usm::contact::{solve_axial_offset, RigidRotorProblem};
use usm::friction::FrictionLaw;

const AMP: f64 = 1.5e-6;

fn laws() -> [FrictionLaw; 3] {
    [
        FrictionLaw::coulomb(0.2),
        FrictionLaw::Coulomb {
            mu_static: 0.25,
            mu_kinetic: 0.15,
        },
        FrictionLaw::Slip { mu: 0.2 },
    ]
}

#[test]
fn zones_and_normal_resultant_match_closed_form() {
    let b = basis(HARMONICS);
    let k = km();
    let (mut worst_edge, mut worst_n) = (0.0f64, 0.0f64);
    for law in laws() {
        for &vw in &[wave_speed(), -wave_speed()] {
            for &c in &[0.0, -0.12 * vw.signum(), 0.3 * vw.signum()] {
                for &w0 in &[-0.4e-6, 0.3e-6, 1.2e-6] {
                    let mut s = solver(law, 0.0, HARMONICS);
                    let mut sol = s.new_solution();
                    let (qs, qsd) = wave(&b, AMP, 0.0, vw);
                    let (qr, qrd) = rigid_rotor(&b, w0);
                    let inp = inputs(&b, &b, &qs, &qsd, &qr, &qrd, c, vw, 0.0);
                    s.solve(&inp, &mut sol).unwrap();
                    let th = (w0 / AMP).acos();
                    let half = th / k;
                    assert_eq!(sol.zones().len(), WAVES, "{law:?} c {c} w0 {w0}");
                    let dir = sol.downstream_direction();
                    assert_eq!(dir, (c - vw).signum());
                    for z in sol.zones() {
                        // Nearest crest (crests at j lambda).
                        let crest = (z.entry_x_m / LAMBDA).round() * LAMBDA;
                        let crest = if (z.entry_x_m - crest).abs() > 0.5 * LAMBDA {
                            crest + LAMBDA
                        } else {
                            crest
                        };
                        let d_entry = (z.entry_x_m - crest + 0.5 * length()).rem_euclid(length())
                            - 0.5 * length();
                        let d_exit = (z.exit_x_m - crest + 0.5 * length()).rem_euclid(length())
                            - 0.5 * length();
                        // Material enters at the upstream edge.
                        worst_edge = worst_edge
                            .max(rel(d_entry, -dir * half))
                            .max(rel(d_exit, dir * half));
                        assert!(
                            rel(d_entry, -dir * half) < 1e-12,
                            "entry {d_entry} vs {}",
                            -dir * half
                        );
                        assert!(
                            rel(d_exit, dir * half) < 1e-12,
                            "exit {d_exit} vs {}",
                            dir * half
                        );
                        assert!(rel(z.length_m, 2.0 * half) < 1e-12);
                    }
                    let p = params(law, 0.0);
                    let per_wave = p.normal_stiffness_n_m3 * (2.0 / k) * (AMP * th.sin() - w0 * th);
                    let n_expected = p.strip_width_m * WAVES as f64 * per_wave;
                    worst_n = worst_n.max(rel(sol.normal_resultant(), n_expected));
                    assert!(
                        rel(sol.normal_resultant(), n_expected) < 1e-12,
                        "N {} vs {n_expected}",
                        sol.normal_resultant()
                    );
                    assert!(
                        rel(
                            sol.summary().contact_fraction,
                            WAVES as f64 * 2.0 * half / length()
                        ) < 1e-12
                    );
                }
            }
        }
    }
    eprintln!("elastic: worst edge error {worst_edge:.2e}, worst N error {worst_n:.2e}");
}

#[test]
fn axial_offset_reproduces_preload() {
    let b = basis(HARMONICS);
    let vw = wave_speed();
    let preload = 250.0 * 3.0 / 9.0;
    let mut worst = 0.0f64;
    for theta in [0.0, 4e-7] {
        for law in laws() {
            for &amp in &[1.0e-6, 2.0e-6] {
                let mut s = solver(law, theta, HARMONICS);
                let mut sol = s.new_solution();
                let (qs, qsd) = wave(&b, amp, 0.3, vw);
                let pb = RigidRotorProblem {
                    stator_basis: &b,
                    rotor_basis: &b,
                    stator_q_m: &qs,
                    stator_qdot_m_s: &qsd,
                    rotor_speed_m_s: -0.1,
                    wave_speed_m_s: vw,
                    precompression_m: 0.0,
                };
                let r = solve_axial_offset(&mut s, &mut sol, &pb, preload).unwrap();
                worst = worst.max(rel(r.normal_resultant_n, preload));
                assert!(
                    rel(r.normal_resultant_n, preload) < 1e-10,
                    "{} vs {preload}",
                    r.normal_resultant_n
                );
                assert!(rel(sol.normal_resultant(), preload) < 1e-10);
                assert!(r.evaluations < 80, "{}", r.evaluations);
                if theta == 0.0 {
                    // Closed form: N(w0) = s k_N (2/k) m (A sin th - w0 th), th = acos(w0/A).
                    let p = params(law, theta);
                    let th = (r.rotor_offset_m / amp).acos();
                    let n = p.strip_width_m
                        * p.normal_stiffness_n_m3
                        * (2.0 / km())
                        * WAVES as f64
                        * (amp * th.sin() - r.rotor_offset_m * th);
                    assert!(rel(n, preload) < 1e-10);
                }
            }
        }
    }
    // Full contact at a large preload: N = s L k_N (mean eps).
    let law = FrictionLaw::coulomb(0.2);
    let mut s = solver(law, 0.0, HARMONICS);
    let mut sol = s.new_solution();
    let (qs, qsd) = wave(&b, 1e-6, 0.0, vw);
    let pb = RigidRotorProblem {
        stator_basis: &b,
        rotor_basis: &b,
        stator_q_m: &qs,
        stator_qdot_m_s: &qsd,
        rotor_speed_m_s: 0.0,
        wave_speed_m_s: vw,
        precompression_m: 0.0,
    };
    let p = params(law, 0.0);
    let big = 3.0 * p.strip_width_m * length() * p.normal_stiffness_n_m3 * 1e-6;
    let r = solve_axial_offset(&mut s, &mut sol, &pb, big).unwrap();
    assert!(sol.is_full_contact());
    let w_expected = -big / (p.strip_width_m * length() * p.normal_stiffness_n_m3);
    assert!(rel(r.rotor_offset_m, w_expected) < 1e-10);
    eprintln!(
        "axial offset: worst preload error {worst:.2e}, full-contact offset error {:.2e}",
        rel(r.rotor_offset_m, w_expected)
    );
}
