//! Studies (`usm study`): a base scenario, swept parameters forming a grid,
//! one resolved scenario per point, solved by the steady or the transient
//! engine; each point's result is stored under a key of its inputs so an
//! interrupted study resumes.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::model::Model;
use crate::scenario::{LoadMode, Quantity, Scenario, ScenarioError};
use crate::steady::{OperatingPoint, SteadyLoad, SteadyOptions, SteadySolver};

/// Built-in scenarios a study may name as `base`.
pub const BUILT_IN: &[(&str, &str)] = &[
    (
        "usr60-operation",
        include_str!("../../scenarios/usr60-operation.toml"),
    ),
    (
        "usr60-operation-400v",
        include_str!("../../scenarios/usr60-operation-400v.toml"),
    ),
    (
        "usr60-startup",
        include_str!("../../scenarios/usr60-startup.toml"),
    ),
    (
        "usr60-rig-startup",
        include_str!("../../scenarios/usr60-rig-startup.toml"),
    ),
    (
        "usr60-dragging",
        include_str!("../../scenarios/usr60-dragging.toml"),
    ),
    (
        "usr60-frequency-step",
        include_str!("../../scenarios/usr60-frequency-step.toml"),
    ),
    (
        "usr60-full-ring",
        include_str!("../../scenarios/usr60-full-ring.toml"),
    ),
    (
        "usr60-standing-wave",
        include_str!("../../scenarios/usr60-standing-wave.toml"),
    ),
    ("usr60", include_str!("../../scenarios/usr60.toml")),
];

/// Parameters a sweep (or `[set]`) may change.
pub const PARAMETERS: &[&str] = &[
    "frequency_hz",
    "voltage_v",
    "voltage_a_v",
    "voltage_b_v",
    "phase_deg",
    "preload_n",
    "speed_rpm",
    "torque_nm",
    "friction_coefficient",
    "friction_law",
    "interface_roughness_m",
    "layer_relaxation_time_s",
    "layer_shear_stiffness_n_m3",
    "duration_s",
];

/// The values `friction_law` takes (`[friction] law`).
pub const FRICTION_LAWS: &[&str] = &["coulomb", "smoothed", "slip"];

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

/// `[[sweep]]`: `values = [...]` or `from`, `to`, `points`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepSpec {
    parameter: String,
    values: Option<Vec<InputValue>>,
    from: Option<f64>,
    to: Option<f64>,
    points: Option<i64>,
    /// Paired with the sweep before it: as many values, the i-th of each
    /// taken together (one axis of the grid, e.g. a family that keeps a
    /// calibration: each tangential stiffness with its own roughness).
    #[serde(default)]
    paired: bool,
}

/// A study file as read.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    name: Option<String>,
    description: Option<String>,
    base: String,
    engine: Engine,
    #[serde(default = "default_protocol")]
    protocol: Protocol,
    /// Floquet stability of each steady point.
    #[serde(default)]
    stability: bool,
    /// Fixed parameters applied to every point before the sweeps.
    #[serde(default)]
    set: std::collections::BTreeMap<String, InputValue>,
    #[serde(default)]
    sweep: Vec<SweepSpec>,
    /// speed_cycle: settling time of each point (s).
    settle_s: Option<f64>,
    /// speed_cycle: averaging window at the end of each point (s).
    average_s: Option<f64>,
    /// speed_cycle: settling time of the first point, from the base's start (s).
    start_s: Option<f64>,
    /// resonance_sweep: the mean speed above which the rotor counts as
    /// turning, for the start and stop thresholds (rpm).
    start_speed_rpm: Option<f64>,
    /// speed_cycle, resonance_sweep: the values in their order only, without
    /// the way back.
    one_way: Option<bool>,
}

