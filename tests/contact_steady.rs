//! Library entry points for `usm contact`: speed sweep of a pure travelling
//! wave at a prescribed preload, and the benchmark (ignored; run with
//! `cargo test --release --test suite contact_steady:: -- --ignored
//! --nocapture`).
use crate::contact_common;
use contact_common::*;
use usm::contact::{
    bench_contact, speed_torque_sweep, AxialCondition, ContactOptions, TravellingWaveSetup,
};
use usm::friction::FrictionLaw;

#[test]
fn speed_sweep_holds_the_preload_and_balances_power() {
    let preload = 250.0 * 3.0 / 9.0;
    let vw = wave_speed();
    let setup = TravellingWaveSetup {
        length_m: length(),
        harmonics: HARMONICS,
        mode: WAVES,
        amplitude_m: 1.5e-6,
        wave_speed_m_s: vw,
        precompression_m: 0.0,
        axial: AxialCondition::NormalForce { force_n: preload },
    };
    let a = params(FrictionLaw::coulomb(0.2), 0.0).stator_surface_offset_m;
    let v_lim = a * km() * km() * 1.5e-6 * vw;
    let speeds: Vec<f64> = (0..8).map(|i| -v_lim * i as f64 / 7.0).collect();
    for law in [
        FrictionLaw::coulomb(0.2),
        FrictionLaw::Slip { mu: 0.2 },
        FrictionLaw::Smoothed {
            mu0: 0.2,
            a: 0.0,
            alpha: 1e3,
        },
    ] {
        let pts = speed_torque_sweep(
            &params(law, 4e-7),
            &ContactOptions::default(),
            &setup,
            &speeds,
        )
        .unwrap();
        assert_eq!(pts.len(), speeds.len());
        for p in &pts {
            assert!(rel(p.normal_force_n, preload) < 1e-10);
            assert_eq!(p.zones.len(), WAVES);
            // Stator power = rotor power + losses.
            let losses = p.slip_loss_w + p.viscous_loss_zone_w + p.viscous_loss_free_w;
            assert!(
                rel(p.stator_power_w, p.rotor_power_w + losses) < 1e-10,
                "{law:?}: {p:?}"
            );
            assert!(p.tangential_force_n.abs() <= 0.2 * p.normal_force_n * (1.0 + 1e-12));
        }
        // Driving (-x) at stall, braking at the rigid-rotor speed bound.
        assert!(pts[0].tangential_force_n < 0.0);
        assert!(pts[pts.len() - 1].tangential_force_n > 0.0);
        let json = serde_json::to_string(&pts).unwrap();
        assert!(json.contains("tangential_force_n") && json.contains("subzones"));
    }
}

#[test]
#[ignore]
fn bench_contact_report() {
    for law in [
        FrictionLaw::coulomb(0.2),
        FrictionLaw::Smoothed {
            mu0: 0.2,
            a: 0.0,
            alpha: 1e3,
        },
        FrictionLaw::Slip { mu: 0.2 },
    ] {
        for speed in [0.4, 0.75] {
            let r = bench_contact(law, speed, 0.0, 2000).unwrap();
            eprintln!("{}", serde_json::to_string(&r).unwrap());
        }
    }
}
