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