fn default_protocol() -> Protocol {
    Protocol::Points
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

/// Every combination of indices into lists of the given lengths, the first
/// list outermost.
fn grid_picks(lengths: &[usize]) -> Vec<Vec<usize>> {
    let total: usize = lengths.iter().product();
    (0..total)
        .map(|index| {
            let mut rest = index;
            let mut picks = vec![0usize; lengths.len()];
            for (d, &n) in lengths.iter().enumerate().rev() {
                picks[d] = rest % n;
                rest /= n;
            }
            picks
        })
        .collect()
}

/// Every grid point of `sweeps` as one value index per sweep: a sweep paired
/// with the one before it shares its axis (the same index), the others
/// combine, the first axis outermost.
fn sweep_picks(sweeps: &[&Sweep]) -> Vec<Vec<usize>> {
    let mut axis_of = Vec::with_capacity(sweeps.len());
    let mut lengths: Vec<usize> = Vec::new();
    for s in sweeps {
        if !s.paired || lengths.is_empty() {
            lengths.push(s.values.len());
        }
        axis_of.push(lengths.len() - 1);
    }
    grid_picks(&lengths)
        .into_iter()
        .map(|axes| axis_of.iter().map(|&a| axes[a]).collect())
        .collect()
}

/// The number `parameter` has among a point's inputs.
pub fn input(inputs: &[(String, InputValue)], parameter: &str) -> Option<f64> {
    inputs
        .iter()
        .find(|(n, _)| n == parameter)
        .and_then(|(_, v)| v.as_f64())
}

/// FNV-1a, 64 bit: stable across platforms and versions of Rust.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The key of a point: its resolved scenario and this usm version.
pub fn point_key(toml: &str) -> String {
    key_of(toml.to_string())
}

/// The key of a speed-cycle point: its resolved scenario, the key of the
/// point it warm-starts from (none for the first) and this usm version, so
/// a changed earlier point makes every later one new.
pub fn cycle_point_key(toml: &str, protocol: Protocol, predecessor: Option<&str>) -> String {
    key_of(format!(
        "{toml}\n{} after {}",
        protocol.name(),
        predecessor.unwrap_or("the base's start")
    ))
}

fn key_of(mut text: String) -> String {
    text.push_str("\nusm ");
    text.push_str(env!("CARGO_PKG_VERSION"));
    format!("{:016x}", fnv1a64(text.as_bytes()))
}

fn err(origin: &str, e: ScenarioError) -> ScenarioError {
    ScenarioError::new(format!("{origin}: {e}"))
}

/// Sets the value a scenario ends in: the last schedule entry of `q` when
/// there is one (so a start-up procedure is kept), else the initial value.
fn set_final(sc: &mut Scenario, q: Quantity, v: f64, initial: fn(&mut Scenario) -> &mut f64) {
    let last = sc
        .schedule
        .iter_mut()
        .filter(|e| e.quantity == q)
        .max_by(|a, b| a.time_s.total_cmp(&b.time_s));
    match last {
        Some(e) => e.value = v,
        None => *initial(sc) = v,
    }
}

/// Applies one parameter to a scenario.
pub fn apply(sc: &mut Scenario, parameter: &str, value: &InputValue) -> Result<(), String> {
    if parameter == "friction_law" {
        let law = match value {
            InputValue::Text(t) if FRICTION_LAWS.contains(&t.as_str()) => t,
            _ => {
                return Err(format!(
                    "must be one of \"{}\"",
                    FRICTION_LAWS.join("\", \"")
                ))
            }
        };
        sc.friction.law = serde_json::from_value(serde_json::Value::String(law.clone()))
            .map_err(|e| format!("friction_law = \"{law}\": {e}"))?;
        return Ok(());
    }
    let Some(v) = value.as_f64() else {
        return Err("must be a number (only friction_law takes a name)".into());
    };
    match parameter {
        "frequency_hz" => set_final(sc, Quantity::FrequencyHz, v, |s| {
            &mut s.excitation.frequency_hz
        }),
        "voltage_v" => {
            set_final(sc, Quantity::VoltageAV, v, |s| {
                &mut s.excitation.voltage_a_v
            });
            set_final(sc, Quantity::VoltageBV, v, |s| {
                &mut s.excitation.voltage_b_v
            });
        }
        "voltage_a_v" => set_final(sc, Quantity::VoltageAV, v, |s| {
            &mut s.excitation.voltage_a_v
        }),
        "voltage_b_v" => set_final(sc, Quantity::VoltageBV, v, |s| {
            &mut s.excitation.voltage_b_v
        }),
        "phase_deg" => set_final(sc, Quantity::PhaseDeg, v, |s| &mut s.excitation.phase_deg),
        "preload_n" => set_final(sc, Quantity::PreloadN, v, |s| &mut s.preload.force_n),
        "torque_nm" => {
            if sc.load.mode != LoadMode::Torque {
                sc.load.mode = LoadMode::Torque;
                sc.schedule.retain(|e| e.quantity != Quantity::SpeedRpm);
            }
            set_final(sc, Quantity::LoadTorqueNm, v, |s| &mut s.load.torque_nm);
        }
        "speed_rpm" => {
            if sc.load.mode != LoadMode::Speed {
                sc.load.mode = LoadMode::Speed;
                sc.schedule.retain(|e| e.quantity != Quantity::LoadTorqueNm);
            }
            set_final(sc, Quantity::SpeedRpm, v, |s| &mut s.load.speed_rpm);
        }
        "friction_coefficient" => {
            // The coefficient of every law: Coulomb's static and kinetic, the smoothed law's mu0.
            sc.friction.mu_static = v;
            sc.friction.mu_kinetic = v;
            sc.friction.mu0 = v;
        }
        "duration_s" => sc.simulation.duration_s = v,
        // Validated with the other motor parameters when the point's model is built.
        "interface_roughness_m" => sc.motor.interface_roughness_m = Some(v),
        "layer_relaxation_time_s" => sc.motor.layer_relaxation_time_s = Some(v),
        "layer_shear_stiffness_n_m3" => sc.overrides.layer_shear_stiffness_n_m3 = Some(v),
        other => {
            return Err(format!(
                "\"{other}\": must be one of {}",
                PARAMETERS.join(", ")
            ))
        }
    }
    Ok(())
}

fn resolve_base(base: &str, study_dir: &Path) -> Result<(Scenario, String), ScenarioError> {
    let path = study_dir.join(base);
    if path.is_file() {
        return Ok((Scenario::from_file(&path)?, path.display().to_string()));
    }
    let name = base.trim_end_matches(".toml");
    if let Some((n, text)) = BUILT_IN.iter().find(|(n, _)| *n == name) {
        let origin = format!("built-in {n}");
        return Ok((Scenario::from_toml_str(text, &origin)?, origin));
    }
    let names: Vec<&str> = BUILT_IN.iter().map(|(n, _)| *n).collect();
    Err(ScenarioError::field(
        "base",
        format!("\"{base}\""),
        &format!(
            "a scenario file (relative to the study file; {} does not exist) or a built-in name: {}",
            path.display(),
            names.join(", ")
        ),
    ))
}

fn sweep_values(k: usize, s: &SweepSpec) -> Result<Vec<InputValue>, ScenarioError> {
    let field = |f: &str| format!("sweep[{k}].{f}");
    let values = match (&s.values, s.from, s.to, s.points) {
        (Some(v), None, None, None) => {
            if v.is_empty() {
                return Err(ScenarioError::field(
                    &field("values"),
                    "[]",
                    "a non-empty list of numbers",
                ));
            }
            v.clone()
        }
        (None, Some(_), Some(_), Some(_)) if s.parameter == "friction_law" => {
            return Err(ScenarioError::new(format!(
                "sweep[{k}] (friction_law): must give values = [...], names of laws ({})",
                FRICTION_LAWS.join(", ")
            )))
        }
        (None, Some(a), Some(b), Some(n)) => {
            if n < 1 {
                return Err(ScenarioError::field(&field("points"), n, "an integer >= 1"));
            }
            let n = n as usize;
            if n == 1 {
                vec![a.into()]
            } else {
                // Rounded to 12 digits, so 0.05 is 0.05 in the tables, not 0.049999999999999996.
                (0..n)
                    .map(|i| {
                        let v = a + (b - a) * i as f64 / (n - 1) as f64;
                        format!("{v:.11e}").parse::<f64>().unwrap_or(v).into()
                    })
                    .collect()
            }
        }
        _ => {
            return Err(ScenarioError::new(format!(
                "sweep[{k}] ({}): must give either values = [...] or all of from, to, points",
                s.parameter
            )))
        }
    };
    let laws = s.parameter == "friction_law";
    for (i, v) in values.iter().enumerate() {
        let ok = match v {
            InputValue::Number(x) => !laws && x.is_finite(),
            InputValue::Text(t) => laws && FRICTION_LAWS.contains(&t.as_str()),
        };
        if !ok {
            let shown = match v {
                InputValue::Number(x) => x.to_string(),
                InputValue::Text(t) => format!("\"{t}\""),
            };
            let allowed = if laws {
                format!("one of \"{}\"", FRICTION_LAWS.join("\", \""))
            } else {
                "a finite number".into()
            };
            return Err(ScenarioError::field(
                &format!("sweep[{k}].values[{i}]"),
                shown,
                &allowed,
            ));
        }
    }
    Ok(values)
}

/// speed_cycle's checks and times; `None` for the other protocols (which
/// must not give the cycle's keys).
fn cycle_times(spec: &StudyFile, sweeps: &[Sweep]) -> Result<Option<Cycle>, ScenarioError> {
    let keys = [
        ("settle_s", spec.settle_s),
        ("average_s", spec.average_s),
        ("start_s", spec.start_s),
    ];
    if let Some(v) = spec.start_speed_rpm {
        if spec.protocol != Protocol::ResonanceSweep {
            return Err(ScenarioError::field(
                "start_speed_rpm",
                v,
                &format!(
                    "given only with protocol = \"resonance_sweep\" (protocol = \"{}\")",
                    spec.protocol.name()
                ),
            ));
        }
        if !(v.is_finite() && v > 0.0) {
            return Err(ScenarioError::field(
                "start_speed_rpm",
                v,
                "a finite speed > 0 (rpm)",
            ));
        }
    }
    let Some(parameter) = spec.protocol.cycle_parameter() else {
        if let Some(v) = spec.one_way {
            return Err(ScenarioError::field(
                "one_way",
                v,
                &format!(
                    "given only with protocol = \"speed_cycle\" or \"resonance_sweep\" (protocol = \"{}\")",
                    spec.protocol.name()
                ),
            ));
        }
        if let Some((k, Some(v))) = keys.iter().find(|(_, v)| v.is_some()) {
            return Err(ScenarioError::field(
                k,
                v,
                &format!(
                    "given only with protocol = \"speed_cycle\" or \"resonance_sweep\" (protocol = \"{}\")",
                    spec.protocol.name()
                ),
            ));
        }
        return Ok(None);
    };
    let protocol = format!("\"{}\"", spec.protocol.name());
    if spec.engine == Engine::Steady {
        // Steady points are states, not runs: no times to settle or average.
        if let Some((k, Some(v))) = keys.iter().find(|(_, v)| v.is_some()) {
            return Err(ScenarioError::field(
                k,
                v,
                &format!(
                    "given only with engine = \"transient\" (engine = \"steady\": each point of {protocol} is a steady state, warm-started from the previous one's)"
                ),
            ));
        }
    }
    let given: Vec<&str> = sweeps.iter().map(|s| s.parameter.as_str()).collect();
    let Some(k) = given.iter().position(|p| *p == parameter) else {
        return Err(ScenarioError::field(
            "protocol",
            &protocol,
            &format!(
                "used with a [[sweep]] of {parameter} (swept: [{}])",
                given.join(", ")
            ),
        ));
    };
    // The other sweeps make families: one cycle per combination.
    let excluded: &[&str] = if spec.protocol == Protocol::SpeedCycle {
        &["duration_s", "torque_nm"]
    } else {
        &["duration_s"]
    };
    if let Some(j) = given.iter().position(|p| excluded.contains(p)) {
        return Err(ScenarioError::field(
            &format!("sweep[{j}].parameter"),
            format!("\"{}\"", given[j]),
            &format!(
                "a family parameter other than {} with protocol = {protocol} (one cycle of {parameter} per combination of the other sweeps)",
                excluded.join(" and ")
            ),
        ));
    }
    let v: Vec<f64> = sweeps[k]
        .values
        .iter()
        .filter_map(InputValue::as_f64)
        .collect();
    if v.len() >= 2 {
        let descending = v[1] < v[0];
        if let Some(i) = (1..v.len()).find(|&i| (v[i] < v[i - 1]) != descending || v[i] == v[i - 1])
        {
            return Err(ScenarioError::field(
                &format!("sweep[{k}].values[{i}]"),
                v[i],
                &format!(
                    "{} the value before it ({}): {}'s values run one way, from high to low (down, then back up) or from low to high (up, then back down)",
                    if descending { "below" } else { "above" },
                    v[i - 1],
                    spec.protocol.name()
                ),
            ));
        }
    }
    if spec.set.contains_key("duration_s") {
        return Err(ScenarioError::field(
            "set.duration_s",
            &spec.set["duration_s"],
            &format!("not set with protocol = {protocol} (a point runs settle_s + average_s)"),
        ));
    }
    for (k, v) in keys {
        if let Some(x) = v {
            if !(x.is_finite() && x > 0.0) {
                return Err(ScenarioError::field(k, x, "a finite time > 0 (s)"));
            }
        }
    }
    let settle_s = spec.settle_s.unwrap_or(DEFAULT_SETTLE_S);
    Ok(Some(Cycle {
        settle_s,
        average_s: spec.average_s.unwrap_or(DEFAULT_AVERAGE_S),
        start_s: spec.start_s.unwrap_or(settle_s),
        ramp_s: 0.25 * settle_s,
        one_way: spec.one_way.unwrap_or(false),
    }))
}

/// A cycle's points: the `values` in their order (high to low: "down";
/// low to high: "up"), then back without repeating the last (unless
/// `one_way`). The first
/// point is the base with the first value (speed_cycle: switched to speed
/// mode), from the base's own start; every later point continues the
/// previous one's run (its motor time and state), the value ramping from
/// the previous one to its own over `ramp_s`. resonance_sweep: a point's
/// scenario is its predecessor's with one more frequency ramp, so the
/// drive's phase, the integral of the frequency from t = 0, continues
/// exactly across the warm start. `family` holds the chain's other inputs
/// (already applied to `fixed`) with the cycle's in its sweep position
/// `at`; the points are numbered from `first_index`.
#[allow(clippy::too_many_arguments)]
fn cycle_points(
    fixed: &Scenario,
    protocol: Protocol,
    values: &[f64],
    c: &Cycle,
    family: &[(String, InputValue)],
    at: usize,
    chain: usize,
    first_index: usize,
) -> Result<Vec<StudyPoint>, ScenarioError> {
    let parameter = protocol.cycle_parameter().expect("a cycle protocol");
    let n = values.len();
    let (out, back) = if n >= 2 && values[1] > values[0] {
        ("up", "down")
    } else {
        ("down", "up")
    };
    let order: Vec<(f64, &str)> = values
        .iter()
        .map(|&v| (v, out))
        .chain(
            values[..if c.one_way { 0 } else { n - 1 }]
                .iter()
                .rev()
                .map(|&v| (v, back)),
        )
        .collect();
    let mut points: Vec<StudyPoint> = Vec::with_capacity(order.len());
    let mut t0 = 0.0;
    for (k, &(value, path)) in order.iter().enumerate() {
        let index = first_index + k;
        let mut sc = match points.last() {
            Some(prev) if protocol == Protocol::ResonanceSweep => prev.scenario.clone(),
            _ => fixed.clone(),
        };
        let duration = if k == 0 {
            apply(&mut sc, parameter, &value.into()).expect("a parameter");
            c.start_s + c.average_s
        } else {
            let prev = &points[k - 1];
            t0 = prev.window.expect("a cycle point").1;
            let quantity = if protocol == Protocol::SpeedCycle {
                apply(&mut sc, parameter, &value.into()).expect("a parameter");
                sc.schedule.retain(|e| e.quantity != Quantity::SpeedRpm);
                sc.load.speed_rpm = order[k - 1].0;
                Quantity::SpeedRpm
            } else {
                Quantity::FrequencyHz
            };
            sc.schedule.push(crate::scenario::ScheduleEntry {
                time_s: t0,
                quantity,
                value,
                ramp_s: c.ramp_s,
            });
            c.settle_s + c.average_s
        };
        sc.simulation.duration_s = duration;
        // As the run computes its end: start plus duration.
        let t_end = t0 + duration;
        let window_from = t_end - c.average_s;
        let mut inputs = family.to_vec();
        inputs.insert(at, (parameter.to_string(), value.into()));
        let what = inputs
            .iter()
            .map(|(p, v)| format!("{p} = {v}"))
            .collect::<Vec<_>>()
            .join(", ");
        let at_point = format!("point {index} ({what}, {path})");
        sc.validate()
            .map_err(|e| ScenarioError::new(format!("{at_point}: {e}")))?;
        // The window must hold whole periods (two at least) of the drive there.
        let f = crate::sim::system::drive_from_scenario(&sc)
            .0
            .frequency_hz
            .value(window_from)
            .min(OperatingPoint::from_scenario(&sc).frequency_hz);
        if c.average_s * f < 2.0 {
            return Err(ScenarioError::field(
                "average_s",
                c.average_s,
                &format!(
                    "at least two excitation periods ({:e} s at {f} Hz)",
                    2.0 / f
                ),
            ));
        }
        let toml = sc.to_toml_string();
        let key = cycle_point_key(&toml, protocol, points.last().map(|p| p.key.as_str()));
        points.push(StudyPoint {
            index,
            inputs,
            scenario: sc,
            toml,
            key,
            path: Some(path.into()),
            chain: Some(chain),
            warm_from: k.checked_sub(1).map(|j| first_index + j),
            start_s: Some(t0),
            window: Some((window_from, t_end)),
        });
    }
    Ok(points)
}

impl Study {
    /// Reads a study file and resolves every point.
    pub fn from_file(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            ScenarioError::new(format!("cannot read study file {}: {e}", path.display()))
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_toml_str(&text, &path.display().to_string(), dir, path)
    }

    /// Parses a study; `dir` is where a relative `base` is looked up.
    pub fn from_toml_str(
        text: &str,
        origin: &str,
        dir: &Path,
        file: &Path,
    ) -> Result<Self, ScenarioError> {
        let spec: StudyFile = toml::from_str(text).map_err(|e| {
            let start = e.span().map_or(0, |s| s.start.min(text.len()));
            let line = text[..start].matches('\n').count() + 1;
            // The `key = value` line the error is on names the field.
            let at = text
                .lines()
                .nth(line - 1)
                .map(str::trim)
                .filter(|l| l.contains('=') && l.len() < 120)
                .map(|l| format!("{l}: "))
                .unwrap_or_default();
            ScenarioError::new(format!(
                "{origin}:{line}: {at}{}",
                e.message().replace('\n', " ")
            ))
        })?;
        let (base, base_label) = resolve_base(&spec.base, dir).map_err(|e| err(origin, e))?;
        if spec.stability && spec.engine != Engine::Steady {
            return Err(err(
                origin,
                ScenarioError::field("stability", "true", "false with engine = \"transient\" (the Floquet analysis is of steady states; use engine = \"steady\")"),
            ));
        }
        let mut sweeps = Vec::new();
        for (k, s) in spec.sweep.iter().enumerate() {
            if !PARAMETERS.contains(&s.parameter.as_str()) {
                return Err(err(
                    origin,
                    ScenarioError::field(
                        &format!("sweep[{k}].parameter"),
                        format!("\"{}\"", s.parameter),
                        &format!("one of {}", PARAMETERS.join(", ")),
                    ),
                ));
            }
            if sweeps.iter().any(|w: &Sweep| w.parameter == s.parameter) {
                return Err(err(
                    origin,
                    ScenarioError::field(
                        &format!("sweep[{k}].parameter"),
                        format!("\"{}\"", s.parameter),
                        "a parameter not swept already (one sweep per parameter)",
                    ),
                ));
            }
            let values = sweep_values(k, s).map_err(|e| err(origin, e))?;
            if s.paired {
                let refused = |allowed: &str| {
                    err(
                        origin,
                        ScenarioError::field(&format!("sweep[{k}].paired"), "true", allowed),
                    )
                };
                let Some(before) = sweeps.last() else {
                    return Err(refused(
                        "false on the first sweep (a sweep pairs with the one before it)",
                    ));
                };
                if before.values.len() != values.len() {
                    return Err(refused(&format!(
                        "a sweep with as many values as the one before it ({}: {} values; {}: {})",
                        before.parameter,
                        before.values.len(),
                        s.parameter,
                        values.len()
                    )));
                }
                if let Some(c) = spec.protocol.cycle_parameter() {
                    if before.parameter == c || s.parameter == c {
                        return Err(refused(&format!(
                            "false where {c}, the cycle's parameter, is one of the pair"
                        )));
                    }
                }
            }
            sweeps.push(Sweep {
                parameter: s.parameter.clone(),
                values,
                paired: s.paired,
            });
        }
        let swept = |p: &str| sweeps.iter().any(|s| s.parameter == p);
        if swept("speed_rpm") && swept("torque_nm") {
            return Err(err(
                origin,
                ScenarioError::new(
                    "sweep: speed_rpm and torque_nm are both swept; the load is one or the other",
                ),
            ));
        }
        match spec.protocol {
            Protocol::SpeedTorque if !(swept("speed_rpm") || swept("torque_nm")) => {
                return Err(err(
                    origin,
                    ScenarioError::field(
                        "protocol",
                        "\"speed_torque\"",
                        "used with a sweep of speed_rpm or torque_nm",
                    ),
                ))
            }
            Protocol::Resonance if !swept("frequency_hz") => {
                return Err(err(
                    origin,
                    ScenarioError::field(
                        "protocol",
                        "\"resonance\"",
                        "used with a sweep of frequency_hz",
                    ),
                ))
            }
            _ => {}
        }
        let cycle = cycle_times(&spec, &sweeps).map_err(|e| err(origin, e))?;
        if sweeps.is_empty() {
            return Err(err(
                origin,
                ScenarioError::field("sweep", "[]", "at least one [[sweep]]"),
            ));
        }
        let mut fixed = base.clone();
        for (p, v) in &spec.set {
            apply(&mut fixed, p, v)
                .map_err(|m| err(origin, ScenarioError::new(format!("set.{p} = {v}: {m}"))))?;
        }
        let name = spec.name.clone().unwrap_or_else(|| {
            file.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "study".into())
        });
        let start_speed_rpm = spec.start_speed_rpm.unwrap_or(DEFAULT_START_SPEED_RPM);
        if let Some(c) = cycle {
            let parameter = spec.protocol.cycle_parameter().expect("a cycle");
            let at = sweeps
                .iter()
                .position(|s| s.parameter == parameter)
                .expect("checked by cycle_times");
            let families: Vec<&Sweep> =
                sweeps.iter().filter(|s| s.parameter != parameter).collect();
            let mut points: Vec<StudyPoint> = Vec::new();
            let mut chains = Vec::new();
            for (chain, picks) in sweep_picks(&families).into_iter().enumerate() {
                let mut sc = fixed.clone();
                let mut family = Vec::new();
                for (s, &i) in families.iter().zip(&picks) {
                    let v = s.values[i].clone();
                    apply(&mut sc, &s.parameter, &v).expect("parameter checked");
                    family.push((s.parameter.clone(), v));
                }
                let first = points.len();
                let mut these = cycle_points(
                    &sc,
                    spec.protocol,
                    &sweeps[at]
                        .values
                        .iter()
                        .filter_map(InputValue::as_f64)
                        .collect::<Vec<f64>>(),
                    &c,
                    &family,
                    at,
                    chain,
                    first,
                )
                .map_err(|e| err(origin, e))?;
                if spec.engine == Engine::Steady {
                    for p in &these {
                        OperatingPoint::from_scenario(&p.scenario)
                            .validate()
                            .map_err(|e| {
                                err(
                                    origin,
                                    ScenarioError::new(format!("point {}: {e}", p.index)),
                                )
                            })?;
                    }
                }
                chains.push(Chain {
                    index: chain,
                    inputs: family,
                    points: (first..first + these.len()).collect(),
                });
                points.append(&mut these);
            }
            return Ok(Self {
                file: file.to_path_buf(),
                name,
                description: spec.description,
                engine: spec.engine,
                protocol: spec.protocol,
                stability: spec.stability,
                base_label,
                sweeps,
                points,
                cycle,
                chains,
                start_speed_rpm,
            });
        }
        // The grid: the first sweep outermost.
        let all: Vec<&Sweep> = sweeps.iter().collect();
        let grid = sweep_picks(&all);
        let mut points = Vec::with_capacity(grid.len());
        for (index, picks) in grid.into_iter().enumerate() {
            let mut sc = fixed.clone();
            let mut inputs = Vec::new();
            for (d, s) in sweeps.iter().enumerate() {
                let v = s.values[picks[d]].clone();
                apply(&mut sc, &s.parameter, &v).expect("parameter checked");
                inputs.push((s.parameter.clone(), v));
            }
            let at = || {
                inputs
                    .iter()
                    .map(|(p, v)| format!("{p} = {v}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            sc.validate().map_err(|e| {
                err(
                    origin,
                    ScenarioError::new(format!("point {index} ({}): {e}", at())),
                )
            })?;
            if spec.engine == Engine::Steady {
                OperatingPoint::from_scenario(&sc).validate().map_err(|e| {
                    err(
                        origin,
                        ScenarioError::new(format!("point {index} ({}): {e}", at())),
                    )
                })?;
            }
            let toml = sc.to_toml_string();
            points.push(StudyPoint {
                index,
                key: point_key(&toml),
                inputs,
                scenario: sc,
                toml,
                path: None,
                chain: None,
                warm_from: None,
                start_s: None,
                window: None,
            });
        }
        Ok(Self {
            file: file.to_path_buf(),
            name,
            description: spec.description,
            engine: spec.engine,
            protocol: spec.protocol,
            stability: spec.stability,
            base_label,
            sweeps,
            points,
            cycle: None,
            chains: Vec::new(),
            start_speed_rpm,
        })
    }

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

/// A point's results (the row of the summary). Fields a point's engine
/// does not give are `None`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    pub index: usize,
    pub key: String,
    pub inputs: Inputs,
    /// "ok" or "failed".
    pub status: String,
    pub error: Option<String>,
    pub speed_rpm: Option<f64>,
    pub speed_std_rpm: Option<f64>,
    pub torque_nm: Option<f64>,
    pub torque_std_nm: Option<f64>,
    pub operating_amplitude_m: Option<f64>,
    pub current_amplitude_a: Option<f64>,
    pub input_power_w: Option<f64>,
    pub output_power_w: Option<f64>,
    pub efficiency: Option<f64>,
    pub stable: Option<bool>,
    pub largest_growth_rate_per_s: Option<f64>,
    /// Steady: the fraction of the wavelength in contact (the Floquet
    /// analysis finds the sub-harmonic pairs stable above about 0.4,
    /// docs/instabilities.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact_fraction: Option<f64>,
    /// Transient: start of the window the means are taken over (s).
    pub window_from_s: Option<f64>,
    /// speed_cycle: "down" or "up" (the row's index is its place in the cycle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    /// Cycles: the chain of the row (`Summary::chains`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chain: Option<usize>,
    /// speed_cycle: end of the averaging window (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_to_s: Option<f64>,
    /// speed_cycle: reactive power of the two electrodes (var).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reactive_power_var: Option<f64>,
    /// speed_cycle: the analysis' beating verdict and modulation depth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beating_verdict: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beating_depth: Option<f64>,
    /// speed_cycle: harmonics that grow and are not of the driven family.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub growing_harmonics: Option<usize>,
    /// speed_cycle: the strongest squeal component, if any (source,
    /// frequency, level re its source's main peak).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub squeal_source: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub squeal_hz: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub squeal_db: Option<f64>,
    /// Transient: whether speed, torque and operating amplitude all settled
    /// by the analysis' criterion (`usm analyze`: the per-period means stay
    /// within its band to the end) over the whole point, and how long after
    /// the point's start the last of them did (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settled: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_time_s: Option<f64>,
    /// Electrode A's fundamental admittance `|I1|/|V1|` (S) and its phase
    /// (deg, seed 2.98), with B driven as the scenario says: every steady
    /// point and the transient's cycles (in the summary CSV for the
    /// resonance protocols).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub admittance_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub admittance_phase_deg: Option<f64>,
    /// Steady cycles: Newton from the previous point's state found no state
    /// here, so the point was solved as a single point (cold): the state
    /// left the branch it was on, as a quasi-static sweep jumps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jumped: Option<bool>,
}

/// What `points/<key>.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PointFile {
    pub usm_version: String,
    pub engine: Engine,
    pub wall_s: f64,
    pub result: PointResult,
    pub scenario_toml: String,
    /// Steady cycles: the point's state (the solver's unknowns), which the
    /// next point of the cycle starts its Newton iteration from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steady_unknowns: Option<Vec<f64>>,
}

