//! Cross-check with the transient simulator: `usr60-operation-400v` (start-up,
//! sweep down to 41 kHz by 1.8 ms, 0.1 N m load by 2.5 ms) on one
//! wavelength (`n_waves = 1`, harmonics 1..5: the stationary harmonics of
//! the three-wave model; `steady_contact` shows both give the same steady
//! state), integrated to 8 ms and read back over 7.5-8 ms with
//! `usm analyze`'s module, against the steady state at 41 kHz, 400 V,
//! 0.1 N m reached by sweeping down from 46 kHz.
//!
//! On three wavelengths the parametric pair (stator 2 + rotor 1, model
//! notes 6) grows to the operating amplitude by 6 ms, before the motor has
//! settled (at 4.5 ms the contact torque is still 0.096 N m against the
//! 0.1 N m load): the steady state without it is the one-wave model's.
//!
//! The material-point layer's tangential resultant converges at first order
//! in the point spacing (README), which at a fixed load torque shifts the
//! speed; so two runs, 64 and 128 points on the wavelength: at 128 every
//! quantity within 1 %, and the Richardson extrapolate of the speed
//! `2 v_128 - v_64` within 0.25 % (a quarter of the 1 %: the first-order
//! error at 128 points is 0.87 %). About a minute: ignored by default.

use crate::steady_common;

use steady_common::*;
use usm::analysis::{analyze, AnalysisOptions, Report};
use usm::sim::{run, RunOptions};
use usm::steady::{OperatingPoint, SteadyOptions, SteadySolver};

const DURATION_S: f64 = 8e-3;
const WINDOW_S: f64 = 0.5e-3;

/// The steady state the transients settle to: 41 kHz, 400 V, 0.1 N m, swept down.
fn steady_reference(model: &usm::model::Model) -> usm::steady::SteadyReport {
    let mut solver = SteadySolver::new(model, SteadyOptions::default()).unwrap();
    let op = OperatingPoint::from_scenario(&model.scenario);
    solver.solve_swept_down(&op, 5e3).unwrap().report
}

/// Asserts a settled transient: the contact torque carries the load and
/// the speed is steady.
fn assert_settled(tr: &Report) {
    assert!(
        (tr.mean_torque_nm - 0.1).abs() < 1e-3,
        "torque {}",
        tr.mean_torque_nm
    );
    assert!(tr.speed_std_rpm < 0.01 * tr.mean_speed_rpm.abs());
}

/// The transient's window means against the steady state's, each within
/// `bound` (relative).
fn assert_matches(tr: &Report, amp: f64, s: &usm::steady::SteadyReport, bound: f64) {
    let pairs = [
        ("speed rpm", tr.mean_speed_rpm, s.speed_rpm),
        ("operating amplitude m", amp, s.operating_amplitude_m),
        (
            "current A amplitude A",
            tr.electrodes[0].current_amplitude_a,
            s.current_a.amplitude_a,
        ),
        (
            "current B amplitude A",
            tr.electrodes[1].current_amplitude_a,
            s.current_b.amplitude_a,
        ),
        ("input power W", tr.input_power_w, s.active_power_w),
    ];
    for (name, t, st) in pairs {
        let d = (t - st) / st;
        eprintln!(
            "{name:24} transient {t:.6e}  steady {st:.6e}  deviation {:+.3} %",
            100.0 * d
        );
        assert!(d.abs() < bound, "{name}: {:.3} %", 100.0 * d);
    }
}

fn transient(model: &usm::model::Model, points: usize) -> (Report, f64) {
    let mut options = RunOptions::from_model(model);
    options.duration_s = DURATION_S;
    options.layer_points = points;
    let tr = run_and_analyze(
        model,
        options,
        &format!("steady-crosscheck-{points}"),
        DURATION_S - WINDOW_S,
        DURATION_S,
    );
    let amp = tr.envelope_m.iter().sum::<f64>() / tr.envelope_m.len() as f64;
    (tr, amp)
}

