//! Studies (`usm study`): a base scenario, swept parameters forming a grid,
//! one resolved scenario per point, solved by the steady or the transient
//! engine; each point's result is stored under a key of its inputs so an
//! interrupted study resumes.
//!
//! The study file is read and checked in `file`, with the parameters a
//! study may change in `parameters`; `grid` lays out the points (the grid of
//! the sweeps, or the cycles' chains); `solve` runs one point and `store`
//! keeps its result under its key; `summary` and `resonance` turn the rows
//! into the summary files.

mod file;
mod grid;
mod parameters;
mod resonance;
mod solve;
mod store;
mod summary;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::scenario::Scenario;

pub use file::BUILT_IN;
pub use parameters::{apply, FRICTION_LAWS, PARAMETERS};
pub use resonance::{
    parabola_vertex, ResonancePath, ResonanceSummary, RotorTransition, JUMP_RELATIVE_DIFFERENCE,
};
pub use solve::{cycle_warm_start, run_point, transient_window_from_s, SteadyStart};
pub use store::{
    cycle_point_key, fnv1a64, point_json, point_key, point_mcap, stored, PointFile, PointResult,
};
pub use summary::{
    chain_summaries, summary_csv, ChainSummary, Hysteresis, HysteresisPair, Summary,
};

/// The value of a swept or set parameter: a number, or a name for
/// `friction_law`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum InputValue {
    Number(f64),
    Text(String),
}

impl InputValue {
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            InputValue::Number(v) => Some(*v),
            InputValue::Text(_) => None,
        }
    }
}

impl From<f64> for InputValue {
    fn from(v: f64) -> Self {
        InputValue::Number(v)
    }
}

impl std::fmt::Display for InputValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InputValue::Number(v) => write!(f, "{v}"),
            InputValue::Text(t) => write!(f, "{t}"),
        }
    }
}

/// A point's inputs: `(parameter, value)` in the order of the sweeps.
pub type Inputs = Vec<(String, InputValue)>;

/// Measured transient throughput used for the Slurm time estimate (motor
/// seconds per wall second: 0.15 ms/s, `usm bench`).
pub const TRANSIENT_MOTOR_S_PER_WALL_S: f64 = 0.15e-3;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    Steady,
    Transient,
}

impl Engine {
    pub fn name(self) -> &'static str {
        match self {
            Engine::Steady => "steady",
            Engine::Transient => "transient",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    Points,
    SpeedTorque,
    Resonance,
    /// Transient, speed mode: the swept speeds down then back up, each point
    /// warm-started from the previous one's end (docs/study.md).
    SpeedCycle,
    /// Transient: the swept frequencies down then back up, each point
    /// warm-started from the previous one's end, the drive's phase
    /// continuous (docs/study.md).
    ResonanceSweep,
}

impl Protocol {
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Points => "points",
            Protocol::SpeedTorque => "speed_torque",
            Protocol::Resonance => "resonance",
            Protocol::SpeedCycle => "speed_cycle",
            Protocol::ResonanceSweep => "resonance_sweep",
        }
    }

    /// The parameter a cycle protocol steps down and back up.
    pub fn cycle_parameter(self) -> Option<&'static str> {
        match self {
            Protocol::SpeedCycle => Some("speed_rpm"),
            Protocol::ResonanceSweep => Some("frequency_hz"),
            _ => None,
        }
    }
}

/// resonance_sweep: the rotor turns once its mean speed exceeds this. The
/// seed's rig sees the rotation start "below 1 rpm" (Section 4.3.2); a
/// rotor held by stick creeps at about 1e-5 rpm in the model (the layer's
/// elastic oscillation averaged over the window), one that slips at
/// 0.3 rpm and more just past the threshold.
pub const DEFAULT_START_SPEED_RPM: f64 = 0.1;