impl PointFile {
    /// The file of a point that failed or could not run, with why (not
    /// stored: nothing ran).
    pub fn not_run(engine: Engine, p: &StudyPoint, e: String) -> Self {
        Self {
            usm_version: env!("CARGO_PKG_VERSION").into(),
            engine,
            wall_s: 0.0,
            result: PointResult::failed(p, e),
            scenario_toml: p.toml.clone(),
            steady_unknowns: None,
        }
    }
}

impl PointResult {
    fn empty(p: &StudyPoint) -> Self {
        Self {
            index: p.index,
            key: p.key.clone(),
            inputs: p.inputs.clone(),
            status: "ok".into(),
            error: None,
            speed_rpm: None,
            speed_std_rpm: None,
            torque_nm: None,
            torque_std_nm: None,
            operating_amplitude_m: None,
            current_amplitude_a: None,
            input_power_w: None,
            output_power_w: None,
            efficiency: None,
            stable: None,
            largest_growth_rate_per_s: None,
            contact_fraction: None,
            window_from_s: None,
            path: p.path.clone(),
            chain: p.chain,
            window_to_s: None,
            reactive_power_var: None,
            beating_verdict: None,
            beating_depth: None,
            growing_harmonics: None,
            squeal_source: None,
            squeal_hz: None,
            squeal_db: None,
            admittance_s: None,
            admittance_phase_deg: None,
            settled: None,
            settle_time_s: None,
            jumped: None,
        }
    }

