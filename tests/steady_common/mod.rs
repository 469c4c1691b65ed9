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
