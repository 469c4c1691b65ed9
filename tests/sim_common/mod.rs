//! Helpers shared by the transient-simulator test files.
#![allow(dead_code)]

use std::path::PathBuf;

use usm::model::Model;
use usm::scenario::{FrictionLawName, Scenario};
use usm::sim::RunOptions;

/// A file in this test process's own temporary directory.
pub fn out(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("usm-sim-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Run options of the short tests: no progress bar, 96 layer points.
pub fn options(model: &Model, duration_s: f64) -> RunOptions {
    let mut o = RunOptions::from_model(model);
    o.duration_s = duration_s;
    o.show_progress = false;
    o.layer_points = 96;
    o
}

/// A scenario whose contact slips and separates within a few periods:
/// a softer tangential layer (lumped tooth compliance) and a high voltage
/// at the stuck motor's resonance.
pub fn active_scenario(law: FrictionLawName) -> Scenario {
    let mut sc = Scenario::preset("usr60").unwrap();
    sc.overrides.layer_shear_stiffness_n_m3 = Some(2.5e11);
    sc.excitation.frequency_hz = 43_500.0;
    sc.excitation.voltage_a_v = 400.0;
    sc.excitation.voltage_b_v = 400.0;
    sc.friction.law = law;
    sc
}