    /// The row of a point that failed (or could not run) with why.
    pub fn failed(p: &StudyPoint, e: String) -> Self {
        Self {
            status: "failed".into(),
            error: Some(e),
            ..Self::empty(p)
        }
    }
}

/// Where a point's files go.
pub fn point_json(out: &Path, p: &StudyPoint) -> PathBuf {
    out.join("points").join(format!("{}.json", p.key))
}

pub fn point_mcap(out: &Path, p: &StudyPoint) -> PathBuf {
    out.join("points").join(format!("{}.mcap", p.key))
}

/// The stored result of a point, if it exists and is for the same inputs.
pub fn stored(out: &Path, p: &StudyPoint) -> Option<PointFile> {
    let text = std::fs::read_to_string(point_json(out, p)).ok()?;
    let f: PointFile = serde_json::from_str(&text).ok()?;
    (f.scenario_toml == p.toml && f.usm_version == env!("CARGO_PKG_VERSION")).then_some(f)
}

/// The window of a transient's means: the last 20 % of the run, at least
/// two excitation periods (the analysis needs whole periods).
pub fn transient_window_from_s(sc: &Scenario) -> f64 {
    let t = sc.simulation.duration_s;
    let f_final = OperatingPoint::from_scenario(sc).frequency_hz;
    let f = sc.excitation.frequency_hz.min(f_final);
    (0.8 * t).min(t - 2.0 / f).max(0.0)
}

