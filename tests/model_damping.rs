//! `[damping]`: modal damping of the non-operating harmonics.

use crate::sim_common;
use sim_common::{active_scenario, assert_balance, options, out};

use usm::model::{FourierBasis, Model};
use usm::scenario::{FrictionLawName, HarmonicDamping, Scenario};

/// Decay rate `d / (2 m)` of coordinate `i` of a body's matrices.
fn rate(m: &usm::model::matrices::StructuralMatrices, i: usize) -> f64 {
    m.damping[(i, i)] / (2.0 * m.mass[(i, i)])
}

fn omega(m: &usm::model::matrices::StructuralMatrices, i: usize) -> f64 {
    (m.stiffness[(i, i)] / m.mass[(i, i)]).sqrt()
}

/// A quality factor `Q` adds `omega_j / (2 Q)` to the decay rate of every
/// harmonic but the operating one, on both coordinates; a per-harmonic entry
/// overrides it (the operating harmonic too); the constant mode is untouched.
#[test]
fn quality_factors_add_the_modal_decay_rate() {
    let base = Scenario::preset("usr60").unwrap();
    let plain = Model::build(&base).unwrap();
    let mut sc = base.clone();
    sc.damping.stator_quality_factor = Some(50.0);
    sc.damping.rotor_quality_factor = Some(20.0);
    sc.damping.rotor.push(HarmonicDamping {
        harmonic: 1,
        quality_factor: 5.0,
    });
    sc.damping.stator.push(HarmonicDamping {
        harmonic: 3,
        quality_factor: 1000.0,
    });
    let damped = Model::build(&sc).unwrap();
    let n = plain.geometry.n_waves;
    assert_eq!(n, 3);
    for (body, q_uniform, q_list, a, b) in [
        (
            "stator",
            50.0,
            (3, 1000.0),
            &plain.stator_matrices,
            &damped.stator_matrices,
        ),
        (
            "rotor",
            20.0,
            (1, 5.0),
            &plain.rotor_matrices,
            &damped.rotor_matrices,
        ),
    ] {
        assert_eq!(rate(a, 0), rate(b, 0), "{body}: constant mode");
        for j in 1..=plain.stator_basis.harmonics {
            let q = if j == q_list.0 {
                Some(q_list.1)
            } else if j == n {
                None
            } else {
                Some(q_uniform)
            };
            for i in [FourierBasis::cos_index(j), FourierBasis::sin_index(j)] {
                let added = rate(b, i) - rate(a, i);
                let want = q.map_or(0.0, |q| omega(a, i) / (2.0 * q));
                assert!(
                    (added - want).abs() <= 1e-12 * want.max(rate(a, i)),
                    "{body} harmonic {j}: added {added} 1/s, want {want}"
                );
            }
        }
    }
    // Without [damping] the stator's damping is viscous per area: the decay
    // rates of its harmonics scale as the inverse modal masses per area.
    let m = &plain.stator_matrices;
    let (i2, i3) = (FourierBasis::cos_index(2), FourierBasis::cos_index(n));
    let (r2, r3) = (rate(m, i2), rate(m, i3));
    eprintln!("stator decay rates: harmonic 2 {r2:.1} 1/s, operating {r3:.1} 1/s");
    // (The Gram weights of all cos/sin harmonics are equal, L/2.)
    let want = r3 * m.mass[(i3, i3)] / m.mass[(i2, i2)];
    assert!(
        (r2 / want - 1.0).abs() < 1e-12,
        "harmonic 2 {r2} 1/s vs {want}"
    );
}

/// The added damping is a loss the energy balance books: a short active run
/// with strong modal damping closes to the usual 1e-6.
#[test]
fn modal_damping_enters_the_energy_balance() {
    let mut sc = active_scenario(FrictionLawName::Smoothed);
    sc.damping.stator_quality_factor = Some(10.0);
    sc.damping.rotor_quality_factor = Some(10.0);
    let model = Model::build(&sc).unwrap();
    let path = out("modal-damping.mcap");
    let s = usm::sim::run(
        &model,
        &options(&model, 6.0 / sc.excitation.frequency_hz),
        &path,
    )
    .unwrap();
    assert_eq!(s.status, "completed");
    assert_balance(&path, 1e-6);
}

/// Bad `[damping]` input names the field, the value and what is allowed.
#[test]
fn bad_damping_is_refused_with_the_field() {
    let cases = [
        ("[damping]\nstator_quality_factor = 0.0\n", "damping.stator_quality_factor"),
        ("[damping]\nrotor_quality_factor = -3.0\n", "damping.rotor_quality_factor"),
        (
            "[[damping.stator]]\nharmonic = 16\nquality_factor = 10.0\n",
            "damping.stator[0].harmonic",
        ),
        (
            "[[damping.rotor]]\nharmonic = 2\nquality_factor = 10.0\n[[damping.rotor]]\nharmonic = 2\nquality_factor = 5.0\n",
            "damping.rotor[1].harmonic",
        ),
        (
            "[[damping.rotor]]\nharmonic = 2\nquality_factor = inf\n",
            "damping.rotor[0].quality_factor",
        ),
    ];
    for (text, field) in cases {
        let doc = format!("preset = \"usr60\"\n{text}");
        let e = Scenario::from_toml_str(&doc, "test")
            .and_then(|s| s.validate().map(|_| s))
            .unwrap_err()
            .to_string();
        assert!(e.contains(field), "{text}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}
