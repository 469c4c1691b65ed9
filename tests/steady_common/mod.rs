//! Shared set-up of the steady-state tests: the usr60 operation scenario.
#![allow(dead_code)]

use usm::model::Model;
use usm::scenario::Scenario;
use usm::steady::{OperatingPoint, SteadyLoad};

pub fn operation_model() -> Model {
    let sc = Scenario::from_toml_str(
        include_str!("../../scenarios/usr60-operation.toml"),
        "usr60-operation",
    )
    .expect("scenario parses");
    Model::build(&sc).expect("model builds")
}

/// The scenario's drive at `frequency_hz`, speed mode.
pub fn point(model: &Model, frequency_hz: f64, speed_rpm: f64) -> OperatingPoint {
    let mut op = OperatingPoint::from_scenario(&model.scenario);
    op.frequency_hz = frequency_hz;
    op.load = SteadyLoad::Speed { speed_rpm };
    op
}

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs())
}

/// The same motor on one wavelength with the harmonics that are stationary
/// on three (`n_waves = 1`, `N = harmonics / 3`): no harmonic below the
/// operating one, so no parametric pair (model notes 6).
pub fn one_wave_model() -> Model {
    let mut sc = Scenario::from_toml_str(
        include_str!("../../scenarios/usr60-operation.toml"),
        "usr60-operation",
    )
    .expect("scenario parses");
    let n = sc.model.n_waves;
    sc.model.harmonics /= n;
    sc.model.n_waves = 1;
    Model::build(&sc).expect("model builds")
}

/// Runs `model` with `options` (progress off) into a temporary file named
/// after `tag`, requires it to complete, and analyses the window `[from_s,
/// to_s]` of it.
pub fn run_and_analyze(
    model: &Model,
    mut options: usm::sim::RunOptions,
    tag: &str,
    from_s: f64,
    to_s: f64,
) -> usm::analysis::Report {
    options.show_progress = false;
    let out = std::env::temp_dir().join(format!("usm-{tag}-{}.mcap", std::process::id()));
    let summary = usm::sim::run(model, &options, &out).unwrap();
    assert_eq!(summary.status, "completed");
    let window = usm::analysis::AnalysisOptions {
        from_s: Some(from_s),
        to_s: Some(to_s),
        ..usm::analysis::AnalysisOptions::default()
    };
    let report = usm::analysis::analyze(&out, &window).unwrap();
    let _ = std::fs::remove_file(&out);
    report
}