/// The checkpoint a speed-cycle point starts from: the end of its
/// predecessor's recording, which must be where this point starts. An error
/// here is not a result of the point's inputs (the predecessor's file is
/// missing or foreign), so it is not stored.
pub fn cycle_warm_start(
    study: &Study,
    p: &StudyPoint,
    out: &Path,
) -> Result<Option<crate::sim::run::Checkpoint>, String> {
    let Some(k) = p.warm_from else {
        return Ok(None);
    };
    let prev = &study.points[k];
    let file = point_mcap(out, prev);
    let c = crate::sim::run::read_checkpoint(&file, None).map_err(|e| {
        format!(
            "point {} warm-starts from point {k}'s end: {e} (point {k} must have run with its recording kept; to run it again delete {})",
            p.index,
            point_json(out, prev).display()
        )
    })?;
    let start = p.start_s.expect("a cycle point");
    if (c.t_s - start).abs() > 1e-12 * start.abs().max(1e-9) {
        return Err(format!(
            "point {} warm-starts from point {k}'s end at t = {start:e} s, but {} ends at {:e} s (delete it to rerun point {k})",
            p.index,
            file.display(),
            c.t_s
        ));
    }
    Ok(Some(c))
}

/// The state a steady cycle's point starts from: its predecessor's, from
/// its stored result, with the cycle parameter's value there (an error,
/// not stored, when that is missing).
fn steady_warm_start(
    study: &Study,
    p: &StudyPoint,
    out: &Path,
) -> Result<Option<(Vec<f64>, f64)>, String> {
    let Some(k) = p.warm_from else {
        return Ok(None);
    };
    let prev = &study.points[k];
    let from = study
        .protocol
        .cycle_parameter()
        .and_then(|c| input(&prev.inputs, c))
        .expect("a cycle point");
    match stored(out, prev).and_then(|f| f.steady_unknowns) {
        Some(u) => Ok(Some((u, from))),
        None => Err(format!(
            "point {} starts from point {k}'s steady state, which {} does not hold (run point {k} first; to run it again delete that file)",
            p.index,
            point_json(out, prev).display()
        )),
    }
}

fn transient(
    p: &StudyPoint,
    out: &Path,
    warm_start: Option<crate::sim::run::Checkpoint>,
) -> Result<PointResult, String> {
    let model = Model::build(&p.scenario).map_err(|e| e.to_string())?;
    let mut options = crate::sim::RunOptions::from_model(&model);
    options.show_progress = false;
    if let Some(c) = &warm_start {
        c.compatible(&model, options.layer_points)?;
    }
    options.warm_start = warm_start;
    let path = point_mcap(out, p);
    let summary = crate::sim::run(&model, &options, &path)?;
    if summary.status != "completed" {
        return Err(format!(
            "run {}: {} ({})",
            summary.status,
            summary.reason.unwrap_or_default(),
            path.display()
        ));
    }
    let (from, to) = match p.window {
        Some((a, b)) => (a, Some(b)),
        None => (transient_window_from_s(&p.scenario), None),
    };
    let report = crate::analysis::analyze(
        &path,
        &crate::analysis::AnalysisOptions {
            from_s: Some(from),
            to_s: to,
            ..Default::default()
        },
    )?;
    // Settling over the whole point, not only the window of the means.
    let start = p.start_s.unwrap_or(0.0);
    let whole = crate::analysis::analyze(
        &path,
        &crate::analysis::AnalysisOptions {
            from_s: Some(start),
            to_s: to,
            ..Default::default()
        },
    )?;
    // The quantities the load leaves free: under a load torque the speed
    // (the mean contact torque equals the load once it settles; at no load
    // the torque's per-period mean ripples far outside the criterion's band
    // of 1e-5 N m), under a prescribed speed the torque; and the amplitude.
    let free = match p.scenario.load.mode {
        LoadMode::Torque => "speed",
        LoadMode::Speed => "torque",
    };
    let checked: Vec<&crate::analysis::Settling> = whole
        .settling
        .iter()
        .filter(|s| s.quantity == free || s.quantity == "operating amplitude")
        .collect();
    let settled = checked.iter().all(|s| s.settled);
    let settle_time_s = settled.then(|| {
        checked
            .iter()
            .filter_map(|s| s.from_s)
            .fold(start, f64::max)
            - start
    });
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let currents: Vec<f64> = report
        .electrodes
        .iter()
        .map(|e| e.current_amplitude_a)
        .collect();
    let mut cycle = PointResult::empty(p);
    if p.window.is_some() {
        let squeal = report
            .squeal
            .iter()
            .max_by(|a, b| a.level_db.total_cmp(&b.level_db));
        cycle = PointResult {
            window_to_s: to,
            reactive_power_var: Some(report.reactive_power_var),
            beating_verdict: Some(report.beating.verdict.clone()),
            beating_depth: Some(report.beating.modulation_depth),
            growing_harmonics: Some(
                report
                    .harmonics
                    .iter()
                    .filter(|h| h.grows && !h.driven)
                    .count(),
            ),
            squeal_source: squeal.map(|c| c.sources.join(", ")),
            squeal_hz: squeal.map(|c| c.frequency_hz),
            squeal_db: squeal.map(|c| c.level_db),
            admittance_s: report.electrodes.first().map(|e| e.admittance_s),
            admittance_phase_deg: report.electrodes.first().map(|e| e.admittance_phase_deg),
            ..cycle
        };
    }
    Ok(PointResult {
        speed_rpm: Some(report.mean_speed_rpm),
        speed_std_rpm: Some(report.speed_std_rpm),
        torque_nm: Some(report.mean_torque_nm),
        torque_std_nm: Some(report.torque_std_nm),
        operating_amplitude_m: Some(mean(&report.envelope_m)),
        current_amplitude_a: Some(mean(&currents)),
        input_power_w: Some(report.input_power_w),
        output_power_w: Some(report.output_power_w),
        efficiency: Some(report.efficiency),
        window_from_s: Some(from),
        settled: Some(settled),
        settle_time_s,
        ..cycle
    })
}

/// Where a steady cycle's point starts: the previous point's state and
/// the value of the cycle's parameter there.
pub struct SteadyStart<'a> {
    pub unknowns: &'a [f64],
    pub parameter: crate::steady::continuation::Parameter,
    pub from: f64,
}

/// Follows the branch of `start`'s state from its parameter value to
/// `op`'s by continuation (at most 50 Hz or 5 rpm a step): the state there,
/// `Ok(None)` when the branch turns back first (a fold: the quasi-static
/// sweep jumps), an error when the branch cannot be followed (so the
/// point is not taken from another branch).
fn follow_branch(
    solver: &mut SteadySolver,
    op: &OperatingPoint,
    start: &SteadyStart,
) -> Result<Option<crate::steady::SteadyState>, String> {
    use crate::steady::continuation::{ContinuationOptions, Parameter};
    let end = match (start.parameter, op.load) {
        (Parameter::FrequencyHz, _) => op.frequency_hz,
        (Parameter::SpeedRpm, SteadyLoad::Speed { speed_rpm }) => speed_rpm,
        (Parameter::SpeedRpm, SteadyLoad::Torque { .. }) => {
            return Err("a speed cycle's point under a load torque".into())
        }
    };
    let step = match start.parameter {
        Parameter::FrequencyHz => 50.0,
        Parameter::SpeedRpm => 5.0,
    };
    let points = 2 + ((end - start.from).abs() / step).ceil() as usize;
    let o = ContinuationOptions {
        parameter: start.parameter,
        start: start.from,
        end,
        points,
        // Near a fold the steps shrink a lot (measured: about 200 steps
        // over the last 300 Hz before the rig's fold).
        max_steps: 200 * points,
        corrector_iterations: 15,
        max_turning_points: 1,
    };
    let from_op = start.parameter.apply(op, start.from);
    let branch = match solver.continuation(&from_op, &o, Some(start.unknowns)) {
        Ok(b) => b,
        // Not followed: Newton straight from the previous state, a
        // natural continuation step.
        Err(e) => {
            return solver.solve(op, Some(start.unknowns)).map(Some).map_err(|f| {
                format!("the branch of the previous point's state could not be followed here: {e}; Newton from that state: {f}")
            })
        }
    };
    // The branch up to its first turning point: a step across `end` there
    // means the branch reaches this point (an arclength step may overshoot
    // to a fold just beyond it before turning back).
    let before = branch
        .turning_points
        .first()
        .map_or(branch.points.len(), |&k| k + 1);
    let reached = branch.points[..before].windows(2).find_map(|w| {
        let (a, b) = (w[0].parameter - end, w[1].parameter - end);
        (a * b <= 0.0).then(|| if a.abs() <= b.abs() { &w[0] } else { &w[1] })
    });
    match (reached, branch.turning_points.is_empty()) {
        (Some(p), _) => solver
            .solve(op, Some(&p.unknowns))
            .map(Some)
            .map_err(|e| e.to_string()),
        (None, false) => Ok(None),
        (None, true) => Err(format!(
            "the branch of the previous point's state ends short of this point: {}",
            branch
                .end_error
                .as_deref()
                .unwrap_or("the continuation's step limit")
        )),
    }
}

