//! Solving one point: the transient run and its analysis, or the steady
//! state (along the branch of a steady cycle's previous point); and the
//! stored file it leaves.

use std::path::Path;

use super::store::{point_json, point_mcap, stored, PointFile, PointResult};
use super::{input, Engine, Protocol, Study, StudyPoint};
use crate::model::Model;
use crate::scenario::{LoadMode, Scenario};
use crate::steady::{OperatingPoint, SteadyLoad, SteadyOptions, SteadySolver};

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
