//! Cross-check with the transient simulator: `usr60-operation` (start-up,
//! sweep down to 41 kHz by 1.8 ms, 0.1 N m load by 2.5 ms) on one
//! wavelength (`n_waves = 1`, harmonics 1..5: the stationary harmonics of
//! the three-wave model; `steady_contact` shows both give the same steady
//! state), integrated to 8 ms with the default 64 layer points per wave and
//! read back over 7.5-8 ms with `usm analyze`'s module, against the steady
//! state at 41 kHz, 400 V, 0.1 N m reached by sweeping down from 46 kHz.
//! On three wavelengths the parametric pair (stator 2 + rotor 1, model
//! notes 6) grows to the operating amplitude by 6 ms, before the motor has
//! settled (at 4.5 ms the contact torque is still 0.096 N m against the
//! 0.1 N m load): the steady state without it is the one-wave model's.
//! About a minute of wall time: ignored by default.

mod steady_common;

use steady_common::*;
use usm::analysis::{analyze, AnalysisOptions};
use usm::sim::{run, RunOptions};
use usm::steady::{OperatingPoint, SteadyOptions, SteadySolver};

#[test]
#[ignore]
fn settled_transient_matches_the_steady_state() {
    let model = one_wave_model();
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let mut options = RunOptions::from_model(&model);
    options.duration_s = env("USM_XC_DURATION", 8e-3);
    options.layer_points = env("USM_XC_POINTS", options.layer_points as f64) as usize;
    options.show_progress = false;
    let window_s = env("USM_XC_WINDOW", 0.5e-3);
    let out =
        std::env::temp_dir().join(format!("usm-steady-crosscheck-{}.mcap", std::process::id()));
    let summary = run(&model, &options, &out).unwrap();
    assert_eq!(summary.status, "completed");
    let window = AnalysisOptions {
        from_s: Some(options.duration_s - window_s),
        to_s: Some(options.duration_s),
        ..AnalysisOptions::default()
    };
    let tr = analyze(&out, &window).unwrap();
    let _ = std::fs::remove_file(&out);
    let amp_t = tr.envelope_m.iter().sum::<f64>() / tr.envelope_m.len() as f64;

    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).unwrap();
    let op = OperatingPoint::from_scenario(&model.scenario);
    let st = solver.solve_swept_down(&op, 5e3).unwrap();
    let s = &st.report;
    let pairs = [
        ("speed rpm", tr.mean_speed_rpm, s.speed_rpm),
        ("operating amplitude m", amp_t, s.operating_amplitude_m),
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
    let mut worst: f64 = 0.0;
    for (name, t, st) in pairs {
        let d = (t - st) / st;
        eprintln!(
            "{name:24} transient {t:.6e}  steady {st:.6e}  deviation {:+.3} %",
            100.0 * d
        );
        worst = worst.max(d.abs());
    }
    for h in tr.harmonics.iter().filter(|h| h.harmonic != 1) {
        eprintln!(
            "harmonic {} {}: last {:.3e} m, max {:.3e} m, rate {:.0} 1/s",
            h.body, h.harmonic, h.last_m, h.max_m, h.rate_1_s
        );
    }
    eprintln!(
        "layer points {}, window {:.2}..{:.2} ms",
        options.layer_points,
        1e3 * (options.duration_s - window_s),
        1e3 * options.duration_s
    );
    eprintln!(
        "torque: transient {:.5} N m, steady {:.5} N m; speed std {:.3} rpm",
        tr.mean_torque_nm, s.torque_nm, tr.speed_std_rpm
    );
    assert!(worst < 0.01, "largest deviation {:.3} %", 100.0 * worst);
}