/// A steady point: along the branch of a steady cycle's previous state
/// when it reaches this point, else cold as a single point (the state
/// jumped); the result and the state's unknowns.
fn steady(
    p: &StudyPoint,
    stability: bool,
    start: Option<SteadyStart>,
) -> Result<(PointResult, Vec<f64>), String> {
    let model = Model::build(&p.scenario).map_err(|e| e.to_string())?;
    let op = OperatingPoint::from_scenario(&p.scenario);
    let mut solver =
        SteadySolver::new(&model, SteadyOptions::default()).map_err(|e| e.to_string())?;
    let warm = match &start {
        Some(s) => follow_branch(&mut solver, &op, s)?,
        None => None,
    };
    let jumped = start.as_ref().map(|_| warm.is_none());
    let st = match (warm, op.load) {
        (Some(st), _) => Ok(st),
        // Cold start, as `usm steady` finds a single point.
        (None, SteadyLoad::Torque { .. }) => solver.solve_swept_down(&op, 5e3),
        // A prescribed speed swept down in frequency can land on the rig-driven
        // low-amplitude branch (measured: -1.42 N m at 200 rpm on
        // usr60-operation-400v); as `usm steady --sweep-speed` does, start at no
        // load and continue in speed to the target.
        (None, SteadyLoad::Speed { speed_rpm }) => speed_point(&mut solver, &op, speed_rpm),
    }
    .map_err(|e| e.to_string())?;
    let r = &st.report;
    let y = &r.current_a;
    let cycle = p.chain.is_some();
    let mut result = PointResult {
        reactive_power_var: cycle.then_some(r.reactive_power_var),
        admittance_s: Some(y.admittance_re_s.hypot(y.admittance_im_s)),
        admittance_phase_deg: Some(y.admittance_im_s.atan2(y.admittance_re_s).to_degrees()),
        jumped,
        speed_rpm: Some(r.speed_rpm),
        torque_nm: Some(r.torque_nm),
        operating_amplitude_m: Some(r.operating_amplitude_m),
        current_amplitude_a: Some(0.5 * (r.current_a.amplitude_a + r.current_b.amplitude_a)),
        input_power_w: Some(r.active_power_w),
        output_power_w: Some(r.output_power_w),
        efficiency: Some(r.efficiency),
        contact_fraction: Some(r.contact_fraction),
        ..PointResult::empty(p)
    };
    if stability {
        let s = crate::steady::stability::analyze(&model, &st, &Default::default())
            .map_err(|e| format!("stability: {e}"))?;
        result.stable = Some(s.stable);
        result.largest_growth_rate_per_s = Some(s.largest_growth_rate_per_s);
    }
    Ok((result, st.unknowns))
}

fn speed_point(
    solver: &mut SteadySolver,
    op: &OperatingPoint,
    target_rpm: f64,
) -> Result<crate::steady::SteadyState, crate::steady::SteadyError> {
    use crate::steady::continuation::{ContinuationOptions, Parameter};
    let free = OperatingPoint {
        load: SteadyLoad::Torque { torque_nm: 0.0 },
        ..*op
    };
    let st = solver.solve_swept_down(&free, 5e3)?;
    let start = st.report.speed_rpm;
    let mut start_op = *op;
    start_op.load = SteadyLoad::Speed { speed_rpm: start };
    if start == target_rpm {
        return solver.solve(&start_op, Some(&st.unknowns));
    }
    let points = 20;
    let o = ContinuationOptions {
        parameter: Parameter::SpeedRpm,
        start,
        end: target_rpm,
        points,
        max_steps: 100 * points,
        corrector_iterations: 15,
        max_turning_points: 0,
    };
    let branch = solver.continuation(&start_op, &o, Some(&st.unknowns))?;
    let last = branch.points.last().expect("a branch has points");
    if last.parameter != target_rpm {
        return Err(crate::steady::SteadyError::Input {
            field: "speed_rpm",
            value: target_rpm,
            allowed: "reachable from the no-load state by continuation in speed (the branch folds back before it)",
        });
    }
    solver.solve(op, Some(&last.unknowns))
}

