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
        "usr60-startup",
        include_str!("../../scenarios/usr60-startup.toml"),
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
    "duration_s",
];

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
}

/// `[[sweep]]`: `values = [...]` or `from`, `to`, `points`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepSpec {
    parameter: String,
    values: Option<Vec<f64>>,
    from: Option<f64>,
    to: Option<f64>,
    points: Option<i64>,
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
    set: std::collections::BTreeMap<String, f64>,
    #[serde(default)]
    sweep: Vec<SweepSpec>,
}

fn default_protocol() -> Protocol {
    Protocol::Points
}

/// One swept parameter with its values.
#[derive(Debug, Clone, Serialize)]
pub struct Sweep {
    pub parameter: String,
    pub values: Vec<f64>,
}

/// One point of the grid: its inputs and its resolved scenario.
#[derive(Debug, Clone)]
pub struct StudyPoint {
    pub index: usize,
    /// `(parameter, value)` in the order of the sweeps.
    pub inputs: Vec<(String, f64)>,
    pub scenario: Scenario,
    /// The resolved scenario as TOML (what the key hashes).
    pub toml: String,
    /// FNV-1a 64 of `toml` and the usm version, 16 hex digits.
    pub key: String,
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
    let mut text = toml.to_string();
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
pub fn apply(sc: &mut Scenario, parameter: &str, v: f64) -> Result<(), String> {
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

fn sweep_values(k: usize, s: &SweepSpec) -> Result<Vec<f64>, ScenarioError> {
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
        (None, Some(a), Some(b), Some(n)) => {
            if n < 1 {
                return Err(ScenarioError::field(&field("points"), n, "an integer >= 1"));
            }
            let n = n as usize;
            if n == 1 {
                vec![a]
            } else {
                // Rounded to 12 digits, so 0.05 is 0.05 in the tables, not 0.049999999999999996.
                (0..n)
                    .map(|i| {
                        let v = a + (b - a) * i as f64 / (n - 1) as f64;
                        format!("{v:.11e}").parse::<f64>().unwrap_or(v)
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
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(ScenarioError::field(
                &format!("sweep[{k}].values[{i}]"),
                v,
                "a finite number",
            ));
        }
    }
    Ok(values)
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
            sweeps.push(Sweep {
                parameter: s.parameter.clone(),
                values: sweep_values(k, s).map_err(|e| err(origin, e))?,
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
        if sweeps.is_empty() {
            return Err(err(
                origin,
                ScenarioError::field("sweep", "[]", "at least one [[sweep]]"),
            ));
        }
        let mut fixed = base.clone();
        for (p, v) in &spec.set {
            apply(&mut fixed, p, *v)
                .map_err(|m| err(origin, ScenarioError::new(format!("set.{p} = {v}: {m}"))))?;
        }
        // The grid: the first sweep outermost.
        let total: usize = sweeps.iter().map(|s| s.values.len()).product();
        let mut points = Vec::with_capacity(total);
        for index in 0..total {
            let mut rest = index;
            let mut picks = vec![0usize; sweeps.len()];
            for (d, s) in sweeps.iter().enumerate().rev() {
                picks[d] = rest % s.values.len();
                rest /= s.values.len();
            }
            let mut sc = fixed.clone();
            let mut inputs = Vec::new();
            for (d, s) in sweeps.iter().enumerate() {
                let v = s.values[picks[d]];
                apply(&mut sc, &s.parameter, v).expect("parameter checked");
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
            });
        }
        let name = spec.name.clone().unwrap_or_else(|| {
            file.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "study".into())
        });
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
    pub inputs: Vec<(String, f64)>,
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
    /// Transient: start of the window the means are taken over (s).
    pub window_from_s: Option<f64>,
}

/// What `points/<key>.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PointFile {
    pub usm_version: String,
    pub engine: Engine,
    pub wall_s: f64,
    pub result: PointResult,
    pub scenario_toml: String,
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
            window_from_s: None,
        }
    }

    fn failed(p: &StudyPoint, e: String) -> Self {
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

fn transient(p: &StudyPoint, out: &Path) -> Result<PointResult, String> {
    let model = Model::build(&p.scenario).map_err(|e| e.to_string())?;
    let mut options = crate::sim::RunOptions::from_model(&model);
    options.show_progress = false;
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
    let from = transient_window_from_s(&p.scenario);
    let report = crate::analysis::analyze(
        &path,
        &crate::analysis::AnalysisOptions {
            from_s: Some(from),
            ..Default::default()
        },
    )?;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let currents: Vec<f64> = report
        .electrodes
        .iter()
        .map(|e| e.current_amplitude_a)
        .collect();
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
        ..PointResult::empty(p)
    })
}

fn steady(p: &StudyPoint, stability: bool) -> Result<PointResult, String> {
    let model = Model::build(&p.scenario).map_err(|e| e.to_string())?;
    let op = OperatingPoint::from_scenario(&p.scenario);
    let mut solver =
        SteadySolver::new(&model, SteadyOptions::default()).map_err(|e| e.to_string())?;
    let st = match op.load {
        // Cold start, as `usm steady` finds a single point.
        SteadyLoad::Torque { .. } => solver.solve_swept_down(&op, 5e3),
        // A prescribed speed swept down in frequency can land on the rig-driven
        // low-amplitude branch (measured: -1.42 N m at 200 rpm on
        // usr60-operation); as `usm steady --sweep-speed` does, start at no
        // load and continue in speed to the target.
        SteadyLoad::Speed { speed_rpm } => speed_point(&mut solver, &op, speed_rpm),
    }
    .map_err(|e| e.to_string())?;
    let r = &st.report;
    let mut result = PointResult {
        speed_rpm: Some(r.speed_rpm),
        torque_nm: Some(r.torque_nm),
        operating_amplitude_m: Some(r.operating_amplitude_m),
        current_amplitude_a: Some(0.5 * (r.current_a.amplitude_a + r.current_b.amplitude_a)),
        input_power_w: Some(r.active_power_w),
        output_power_w: Some(r.output_power_w),
        efficiency: Some(r.efficiency),
        ..PointResult::empty(p)
    };
    if stability {
        let s = crate::steady::stability::analyze(&model, &st, &Default::default())
            .map_err(|e| format!("stability: {e}"))?;
        result.stable = Some(s.stable);
        result.largest_growth_rate_per_s = Some(s.largest_growth_rate_per_s);
    }
    Ok(result)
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
    let result = match study.engine {
        Engine::Transient => transient(p, out),
        Engine::Steady => steady(p, study.stability),
    }
    .unwrap_or_else(|e| PointResult::failed(p, e));
    let file = PointFile {
        usm_version: env!("CARGO_PKG_VERSION").into(),
        engine: study.engine,
        wall_s: t0.elapsed().as_secs_f64(),
        result,
        scenario_toml: p.toml.clone(),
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
}

fn opt<T: std::fmt::Display>(v: &Option<T>) -> String {
    v.as_ref().map(|x| x.to_string()).unwrap_or_default()
}

/// `summary.csv`: one row per point with a result (f64 written exactly).
pub fn summary_csv(study: &Study, rows: &[PointResult]) -> String {
    let mut s = String::from("index,key");
    for w in &study.sweeps {
        s.push(',');
        s.push_str(&w.parameter);
    }
    s.push_str(",status,speed_rpm,speed_std_rpm,torque_nm,torque_std_nm,operating_amplitude_m,current_amplitude_a,input_power_w,output_power_w,efficiency,stable,largest_growth_rate_per_s,error\n");
    for r in rows {
        s.push_str(&format!("{},{}", r.index, r.key));
        for (_, v) in &r.inputs {
            s.push_str(&format!(",{v}"));
        }
        let cells = [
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
            r.error
                .as_deref()
                .map(|e| format!("\"{}\"", e.replace('"', "'")))
                .unwrap_or_default(),
        ];
        for c in cells {
            s.push(',');
            s.push_str(&c);
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv_reference_values() {
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
    }
}