#[test]
#[ignore]
fn settled_transient_matches_the_steady_state() {
    let model = one_wave_model();
    let s = steady_reference(&model);
    let (coarse, _) = transient(&model, 64);
    let (fine, amp) = transient(&model, 128);
    assert_settled(&coarse);
    assert_settled(&fine);
    assert_matches(&fine, amp, &s, 0.01);
    let extrapolated = 2.0 * fine.mean_speed_rpm - coarse.mean_speed_rpm;
    let d = (extrapolated - s.speed_rpm) / s.speed_rpm;
    eprintln!(
        "speed: 64 points {:.4}, 128 points {:.4}, extrapolated {:.4}, steady {:.4} rpm ({:+.3} %)",
        coarse.mean_speed_rpm,
        fine.mean_speed_rpm,
        extrapolated,
        s.speed_rpm,
        100.0 * d
    );
    assert!(d.abs() < 0.0025, "extrapolated speed {:.3} %", 100.0 * d);
}

/// The Floquet prediction against the transient: `usr60-operation-400v` at
/// 41 kHz, 0.1 N m on three wavelengths (192 points), started on its
/// steady state (`SteadyState::scenario`) with every other harmonic seeded
/// at 1 pm. The parametric pair then grows out of the seed, and the
/// analysis fits its rate per harmonic over 2.3 ms. The four fits of the
/// pair (stator and rotor, harmonics 1 and 2) spread by 0.7 % (measured:
/// 6099-6143 1/s); the Floquet rate is asserted within 2 % of each, and
/// the pair's frequencies within 1 % (the transient's are read from the
/// spectrum over the window while the pair, at the end, shifts the
/// operating point). About 15 s.
#[test]
#[ignore]
fn floquet_growth_rate_matches_the_transient() {
    use usm::steady::stability::{analyze as stability, StabilityOptions};
    use usm::steady::SteadyLoad;
    let model = operation_model();
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let mut op = OperatingPoint::from_scenario(&model.scenario);
    op.load = SteadyLoad::Torque { torque_nm: 0.1 };
    let st = solver.solve_swept_down(&op, 5e3).unwrap();
    let floquet = stability(&model, &st, &StabilityOptions::default()).unwrap();
    let pair = &floquet.modes[0];

    let mut sc = st.scenario(&model.scenario);
    sc.initial.seed = Some(1);
    sc.initial.perturbation_m = 1e-12;
    sc.simulation.duration_s = 3e-3;
    let started = usm::model::Model::build(&sc).unwrap();
    let mut options = RunOptions::from_model(&started);
    options.show_progress = false;
    let out = std::env::temp_dir().join(format!("usm-floquet-{}.mcap", std::process::id()));
    let summary = run(&started, &options, &out).unwrap();
    assert_eq!(summary.status, "completed");
    let tr = analyze(&out, &AnalysisOptions::default()).unwrap();
    let _ = std::fs::remove_file(&out);
    for (body, j, f_expected) in [
        ("stator", 2, pair.stator_part.lab_frequency_hz),
        ("rotor", 1, pair.rotor_part.lab_frequency_hz),
    ] {
        let h = tr
            .harmonics
            .iter()
            .find(|h| h.body == body && h.harmonic == j)
            .unwrap();
        let rate = h.growth_rate_1_s.expect("the pair grows");
        println!(
            "{body} {j}: transient {rate:.1} 1/s at {:?} Hz; Floquet {:.1} 1/s at {f_expected:.1} Hz",
            h.frequency_hz, pair.growth_rate_per_s
        );
        assert!(rel(rate, pair.growth_rate_per_s) < 0.02);
        assert!(rel(h.frequency_hz.unwrap(), f_expected) < 0.01);
    }
}