/// Solves one point and stores `points/<key>.json` (a failure is stored
/// too: it is a result of these inputs).
pub fn run_point(study: &Study, p: &StudyPoint, out: &Path) -> Result<PointFile, String> {
    let dir = out.join("points");
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    // The resolved scenario, so that a point can be rerun by hand (`usm run`).
    let toml_path = dir.join(format!("{}.toml", p.key));
    std::fs::write(&toml_path, &p.toml)
        .map_err(|e| format!("cannot write {}: {e}", toml_path.display()))?;
    let t0 = std::time::Instant::now();
    let (result, steady_unknowns) = match study.engine {
        Engine::Transient => {
            let warm_start = cycle_warm_start(study, p, out)?;
            (transient(p, out, warm_start), None)
        }
        Engine::Steady => {
            let guess = steady_warm_start(study, p, out)?;
            let start = guess.as_ref().map(|(u, from)| SteadyStart {
                unknowns: u,
                parameter: match study.protocol {
                    Protocol::SpeedCycle => crate::steady::continuation::Parameter::SpeedRpm,
                    _ => crate::steady::continuation::Parameter::FrequencyHz,
                },
                from: *from,
            });
            match steady(p, study.stability, start) {
                // A cycle's state goes on to the next point.
                Ok((r, u)) => (Ok(r), p.chain.map(|_| u)),
                Err(e) => (Err(e), None),
            }
        }
    };
    let result = result.unwrap_or_else(|e| PointResult::failed(p, e));
    let file = PointFile {
        usm_version: env!("CARGO_PKG_VERSION").into(),
        engine: study.engine,
        wall_s: t0.elapsed().as_secs_f64(),
        result,
        scenario_toml: p.toml.clone(),
        steady_unknowns,
    };
    let path = point_json(out, p);
    // Written whole then renamed: a killed study leaves no half file.
    let tmp = path.with_extension("json.tmp");
    std::fs::write(
        &tmp,
        serde_json::to_string_pretty(&file).expect("serialises"),
    )
    .map_err(|e| format!("cannot write {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, &path).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(file)
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub study: String,
    pub engine: Engine,
    pub protocol: Protocol,
    pub base: String,
    pub usm_version: String,
    pub points: Vec<PointResult>,
    /// Indices of points without a result.
    pub missing: Vec<usize>,
    /// speed_cycle: torque(up) - torque(down) at the speeds of both paths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hysteresis: Option<Hysteresis>,
    /// resonance_sweep: the peaks, steepest steps and jumps of both paths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resonance: Option<ResonanceSummary>,
    /// Cycles with families: each chain's inputs, hysteresis and resonance
    /// (`hysteresis` and `resonance` above are the only chain's, when there
    /// is one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub chains: Vec<ChainSummary>,
}

/// One chain of a cycle study: its family inputs and what its cycle shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChainSummary {
    pub chain: usize,
    pub inputs: Inputs,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hysteresis: Option<Hysteresis>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resonance: Option<ResonanceSummary>,
}

/// Every chain's summary (none for a study that is not a cycle).
pub fn chain_summaries(study: &Study, rows: &[PointResult]) -> Vec<ChainSummary> {
    study
        .chains
        .iter()
        .map(|c| {
            let mine: Vec<PointResult> = rows
                .iter()
                .filter(|r| r.chain == Some(c.index))
                .cloned()
                .collect();
            ChainSummary {
                chain: c.index,
                inputs: c.inputs.clone(),
                hysteresis: hysteresis_of(study, c, &mine),
                resonance: resonance_of(study, &mine),
            }
        })
        .collect()
}

/// One speed visited on the way down and on the way up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HysteresisPair {
    pub speed_rpm: f64,
    pub down_index: usize,
    pub up_index: usize,
    pub torque_down_nm: f64,
    pub torque_up_nm: f64,
    /// torque(up) - torque(down) (N m).
    pub difference_nm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hysteresis {
    pub pairs: Vec<HysteresisPair>,
    /// The largest |torque(up) - torque(down)| (N m); absent without a pair.
    pub largest_abs_difference_nm: Option<f64>,
    /// Its speed (rpm).
    pub largest_at_speed_rpm: Option<f64>,
}

/// A speed cycle's hysteresis from the rows that succeeded: each down
/// point paired with the up point of the same prescribed speed.
fn hysteresis_of(study: &Study, chain: &Chain, rows: &[PointResult]) -> Option<Hysteresis> {
    if study.protocol != Protocol::SpeedCycle {
        return None;
    }
    let ok = |i: usize| rows.iter().find(|r| r.index == i && r.status == "ok");
    let mine = || chain.points.iter().map(|&i| &study.points[i]);
    let mut pairs = Vec::new();
    for down in mine().filter(|p| p.path.as_deref() == Some("down")) {
        let Some(up) = mine().find(|p| p.path.as_deref() == Some("up") && p.inputs == down.inputs)
        else {
            continue;
        };
        let (Some(d), Some(u)) = (ok(down.index), ok(up.index)) else {
            continue;
        };
        let (Some(td), Some(tu)) = (d.torque_nm, u.torque_nm) else {
            continue;
        };
        pairs.push(HysteresisPair {
            speed_rpm: input(&down.inputs, "speed_rpm").expect("a speed cycle point"),
            down_index: down.index,
            up_index: up.index,
            torque_down_nm: td,
            torque_up_nm: tu,
            difference_nm: tu - td,
        });
    }
    let largest = pairs
        .iter()
        .max_by(|a, b| a.difference_nm.abs().total_cmp(&b.difference_nm.abs()));
    Some(Hysteresis {
        largest_abs_difference_nm: largest.map(|p| p.difference_nm.abs()),
        largest_at_speed_rpm: largest.map(|p| p.speed_rpm),
        pairs,
    })
}

fn opt<T: std::fmt::Display>(v: &Option<T>) -> String {
    v.as_ref().map(|x| x.to_string()).unwrap_or_default()
}

/// `summary.csv`: one row per point with a result (f64 written exactly).
pub fn summary_csv(study: &Study, rows: &[PointResult]) -> String {
    let cycle = study.cycle.is_some();
    let families = study.chains.len() > 1;
    let mut s = String::from("index,key");
    if cycle {
        s.push_str(",path");
    }
    if families {
        s.push_str(",chain");
    }
    for w in &study.sweeps {
        s.push(',');
        s.push_str(&w.parameter);
    }
    s.push_str(",status,speed_rpm,speed_std_rpm,torque_nm,torque_std_nm,operating_amplitude_m,current_amplitude_a,input_power_w,output_power_w,efficiency,stable,largest_growth_rate_per_s,");
    if cycle {
        s.push_str("reactive_power_var,beating_verdict,beating_depth,growing_harmonics,squeal_source,squeal_hz,squeal_db,window_from_s,window_to_s,");
    }
    let resonance = matches!(
        study.protocol,
        Protocol::ResonanceSweep | Protocol::Resonance
    );
    if resonance {
        s.push_str("admittance_s,admittance_phase_deg,");
    }
    let transient = study.engine == Engine::Transient;
    if transient {
        s.push_str("settled,settle_time_s,");
    } else {
        s.push_str("contact_fraction,");
    }
    let steady_cycle = cycle && !transient;
    if steady_cycle {
        s.push_str("jumped,");
    }
    s.push_str("error\n");
    for r in rows {
        s.push_str(&format!("{},{}", r.index, r.key));
        if cycle {
            s.push_str(&format!(",{}", opt(&r.path)));
        }
        if families {
            s.push_str(&format!(",{}", opt(&r.chain)));
        }
        for (_, v) in &r.inputs {
            s.push_str(&format!(",{v}"));
        }
        let mut cells = vec![
            r.status.clone(),
            opt(&r.speed_rpm),
            opt(&r.speed_std_rpm),
            opt(&r.torque_nm),
            opt(&r.torque_std_nm),
            opt(&r.operating_amplitude_m),
            opt(&r.current_amplitude_a),
            opt(&r.input_power_w),
            opt(&r.output_power_w),
            opt(&r.efficiency),
            opt(&r.stable),
            opt(&r.largest_growth_rate_per_s),
        ];
        if cycle {
            cells.extend([
                opt(&r.reactive_power_var),
                opt(&r.beating_verdict),
                opt(&r.beating_depth),
                opt(&r.growing_harmonics),
                opt(&r.squeal_source),
                opt(&r.squeal_hz),
                opt(&r.squeal_db),
                opt(&r.window_from_s),
                opt(&r.window_to_s),
            ]);
        }
        if resonance {
            cells.extend([opt(&r.admittance_s), opt(&r.admittance_phase_deg)]);
        }
        if transient {
            cells.extend([opt(&r.settled), opt(&r.settle_time_s)]);
        } else {
            cells.push(opt(&r.contact_fraction));
        }
        if steady_cycle {
            cells.push(opt(&r.jumped));
        }
        cells.push(
            r.error
                .as_deref()
                .map(|e| format!("\"{}\"", e.replace('"', "'")))
                .unwrap_or_default(),
        );
        for c in cells {
            s.push(',');
            s.push_str(&c);
        }
        s.push('\n');
    }
    // The hysteresis and the resonance after the rows, as comment lines
    // (`#`: readers skip them with comment='#'), chain by chain;
    // summary.json holds them as `hysteresis`, `resonance` and `chains`.
    for c in chain_summaries(study, rows) {
        if families {
            s.push_str(&format!(
                "# chain {}: {}\n",
                c.chain,
                study.chains[c.chain].label()
            ));
        }
        chain_csv(&mut s, &c);
    }
    s
}

fn chain_csv(s: &mut String, c: &ChainSummary) {
    if let Some(h) = &c.hysteresis {
        s.push_str("# hysteresis: speed_rpm,torque_down_nm,torque_up_nm,torque_up_minus_down_nm\n");
        for p in &h.pairs {
            s.push_str(&format!(
                "# {},{},{},{}\n",
                p.speed_rpm, p.torque_down_nm, p.torque_up_nm, p.difference_nm
            ));
        }
        s.push_str(&format!(
            "# largest |torque(up) - torque(down)|: {} N m at {} rpm\n",
            opt(&h.largest_abs_difference_nm),
            opt(&h.largest_at_speed_rpm)
        ));
    }
    if let Some(r) = &c.resonance {
        s.push_str("# resonance: path,peak_hz,peak_amplitude_m,peak_at_end,steepest_from_hz,steepest_to_hz,steepest_ratio\n");
        for p in [&r.down, &r.up].into_iter().flatten() {
            s.push_str(&format!(
                "# {},{},{},{},{},{},{}\n",
                p.path,
                p.peak_hz,
                p.peak_amplitude_m,
                p.peak_at_end,
                opt(&p.steepest_from_hz),
                opt(&p.steepest_to_hz),
                opt(&p.steepest_ratio)
            ));
        }
        s.push_str(&format!(
            "# largest |A(up) - A(down)| / max: {} at {} Hz; jumps: {}\n",
            opt(&r.largest_relative_difference),
            opt(&r.largest_at_frequency_hz),
            r.jumps
        ));
        s.push_str(&format!(
            "# rotor (turning above {} rpm): path,event,from_hz,to_hz,from_amplitude_m,to_amplitude_m,from_speed_rpm,to_speed_rpm\n",
            r.start_speed_rpm
        ));
        for t in &r.transitions {
            s.push_str(&format!(
                "# {},{},{},{},{},{},{},{}\n",
                t.path,
                t.event,
                t.from_hz,
                t.to_hz,
                t.from_amplitude_m,
                t.to_amplitude_m,
                t.from_speed_rpm,
                t.to_speed_rpm
            ));
        }
    }
}

/// A path of a resonance sweep, from its rows in the order swept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResonancePath {
    pub path: String,
    /// The amplitude's peak: the vertex of the parabola through the largest
    /// row and its two neighbours in frequency (the row itself at an end).
    pub peak_hz: f64,
    pub peak_amplitude_m: f64,
    /// The largest row is at an end of the range: the resonance lies
    /// beyond it and `peak_hz` is only that end.
    pub peak_at_end: bool,
    /// The step between neighbouring frequencies across which the amplitude
    /// changes most, in the path's direction, and `A(to) / A(from)`.
    pub steepest_from_hz: Option<f64>,
    pub steepest_to_hz: Option<f64>,
    pub steepest_ratio: Option<f64>,
}

/// What a resonance sweep shows: each path's peak and steepest step, and
/// the largest difference between the paths.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResonanceSummary {
    pub down: Option<ResonancePath>,
    pub up: Option<ResonancePath>,
    /// `max_f |A_up - A_down| / max(A_up, A_down)` over the frequencies of both paths.
    pub largest_relative_difference: Option<f64>,
    pub largest_at_frequency_hz: Option<f64>,
    /// The paths differ by more than [`JUMP_RELATIVE_DIFFERENCE`] somewhere:
    /// two coexisting states, so each path's steepest step is its jump.
    pub jumps: bool,
    /// The mean speed above which the rotor counts as turning (rpm).
    #[serde(default)]
    pub start_speed_rpm: f64,
    /// Every step, in the order swept, across which the rotor starts
    /// (at rest, then turning) or stops: the start and stop thresholds of
    /// seed Fig. 4.16.
    #[serde(default)]
    pub transitions: Vec<RotorTransition>,
}

/// A step of a resonance sweep across which the rotor starts or stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RotorTransition {
    pub path: String,
    /// "start" or "stop".
    pub event: String,
    pub from_hz: f64,
    pub to_hz: f64,
    /// The operating amplitude and the mean speed at both ends of the step.
    pub from_amplitude_m: f64,
    pub to_amplitude_m: f64,
    pub from_speed_rpm: f64,
    pub to_speed_rpm: f64,
}

impl RotorTransition {
    /// The amplitude bracket of the threshold: the point at rest and the
    /// point turning (low, high) as the rotor was found at them.
    pub fn at_rest_and_turning_m(&self) -> (f64, f64) {
        if self.event == "start" {
            (self.from_amplitude_m, self.to_amplitude_m)
        } else {
            (self.to_amplitude_m, self.from_amplitude_m)
        }
    }
}

/// Relative difference between the down and up paths above which a
/// resonance sweep reports jumps (a linear resonator's paths coincide once
/// settled; a quarter separates coexisting branches from settling lag).
pub const JUMP_RELATIVE_DIFFERENCE: f64 = 0.25;

/// The vertex of the parabola through three points (x, y); `None` when
/// they are collinear or the vertex lies outside their span.
pub fn parabola_vertex(p: [(f64, f64); 3]) -> Option<(f64, f64)> {
    let [(x0, y0), (x1, y1), (x2, y2)] = p;
    let d = (x0 - x1) * (x0 - x2) * (x1 - x2);
    let a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / d;
    let b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / d;
    let c = y0 - a * x0 * x0 - b * x0;
    if !(a.is_finite() && a != 0.0) {
        return None;
    }
    let xv = -b / (2.0 * a);
    let (lo, hi) = (x0.min(x1).min(x2), x0.max(x1).max(x2));
    (xv >= lo && xv <= hi).then_some((xv, a * xv * xv + b * xv + c))
}

