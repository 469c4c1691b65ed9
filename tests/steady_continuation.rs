//! Continuation on the usr60 operation scenario (400 V, 0.1 N m load).

use crate::steady_common;

use steady_common::*;
use usm::steady::continuation::{ContinuationOptions, Parameter, TURNING_TOLERANCE};
use usm::steady::{OperatingPoint, SteadyLoad, SteadyOptions, SteadySolver};

/// The located turning point has `|d mu / ds| < TURNING_TOLERANCE` (the
/// scaled parameter's rate along the unit tangent) and is an extremum of the
/// parameter along the branch: both neighbours lie on the same side.
fn check_turning_points(b: &usm::steady::continuation::Branch) {
    assert!(!b.turning_points.is_empty(), "no turning point found");
    for &i in &b.turning_points {
        let p = &b.points[i];
        assert!(p.turning_point);
        assert!(
            p.parameter_rate.abs() < TURNING_TOLERANCE,
            "d mu/ds = {:e} at {}",
            p.parameter_rate,
            p.parameter
        );
        let (before, after) = (b.points[i - 1].parameter, b.points[i + 1].parameter);
        assert!(
            (before - p.parameter) * (after - p.parameter) > 0.0,
            "{before} {} {after}",
            p.parameter
        );
    }
}

/// The resonance curve swept down from 49 kHz (where Newton from the free
/// response converges) turns back at the lower end of the hysteresis (near
/// 39.2 kHz, 15 um: a sweep down jumps there to the stalled lower branch).
#[test]
fn frequency_continuation_locates_the_turning_point() {
    let model = operation_model();
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let mut op = OperatingPoint::from_scenario(&model.scenario);
    op.frequency_hz = 49e3;
    let o = ContinuationOptions {
        parameter: Parameter::FrequencyHz,
        start: 49e3,
        end: 38e3,
        points: 30,
        max_steps: 1000,
        corrector_iterations: 15,
        max_turning_points: 1,
    };
    let b = solver.continuation(&op, &o, None).unwrap();
    check_turning_points(&b);
    let tp = b.points[b.turning_points[0]].parameter;
    eprintln!(
        "turning point at {tp} Hz, {} um",
        b.points[b.turning_points[0]].report.operating_amplitude_m * 1e6
    );
    assert!(tp > 38e3 && tp < 44e3, "turning point at {tp} Hz");
    // Two states on this branch just above the turning point (between it and
    // the point after it), none below.
    let i = b.turning_points[0];
    let above = 0.5 * (tp + b.points[i + 1].parameter.min(b.points[i - 1].parameter));
    assert!(above > tp);
    assert!(b.coexisting_at(above) >= 2);
    assert_eq!(b.coexisting_at(tp - 1.0), 0);
    // A sweep down leaves the branch there.
    assert!(b
        .jumps(-1.0)
        .iter()
        .any(|j| (j.parameter - tp).abs() < 1e-9));
}

/// The characteristic through the scenario's point (41 kHz, 0.1 N m, reached
/// by sweeping down from 46 kHz) towards -50 rpm, up to its first turning
/// point (located: `|d mu/ds|` below the tolerance, an extremum of the
/// speed); a point of it is a torque-mode state at its torque (speed mode
/// and torque mode agree).
#[test]
fn speed_characteristic_agrees_with_torque_mode() {
    let model = operation_model();
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let op = OperatingPoint::from_scenario(&model.scenario);
    let st = solver.solve_swept_down(&op, 5e3).unwrap();
    let speed = st.report.speed_rpm;
    assert!(speed > 0.0, "the operating point turns: {speed} rpm");

    let mut sp = op;
    sp.load = SteadyLoad::Speed { speed_rpm: speed };
    let o = ContinuationOptions {
        parameter: Parameter::SpeedRpm,
        start: speed,
        end: -50.0,
        points: 20,
        max_steps: 500,
        corrector_iterations: 15,
        max_turning_points: 1,
    };
    let ch = solver.continuation(&sp, &o, Some(&st.unknowns)).unwrap();
    assert!(ch.points.len() >= 10);
    // The characteristic folds near stall (see docs/steady.md).
    check_turning_points(&ch);
    // A point in the middle of the characteristic, re-solved in speed mode to
    // the full tolerance, then in torque mode at its torque from 5 % off.
    let mid = &ch.points[ch.points.len() / 2];
    let mut at = sp;
    at.load = SteadyLoad::Speed {
        speed_rpm: mid.parameter,
    };
    let s1 = solver.solve(&at, Some(&mid.unknowns)).unwrap();
    assert!(rel(s1.report.torque_nm, mid.report.torque_nm) < 1e-6);
    let mut tq = at;
    tq.load = SteadyLoad::Torque {
        torque_nm: s1.report.torque_nm,
    };
    let mut guess = s1.unknowns.clone();
    let n = guess.len() - 1;
    guess[n] *= 1.05;
    let s2 = solver.solve(&tq, Some(&guess)).unwrap();
    assert!(
        rel(s2.report.speed_rpm, mid.parameter) < 1e-9,
        "{} vs {}",
        s2.report.speed_rpm,
        mid.parameter
    );
    // The characteristic's start is the scenario's torque-mode state.
    assert!(rel(ch.points[0].report.torque_nm, op_torque(&op)) < 1e-9);
}

fn op_torque(op: &OperatingPoint) -> f64 {
    match op.load {
        SteadyLoad::Torque { torque_nm } => torque_nm,
        SteadyLoad::Speed { .. } => f64::NAN,
    }
}