/// Defaults of the speed cycle's times (s).
pub const DEFAULT_SETTLE_S: f64 = 2e-3;
pub const DEFAULT_AVERAGE_S: f64 = 1e-3;

/// The speed cycle's times: every point runs `settle_s + average_s` (the
/// first `start_s + average_s`, from the base's own start) and its row is
/// the analysis of the last `average_s`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Cycle {
    pub settle_s: f64,
    pub average_s: f64,
    pub start_s: f64,
    /// The prescribed speed ramps from the previous point's over this long
    /// at the start of a point (a quarter of `settle_s`).
    pub ramp_s: f64,
    /// The values in their order only, without the way back.
    pub one_way: bool,
}

/// One swept parameter with its values.
#[derive(Debug, Clone, Serialize)]
pub struct Sweep {
    pub parameter: String,
    pub values: Vec<InputValue>,
    /// Paired with the sweep before it (`paired = true`): one axis.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub paired: bool,
}

/// One point of the grid: its inputs and its resolved scenario.
#[derive(Debug, Clone)]
pub struct StudyPoint {
    pub index: usize,
    /// `(parameter, value)` in the order of the sweeps.
    pub inputs: Inputs,
    pub scenario: Scenario,
    /// The resolved scenario as TOML (what the key hashes).
    pub toml: String,
    /// FNV-1a 64 of `toml` and the usm version, 16 hex digits (speed
    /// cycle: and the predecessor's key).
    pub key: String,
    /// speed_cycle: "down" or "up".
    pub path: Option<String>,
    /// Cycles: the chain (one cycle per combination of the other sweeps'
    /// values) the point belongs to.
    pub chain: Option<usize>,
    /// speed_cycle: the point this one warm-starts from (its index).
    pub warm_from: Option<usize>,
    /// speed_cycle: the motor time the point starts at and the averaging
    /// window `[from, to]` (s).
    pub start_s: Option<f64>,
    pub window: Option<(f64, f64)>,
}

/// A study: the file, its base and every point.
#[derive(Debug, Clone)]
pub struct Study {
    pub file: PathBuf,
    pub name: String,
    pub description: Option<String>,
    pub engine: Engine,
    pub protocol: Protocol,
    pub stability: bool,
    pub base_label: String,
    pub sweeps: Vec<Sweep>,
    pub points: Vec<StudyPoint>,
    /// speed_cycle's times.
    pub cycle: Option<Cycle>,
    /// Cycles: one chain per combination of the values of the sweeps other
    /// than the cycle's (one chain without them); chains run in parallel.
    pub chains: Vec<Chain>,
    /// resonance_sweep: the start threshold's speed (rpm).
    pub start_speed_rpm: f64,
}

/// One cycle of a study with families: its fixed inputs and its points in
/// the order they run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Chain {
    pub index: usize,
    /// The values of the sweeps other than the cycle's.
    pub inputs: Inputs,
    pub points: Vec<usize>,
}

impl Chain {
    /// "preload_n=150 voltage_v=170", or "" for a study without families.
    pub fn label(&self) -> String {
        self.inputs
            .iter()
            .map(|(n, v)| format!("{n}={v}"))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// The number `parameter` has among a point's inputs.
pub fn input(inputs: &[(String, InputValue)], parameter: &str) -> Option<f64> {
    inputs
        .iter()
        .find(|(n, _)| n == parameter)
        .and_then(|(_, v)| v.as_f64())
}

impl Study {
    /// Wall time per point for a batch scheduler (s): the transient's
    /// duration at the measured throughput, a minute for a steady solve.
    pub fn estimated_point_s(&self) -> f64 {
        match self.engine {
            Engine::Transient => self
                .points
                .iter()
                .map(|p| p.scenario.simulation.duration_s / TRANSIENT_MOTOR_S_PER_WALL_S)
                .fold(0.0, f64::max),
            Engine::Steady => {
                if self.stability {
                    120.0
                } else {
                    60.0
                }
            }
        }
    }
}