fn frequency_of(r: &PointResult) -> f64 {
    input(&r.inputs, "frequency_hz").expect("a resonance sweep row")
}

fn resonance_path(path: &str, rows: &[&PointResult]) -> Option<ResonancePath> {
    let pts: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.path.as_deref() == Some(path))
        .filter_map(|r| Some((frequency_of(r), r.operating_amplitude_m?)))
        .filter(|(f, a)| f.is_finite() && a.is_finite())
        .collect();
    let k = (0..pts.len()).max_by(|&i, &j| pts[i].1.total_cmp(&pts[j].1))?;
    let mut by_f = pts.clone();
    by_f.sort_by(|a, b| a.0.total_cmp(&b.0));
    let kf = by_f
        .iter()
        .position(|p| *p == pts[k])
        .expect("the same points");
    let peak_at_end = kf == 0 || kf + 1 == by_f.len();
    let (peak_hz, peak_amplitude_m) = if !peak_at_end {
        parabola_vertex([by_f[kf - 1], by_f[kf], by_f[kf + 1]]).unwrap_or(by_f[kf])
    } else {
        by_f[kf]
    };
    let steepest = pts
        .windows(2)
        .filter(|w| w[0].1 > 0.0 && w[1].1 > 0.0)
        .max_by(|a, b| {
            (a[1].1 / a[0].1)
                .ln()
                .abs()
                .total_cmp(&(b[1].1 / b[0].1).ln().abs())
        });
    Some(ResonancePath {
        path: path.into(),
        peak_hz,
        peak_amplitude_m,
        peak_at_end,
        steepest_from_hz: steepest.map(|w| w[0].0),
        steepest_to_hz: steepest.map(|w| w[1].0),
        steepest_ratio: steepest.map(|w| w[1].1 / w[0].1),
    })
}

/// Where the rotor starts or stops along each path, in the order swept:
/// the steps across which `|speed|` crosses `start_speed_rpm`.
fn rotor_transitions(rows: &[&PointResult], start_speed_rpm: f64) -> Vec<RotorTransition> {
    let mut out = Vec::new();
    for path in ["down", "up"] {
        let pts: Vec<(f64, f64, f64)> = rows
            .iter()
            .filter(|r| r.path.as_deref() == Some(path))
            .filter_map(|r| Some((frequency_of(r), r.operating_amplitude_m?, r.speed_rpm?)))
            .collect();
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let turning = |p: (f64, f64, f64)| p.2.abs() > start_speed_rpm;
            if turning(a) == turning(b) {
                continue;
            }
            out.push(RotorTransition {
                path: path.into(),
                event: if turning(b) { "start" } else { "stop" }.into(),
                from_hz: a.0,
                to_hz: b.0,
                from_amplitude_m: a.1,
                to_amplitude_m: b.1,
                from_speed_rpm: a.2,
                to_speed_rpm: b.2,
            });
        }
    }
    out
}

/// A resonance sweep's peaks, steepest steps, jumps and rotor start and
/// stop from the rows of one chain that succeeded; `None` for the other
/// protocols.
fn resonance_of(study: &Study, rows: &[PointResult]) -> Option<ResonanceSummary> {
    if study.protocol != Protocol::ResonanceSweep {
        return None;
    }
    let mut ok: Vec<&PointResult> = rows.iter().filter(|r| r.status == "ok").collect();
    ok.sort_by_key(|r| r.index);
    let amplitude = |path: &str, f: f64| {
        ok.iter()
            .find(|r| r.path.as_deref() == Some(path) && frequency_of(r) == f)
            .and_then(|r| r.operating_amplitude_m)
    };
    let mut largest: Option<(f64, f64)> = None;
    for r in ok.iter().filter(|r| r.path.as_deref() == Some("down")) {
        let f = frequency_of(r);
        let (Some(d), Some(u)) = (amplitude("down", f), amplitude("up", f)) else {
            continue;
        };
        let rel = (u - d).abs() / d.max(u);
        if rel.is_finite() && largest.is_none_or(|(x, _)| rel > x) {
            largest = Some((rel, f));
        }
    }
    Some(ResonanceSummary {
        down: resonance_path("down", &ok),
        up: resonance_path("up", &ok),
        largest_relative_difference: largest.map(|l| l.0),
        largest_at_frequency_hz: largest.map(|l| l.1),
        jumps: largest.is_some_and(|l| l.0 > JUMP_RELATIVE_DIFFERENCE),
        start_speed_rpm: study.start_speed_rpm,
        transitions: rotor_transitions(&ok, study.start_speed_rpm),
    })
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv_reference_values() {
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
    }

    /// The vertex of a parabola sampled at three uneven points is exact.
    #[test]
    fn parabola_vertex_of_three_samples() {
        let y = |x: f64| 2.0 - 0.5 * (x - 1.3).powi(2);
        let (xv, yv) = parabola_vertex([(0.0, y(0.0)), (1.0, y(1.0)), (2.5, y(2.5))]).unwrap();
        assert!((xv - 1.3).abs() < 1e-12 && (yv - 2.0).abs() < 1e-12);
        assert!(parabola_vertex([(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)]).is_none());
    }

    fn row(index: usize, path: &str, f: f64, a: f64, v: f64) -> PointResult {
        serde_json::from_value(serde_json::json!({
            "index": index, "key": "k", "inputs": [["preload_n", 150.0], ["frequency_hz", f]],
            "status": "ok", "path": path, "operating_amplitude_m": a, "speed_rpm": v,
        }))
        .unwrap()
    }

    /// The rotor starts on the way down where |speed| first exceeds the
    /// criterion, and stops on the way back up where it falls to it; each
    /// transition brackets the threshold with the amplitudes at both ends.
    #[test]
    fn start_and_stop_bracket_the_threshold() {
        let rows = [
            row(0, "down", 48e3, 1.0e-7, 1e-5),
            row(1, "down", 47e3, 1.5e-7, 0.1),
            row(2, "down", 46e3, 2.0e-7, 0.4),
            row(3, "down", 45e3, 3.0e-7, -5.0),
            row(4, "up", 46e3, 2.1e-7, 0.5),
            row(5, "up", 47e3, 1.4e-7, -1e-5),
            row(6, "up", 48e3, 1.0e-7, 0.0),
        ];
        let refs: Vec<&PointResult> = rows.iter().collect();
        let t = rotor_transitions(&refs, 0.1);
        assert_eq!(t.len(), 2, "{t:?}");
        // 0.1 rpm is not above 0.1 rpm: the start is the step to 46 kHz.
        assert_eq!((t[0].event.as_str(), t[0].path.as_str()), ("start", "down"));
        assert_eq!((t[0].from_hz, t[0].to_hz), (47e3, 46e3));
        assert_eq!(t[0].at_rest_and_turning_m(), (1.5e-7, 2.0e-7));
        // A reversed rotor (-5 rpm) turns too; the stop is at 46 -> 47 kHz.
        assert_eq!((t[1].event.as_str(), t[1].path.as_str()), ("stop", "up"));
        assert_eq!((t[1].from_hz, t[1].to_hz), (46e3, 47e3));
        assert_eq!(t[1].at_rest_and_turning_m(), (1.4e-7, 2.1e-7));
        assert_eq!(rotor_transitions(&refs[..2], 0.01).len(), 1);
        assert!(rotor_transitions(&refs[..2], 1.0).is_empty());
    }

    #[test]
    fn grid_picks_first_list_outermost() {
        assert_eq!(
            grid_picks(&[2, 3]),
            vec![
                vec![0, 0],
                vec![0, 1],
                vec![0, 2],
                vec![1, 0],
                vec![1, 1],
                vec![1, 2]
            ]
        );
        assert_eq!(grid_picks(&[]), vec![Vec::<usize>::new()]);
    }

    #[test]
    fn a_paired_sweep_shares_the_axis_of_the_one_before_it() {
        let sweep = |parameter: &str, n: usize, paired: bool| Sweep {
            parameter: parameter.into(),
            values: (0..n).map(|i| InputValue::Number(i as f64)).collect(),
            paired,
        };
        let (f, k, r) = (
            sweep("frequency_hz", 3, false),
            sweep("layer_shear_stiffness_n_m3", 2, false),
            sweep("interface_roughness_m", 2, true),
        );
        assert_eq!(
            sweep_picks(&[&k, &r, &f]),
            vec![
                vec![0, 0, 0],
                vec![0, 0, 1],
                vec![0, 0, 2],
                vec![1, 1, 0],
                vec![1, 1, 1],
                vec![1, 1, 2]
            ]
        );
        assert_eq!(sweep_picks(&[&f, &k, &r]).len(), 6);
        // Unpaired, the same sweeps form the full grid.
        let r = sweep("interface_roughness_m", 2, false);
        assert_eq!(sweep_picks(&[&k, &r, &f]).len(), 12);
    }
}
