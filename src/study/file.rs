//! The study file: read, checked field by field, and resolved into a
//! [`Study`] (its base, sweeps, cycle times and points).

use std::path::Path;

use serde::Deserialize;

use super::grid::{cycle_chains, grid_points};
use super::parameters::{apply, FRICTION_LAWS, PARAMETERS};
use super::{
    Cycle, Engine, InputValue, Protocol, Study, Sweep, DEFAULT_AVERAGE_S, DEFAULT_SETTLE_S,
    DEFAULT_START_SPEED_RPM,
};
use crate::scenario::{Scenario, ScenarioError};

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

fn err(origin: &str, e: ScenarioError) -> ScenarioError {
    ScenarioError::new(format!("{origin}: {e}"))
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
        let spec = parse_study_file(text, origin)?;
        let (base, base_label) = resolve_base(&spec.base, dir).map_err(|e| err(origin, e))?;
        check_stability(&spec).map_err(|e| err(origin, e))?;
        let sweeps = checked_sweeps(&spec).map_err(|e| err(origin, e))?;
        check_protocol_sweeps(spec.protocol, &sweeps).map_err(|e| err(origin, e))?;
        let cycle = cycle_times(&spec, &sweeps).map_err(|e| err(origin, e))?;
        if sweeps.is_empty() {
            return Err(err(
                origin,
                ScenarioError::field("sweep", "[]", "at least one [[sweep]]"),
            ));
        }
        let fixed = fixed_scenario(base, &spec.set).map_err(|e| err(origin, e))?;
        let name = spec.name.clone().unwrap_or_else(|| {
            file.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "study".into())
        });
        let start_speed_rpm = spec.start_speed_rpm.unwrap_or(DEFAULT_START_SPEED_RPM);
        let (points, chains) = match &cycle {
            Some(c) => cycle_chains(&fixed, spec.protocol, spec.engine, &sweeps, c),
            None => grid_points(&fixed, &sweeps, spec.engine).map(|points| (points, Vec::new())),
        }
        .map_err(|e| err(origin, e))?;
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
            cycle,
            chains,
            start_speed_rpm,
        })
    }
}

/// The study file's fields; a TOML error names its line and the `key =
/// value` there.
fn parse_study_file(text: &str, origin: &str) -> Result<StudyFile, ScenarioError> {
    toml::from_str(text).map_err(|e| {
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
    })
}

/// The Floquet analysis is of steady states only.
fn check_stability(spec: &StudyFile) -> Result<(), ScenarioError> {
    if spec.stability && spec.engine != Engine::Steady {
        return Err(ScenarioError::field("stability", "true", "false with engine = \"transient\" (the Floquet analysis is of steady states; use engine = \"steady\")"));
    }
    Ok(())
}

/// Every `[[sweep]]` checked in order: a known parameter swept once, its
/// values, and its pairing with the sweep before it.
fn checked_sweeps(spec: &StudyFile) -> Result<Vec<Sweep>, ScenarioError> {
    let mut sweeps: Vec<Sweep> = Vec::new();
    for (k, s) in spec.sweep.iter().enumerate() {
        if !PARAMETERS.contains(&s.parameter.as_str()) {
            return Err(ScenarioError::field(
                &format!("sweep[{k}].parameter"),
                format!("\"{}\"", s.parameter),
                &format!("one of {}", PARAMETERS.join(", ")),
            ));
        }
        if sweeps.iter().any(|w: &Sweep| w.parameter == s.parameter) {
            return Err(ScenarioError::field(
                &format!("sweep[{k}].parameter"),
                format!("\"{}\"", s.parameter),
                "a parameter not swept already (one sweep per parameter)",
            ));
        }
        let values = sweep_values(k, s)?;
        if s.paired {
            check_pairing(k, s, &values, sweeps.last(), spec.protocol)?;
        }
        sweeps.push(Sweep {
            parameter: s.parameter.clone(),
            values,
            paired: s.paired,
        });
    }
    Ok(sweeps)
}

/// A paired sweep `k` (with `values`) needs a sweep before it with as many
/// values, and neither of the two may be the cycle's parameter.
fn check_pairing(
    k: usize,
    s: &SweepSpec,
    values: &[InputValue],
    before: Option<&Sweep>,
    protocol: Protocol,
) -> Result<(), ScenarioError> {
    let refused =
        |allowed: &str| ScenarioError::field(&format!("sweep[{k}].paired"), "true", allowed);
    let Some(before) = before else {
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
    if let Some(c) = protocol.cycle_parameter() {
        if before.parameter == c || s.parameter == c {
            return Err(refused(&format!(
                "false where {c}, the cycle's parameter, is one of the pair"
            )));
        }
    }
    Ok(())
}

/// The load is a speed or a torque, not both; speed_torque and resonance
/// need a sweep of their own axis.
fn check_protocol_sweeps(protocol: Protocol, sweeps: &[Sweep]) -> Result<(), ScenarioError> {
    let swept = |p: &str| sweeps.iter().any(|s| s.parameter == p);
    if swept("speed_rpm") && swept("torque_nm") {
        return Err(ScenarioError::new(
            "sweep: speed_rpm and torque_nm are both swept; the load is one or the other",
        ));
    }
    match protocol {
        Protocol::SpeedTorque if !(swept("speed_rpm") || swept("torque_nm")) => {
            Err(ScenarioError::field(
                "protocol",
                "\"speed_torque\"",
                "used with a sweep of speed_rpm or torque_nm",
            ))
        }
        Protocol::Resonance if !swept("frequency_hz") => Err(ScenarioError::field(
            "protocol",
            "\"resonance\"",
            "used with a sweep of frequency_hz",
        )),
        _ => Ok(()),
    }
}

/// The base with `[set]` applied: what every point starts from.
fn fixed_scenario(
    base: Scenario,
    set: &std::collections::BTreeMap<String, InputValue>,
) -> Result<Scenario, ScenarioError> {
    let mut fixed = base;
    for (p, v) in set {
        apply(&mut fixed, p, v).map_err(|m| ScenarioError::new(format!("set.{p} = {v}: {m}")))?;
    }
    Ok(fixed)
}