/// A quasi-static sweep down in time jumps where the continuation's branch
/// turns back: the one-wavelength motor (no parametric pair; the same
/// steady states as three wavelengths, `steady_contact`) at 0.1 N m, started
/// on its steady state at 40 kHz, swept down at 100 Hz/ms. The envelope
/// climbs the upper branch, peaks and collapses; the collapse (the first
/// period below half of the peak) must lie within 1 % in frequency of the
/// turning point the continuation locates for a sweep down. Measured: peak
/// 7.82 um at 39.51 kHz (the steady crest, 8.65 um, sits at the fold
/// itself, where the approach slows down critically: a finite sweep rate
/// leaves the crest before reaching it), collapse at 39337.6 Hz, 0.47 %
/// below the turning point at 39522.47 Hz. About 40 s.
#[test]
#[ignore]
fn sweep_down_in_time_jumps_at_the_turning_point() {
    use usm::scenario::{Quantity, ScheduleEntry};
    use usm::steady::continuation::{ContinuationOptions, Parameter};
    use usm::steady::SteadyLoad;
    let model = one_wave_model();
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let mut op = OperatingPoint::from_scenario(&model.scenario);
    op.load = SteadyLoad::Torque { torque_nm: 0.1 };
    op.frequency_hz = 40e3;
    let st = solver.solve_swept_down(&op, 5e3).unwrap();
    let o = ContinuationOptions {
        parameter: Parameter::FrequencyHz,
        start: 40e3,
        end: 38e3,
        points: 40,
        max_steps: 4000,
        corrector_iterations: 15,
        max_turning_points: 1,
    };
    let branch = solver.continuation(&op, &o, Some(&st.unknowns)).unwrap();
    let jump = branch.jumps(-1.0);
    let turn = jump.first().expect("a sweep down jumps");
    let (f_turn, amp_turn) = (turn.parameter, turn.from_amplitude_m);

    let (t0, rate_hz_s) = (0.5e-3, -1e5);
    let ramp_s = 2e3 / -rate_hz_s;
    let mut sc = st.scenario(&model.scenario);
    sc.schedule.push(ScheduleEntry {
        time_s: t0,
        quantity: Quantity::FrequencyHz,
        value: 38e3,
        ramp_s,
    });
    sc.simulation.duration_s = t0 + ramp_s;
    let swept = usm::model::Model::build(&sc).unwrap();
    let mut options = RunOptions::from_model(&swept);
    options.show_progress = false;
    let out = std::env::temp_dir().join(format!("usm-sweep-down-{}.mcap", std::process::id()));
    let summary = run(&swept, &options, &out).unwrap();
    assert_eq!(summary.status, "completed");
    let tr = analyze(&out, &AnalysisOptions::default()).unwrap();
    let _ = std::fs::remove_file(&out);
    // The envelope climbs the upper branch towards the turning point's
    // amplitude, then collapses: the first period below half of it after
    // the largest.
    let top = (0..tr.envelope_m.len())
        .max_by(|&a, &b| tr.envelope_m[a].total_cmp(&tr.envelope_m[b]))
        .unwrap();
    println!(
        "largest envelope {:.3} um at {:.5} s",
        tr.envelope_m[top] * 1e6,
        tr.period_end_s[top]
    );
    let k = (top..tr.envelope_m.len())
        .find(|&i| tr.envelope_m[i] < 0.5 * tr.envelope_m[top])
        .expect("the envelope collapses");
    let t_jump = tr.period_end_s[k];
    let f_jump = 40e3 + rate_hz_s * (t_jump - t0);
    println!(
        "turning point {f_turn:.2} Hz at {:.3} um; the sweep in time collapses at {f_jump:.2} Hz ({t_jump:.5} s)",
        amp_turn * 1e6
    );
    assert!(f_jump <= f_turn + 0.01 * f_turn && rel(f_jump, f_turn) < 0.01);
}

/// With `simulation.layer_pressure = "point"` each point meets a zone's
/// entry at its own crossing instead of over its cell's, and the layer's
/// first-order error goes (docs/speed.md, "Point pressures"): at 32 points
/// on the wavelength, without extrapolation, every quantity within 0.1 % of
/// the steady state, a tenth of the bound the cell averages meet at four
/// times the points (measured: 0.004 % at most, the speed +0.003 %). About
/// 10 s.
#[test]
#[ignore]
fn point_pressures_match_the_steady_state_without_extrapolation() {
    let model = one_wave_model();
    let s = steady_reference(&model);
    let mut sc = model.scenario.clone();
    sc.simulation.layer_pressure = usm::scenario::LayerPressure::Point;
    let point_model = usm::model::Model::build(&sc).unwrap();
    let (tr, amp) = transient(&point_model, 32);
    assert_settled(&tr);
    assert_matches(&tr, amp, &s, 1e-3);
}
