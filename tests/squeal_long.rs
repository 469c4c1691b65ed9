//! Squeal near resonance (issue #13): at the seed's rig (`usr60-rig`: 120 V
//! rms, 150 N) loaded with 0.1 N m, a drive 100 Hz above the loaded
//! resonance (the fold a sweep down jumps from) makes a harmonic grow, in
//! the Floquet analysis and in the transient started on that steady state.
//! The seed heard squeal within about 100 Hz of resonance (Section 4.4).
//! (In this model the pair also grows 400 Hz above it, where the seed's
//! motor ran steadily: docs/squeal.md, "Calibration against the measured
//! motor".) About 30 s: ignored by default, run in CI's long step.

mod steady_common;

use steady_common::*;
use usm::model::Model;
use usm::scenario::Scenario;
use usm::sim::RunOptions;
use usm::steady::continuation::{ContinuationOptions, Parameter};
use usm::steady::stability::{analyze as stability, StabilityOptions};
use usm::steady::{OperatingPoint, SteadyLoad, SteadyOptions, SteadySolver};

#[test]
#[ignore]
fn a_drive_within_100_hz_of_the_loaded_resonance_squeals() {
    let sc =
        Scenario::from_toml_str(include_str!("../scenarios/usr60-rig.toml"), "usr60-rig").unwrap();
    let model = Model::build(&sc).unwrap();
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let mut op = OperatingPoint::from_scenario(&model.scenario);
    op.load = SteadyLoad::Torque { torque_nm: 0.1 };
    op.frequency_hz = 43_500.0;
    let start = solver.solve(&op, None).unwrap();
    let sweep = ContinuationOptions {
        parameter: Parameter::FrequencyHz,
        start: 43_500.0,
        end: 38_000.0,
        points: 45,
        max_steps: 4000,
        corrector_iterations: 15,
        max_turning_points: 1,
    };
    let branch = solver
        .continuation(&op, &sweep, Some(&start.unknowns))
        .unwrap();
    let fold = &branch.points[branch.turning_points[0]];
    let target = fold.parameter + 100.0;
    // The upper branch's point nearest the target, corrected onto it.
    let guess = branch.points[..branch.turning_points[0]]
        .iter()
        .min_by(|a, b| {
            (a.parameter - target)
                .abs()
                .total_cmp(&(b.parameter - target).abs())
        })
        .unwrap();
    op.frequency_hz = target;
    let st = solver.solve(&op, Some(&guess.unknowns)).unwrap();
    let floquet = stability(&model, &st, &StabilityOptions::default()).unwrap();
    let mode = &floquet.modes[0];
    println!(
        "loaded resonance (sweep-down fold) {:.1} Hz at {:.3} um; drive {target:.1} Hz: {:.3} um, {:.1} rpm; \
         Floquet {:.1} 1/s (stator {} at {:.1} Hz, rotor {} at {:.1} Hz)",
        fold.parameter,
        fold.report.operating_amplitude_m * 1e6,
        st.report.operating_amplitude_m * 1e6,
        st.report.speed_rpm,
        mode.growth_rate_per_s,
        mode.stator_part.harmonic,
        mode.stator_part.lab_frequency_hz,
        mode.rotor_part.harmonic,
        mode.rotor_part.lab_frequency_hz
    );
    assert!(floquet.reliable && !floquet.stable);
    assert!(mode.growth_rate_per_s > 0.0);

    // The transient from that state, every non-operating harmonic at 1 pm.
    let mut sc = st.scenario(&model.scenario);
    sc.initial.seed = Some(1);
    sc.initial.perturbation_m = 1e-12;
    sc.simulation.duration_s = 2e-3;
    let started = Model::build(&sc).unwrap();
    let options = RunOptions::from_model(&started);
    let tr = run_and_analyze(&started, options, "squeal", 0.0, 2e-3);
    let grown: Vec<_> = tr
        .harmonics
        .iter()
        .filter(|h| h.grows && !h.driven)
        .collect();
    for h in &grown {
        println!(
            "transient: {} {} grows at {:?} 1/s, {:?} Hz",
            h.body, h.harmonic, h.growth_rate_1_s, h.frequency_hz
        );
    }
    // The harmonic the Floquet mode names grows in time as well.
    let h = grown
        .iter()
        .find(|h| h.body == "stator" && h.harmonic == mode.stator_part.harmonic)
        .expect("the Floquet mode's stator harmonic grows in the transient");
    // And at the Floquet rate, to the 2 % of the operating-point cross-check
    // (steady_transient; measured here 1.2 %: 6640 against 6723 1/s).
    let rate = h.growth_rate_1_s.unwrap();
    assert!(rate > 0.0);
    assert!(
        rel(rate, mode.growth_rate_per_s) < 0.02,
        "{rate} vs {}",
        mode.growth_rate_per_s
    );
}
