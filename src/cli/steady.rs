//! `usm steady`: the steady travelling state in the wave frame, its
//! speed-torque characteristic and its resonance curve.

use std::path::{Path, PathBuf};

use clap::Args;
use plotters::prelude::*;

use super::plot::{svg_and_png, Legend, LineStyle, Mark};
use super::CliError;
use crate::model::Model;
use crate::scenario::Scenario;
use crate::steady::continuation::{Branch, ContinuationOptions, Jump, Parameter};
use crate::steady::stability::{StabilityOptions, StabilityReport};
use crate::steady::{OperatingPoint, SteadyLoad, SteadyOptions, SteadyReport, SteadySolver};

#[derive(Args, Debug)]
pub(super) struct SteadyArgs {
    /// Scenario file (default: the built-in usr60 operation scenario,
    /// scenarios/usr60-operation.toml, the seed's rig drive on the rough interface; its drive and load after the schedule).
    scenario: Option<PathBuf>,
    /// Prescribed rotor speed (rpm, positive in the forward wave's driving direction).
    #[arg(long, conflicts_with = "torque_nm")]
    speed_rpm: Option<f64>,
    /// Load torque (N m, full ring, opposing the forward wave's driving direction).
    #[arg(long)]
    torque_nm: Option<f64>,
    /// Excitation frequency (Hz; default: the scenario's).
    #[arg(long)]
    frequency_hz: Option<f64>,
    /// Speed-torque characteristic: continuation in the rotor speed from A to B rpm.
    #[arg(long, value_name = "A..B", conflicts_with = "sweep_frequency")]
    sweep_speed: Option<String>,
    /// Resonance curve: continuation in the excitation frequency from A to B Hz.
    #[arg(long, value_name = "A..B")]
    sweep_frequency: Option<String>,
    /// Report where a quasi-static sweep in this direction jumps (down or up).
    #[arg(long)]
    direction: Option<String>,
    /// Largest parameter step: the range divided by N - 1.
    #[arg(long, default_value_t = 50)]
    points: usize,
    #[arg(long)]
    json: bool,
    /// Write the points as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write SVG and PNG plots into this folder.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Reference points drawn on the matching plot (CSV: a header naming two
    /// of frequency_hz, speed_rpm, torque_nm, amplitude_um,
    /// admittance_phase_deg, then x,y rows;
    /// `#` lines are comments, `# label: TEXT` names the points in the
    /// legend, else the file name does), e.g. measured curves to compare with.
    #[arg(long, value_name = "CSV", requires = "plot")]
    reference: Vec<PathBuf>,
    /// Time one steady solve (warm, from a neighbouring point) and a 50-point characteristic.
    #[arg(long)]
    bench: bool,
    /// Linear stability of the state(s): the Floquet multipliers of the
    /// transient's material-point motor about it (docs/steady.md).
    #[arg(long)]
    stability: bool,
    /// Write a scenario that starts the transient on the steady state (the
    /// operating point's drive and load, no schedule, `[initial]` the state).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["sweep_speed", "sweep_frequency"])]
    write_scenario: Option<PathBuf>,
    /// Layer points of the stability analysis (default: the transient's, 64 per wavelength).
    #[arg(long)]
    stability_points: Option<usize>,
    /// Fixed integration steps per point shift of the stability map
    /// (default 8; the growth rates change by ~3e-4 relative at 16).
    #[arg(long)]
    stability_steps: Option<usize>,
    /// Modes the stability analysis reports, largest growth first (default
    /// 8); a full-ring squeal study lists every ring order's pairs.
    #[arg(long)]
    stability_modes: Option<usize>,
}

/// The stability analysis' options from the command line, checked before
/// any solve.
fn stability_options(args: &SteadyArgs) -> Result<StabilityOptions, CliError> {
    let mut options = StabilityOptions {
        layer_points: args.stability_points,
        ..Default::default()
    };
    for (flag, value) in [
        ("--stability-points", args.stability_points),
        ("--stability-steps", args.stability_steps),
        ("--stability-modes", args.stability_modes),
    ] {
        if value == Some(0) {
            return Err(CliError::Input(format!("{flag} = 0: must be at least 1")));
        }
    }
    if let Some(steps) = args.stability_steps {
        options.steps_per_shift = steps;
    }
    if let Some(modes) = args.stability_modes {
        options.reported_modes = modes;
    }
    Ok(options)
}

fn parse_range(name: &str, text: &str) -> Result<(f64, f64), CliError> {
    let bad = || {
        CliError::Input(format!(
            "{name} = {text}: expected A..B with finite numbers A != B"
        ))
    };
    let (a, b) = text.split_once("..").ok_or_else(bad)?;
    let a: f64 = a.trim().parse().map_err(|_| bad())?;
    let b: f64 = b.trim().parse().map_err(|_| bad())?;
    if !(a.is_finite() && b.is_finite()) || a == b {
        return Err(bad());
    }
    Ok((a, b))
}

fn load_model(path: Option<&Path>) -> Result<Model, CliError> {
    let sc = match path {
        Some(p) => Scenario::from_file(p),
        None => Scenario::from_toml_str(
            include_str!("../../scenarios/usr60-operation.toml"),
            "built-in usr60-operation",
        ),
    }
    .map_err(super::input)?;
    Model::build(&sc).map_err(super::input)
}

fn runtime<E: std::fmt::Display>(e: E) -> CliError {
    CliError::Runtime(e.to_string())
}

/// Cold start: swept down from 5 kHz above (see `SteadySolver::solve_swept_down`).
fn solve_point(
    solver: &mut SteadySolver,
    op: &OperatingPoint,
) -> Result<crate::steady::SteadyState, CliError> {
    solver.solve_swept_down(op, 5e3).map_err(runtime)
}

#[derive(serde::Serialize)]
struct SweepOutput<'a> {
    parameter: &'static str,
    direction: Option<&'a str>,
    turning_points: Vec<f64>,
    jumps: Vec<Jump>,
    steps: usize,
    contact_evaluations: usize,
    points: Vec<(f64, bool, &'a SteadyReport)>,
    /// The branch came back through its first point and stops there.
    closed: bool,
    /// Speed sweeps: the branch point carrying the largest load torque.
    #[serde(skip_serializing_if = "Option::is_none")]
    largest_torque: Option<LargestTorque>,
    /// Per point, with `--stability`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    stability: Vec<PointStability>,
}

/// Where a speed sweep's branch carries its largest load torque: the motor's
/// torque capacity at this drive (above the stall torque when the curve
/// overhangs, seed Fig. 4.24).
#[derive(serde::Serialize, Clone, Copy)]
struct LargestTorque {
    torque_nm: f64,
    speed_rpm: f64,
    operating_amplitude_m: f64,
    contact_fraction: f64,
    braking_stress_share: f64,
}

impl LargestTorque {
    fn of(branch: &Branch) -> Option<Self> {
        branch
            .points
            .iter()
            .map(|p| &p.report)
            .max_by(|a, b| a.torque_nm.total_cmp(&b.torque_nm))
            .map(|r| LargestTorque {
                torque_nm: r.torque_nm,
                speed_rpm: r.speed_rpm,
                operating_amplitude_m: r.operating_amplitude_m,
                contact_fraction: r.contact_fraction,
                braking_stress_share: r.braking_stress_share,
            })
    }
}

/// A branch point's stability (`--stability`).
#[derive(serde::Serialize, Clone)]
struct PointStability {
    stable: Option<bool>,
    largest_growth_rate_per_s: Option<f64>,
    leading_mode: Option<crate::steady::stability::FloquetMode>,
    error: Option<String>,
}

/// The stability of every branch point, in parallel over the cores.
fn branch_stability(
    model: &Model,
    solver: &mut SteadySolver,
    start_op: &OperatingPoint,
    branch: &Branch,
    options: &StabilityOptions,
    quiet: bool,
) -> Result<Vec<PointStability>, CliError> {
    use rayon::prelude::*;
    let states: Vec<Result<crate::steady::SteadyState, String>> = branch
        .points
        .iter()
        .map(|p| {
            let op = branch.parameter.apply(start_op, p.parameter);
            solver.state_at(&op, &p.unknowns).map_err(|e| e.to_string())
        })
        .collect();
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(states.len() as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "stability {bar:30} {pos}/{len} points, {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let out: Vec<PointStability> = states
        .par_iter()
        .map(|st| {
            let r = match st {
                Ok(st) => stability_of(model, st, options).map_err(|e| match e {
                    CliError::Input(m) | CliError::Runtime(m) => m,
                }),
                Err(e) => Err(e.clone()),
            };
            bar.inc(1);
            match r {
                Ok(s) if !s.reliable => PointStability {
                    stable: None,
                    largest_growth_rate_per_s: Some(s.largest_growth_rate_per_s),
                    leading_mode: s.modes.first().cloned(),
                    error: Some(format!(
                        "orbit residual {:.1e}: the linearization point is off the orbit",
                        s.orbit_residual
                    )),
                },
                Ok(s) => PointStability {
                    stable: Some(s.stable),
                    largest_growth_rate_per_s: Some(s.largest_growth_rate_per_s),
                    leading_mode: s.modes.first().cloned(),
                    error: None,
                },
                Err(e) => PointStability {
                    stable: None,
                    largest_growth_rate_per_s: None,
                    leading_mode: None,
                    error: Some(e),
                },
            }
        })
        .collect();
    bar.finish_and_clear();
    Ok(out)
}

pub(super) fn run(args: SteadyArgs) -> Result<(), CliError> {
    let model = load_model(args.scenario.as_deref())?;
    let op = operating_point(&model, &args)?;
    let floquet_options = stability_options(&args)?;
    if args.points < 2 {
        return Err(CliError::Input(format!(
            "--points = {}: must be at least 2",
            args.points
        )));
    }
    let direction = sweep_direction(args.direction.as_deref())?;
    let mut solver = SteadySolver::new(&model, SteadyOptions::default()).map_err(super::input)?;
    if args.bench {
        return bench(&mut solver, &op);
    }
    // Read before solving: a bad reference file fails at once.
    let references = args
        .reference
        .iter()
        .map(|p| Reference::read(p))
        .collect::<Result<Vec<_>, _>>()?;
    let Some(SweepRange {
        parameter,
        start: a,
        end: b,
    }) = sweep_range(&args)?
    else {
        return single_point(&model, &mut solver, &op, &floquet_options, &args);
    };
    let (start_op, start) = sweep_start(&mut solver, op, parameter, a, args.points)?;
    let o = sweep_options(parameter, a, b, args.points);
    let branch = solver
        .continuation(&start_op, &o, Some(&start.unknowns))
        .map_err(runtime)?;
    if let Some(e) = &branch.end_error {
        let last = branch.points.last().map_or(f64::NAN, |p| p.parameter);
        eprintln!("warning: the branch ends at {last:.4}, short of the sweep end {b}: {e}");
    }
    let jumps = direction.map(|d| branch.jumps(d)).unwrap_or_default();
    let stability = if args.stability {
        branch_stability(
            &model,
            &mut solver,
            &start_op,
            &branch,
            &floquet_options,
            args.json,
        )?
    } else {
        Vec::new()
    };
    let out = sweep_output(
        &branch,
        parameter,
        args.direction.as_deref(),
        jumps,
        stability,
    );
    if let Some(csv) = &args.csv {
        write_csv(csv, &out.points, parameter.name())?;
    }
    if let Some(dir) = &args.plot {
        write_plots(&branch, &out, &references, dir, args.json)?;
    }
    super::emit(args.json, &out, || sweep_text(&out));
    Ok(())
}

/// The scenario's operating point with the flags' frequency and load, checked.
fn operating_point(model: &Model, args: &SteadyArgs) -> Result<OperatingPoint, CliError> {
    let mut op = OperatingPoint::from_scenario(&model.scenario);
    if let Some(f) = args.frequency_hz {
        op.frequency_hz = f;
    }
    if let Some(v) = args.speed_rpm {
        op.load = SteadyLoad::Speed { speed_rpm: v };
    }
    if let Some(t) = args.torque_nm {
        op.load = SteadyLoad::Torque { torque_nm: t };
    }
    op.validate().map_err(super::input)?;
    Ok(op)
}

/// `--direction`: -1 down, +1 up.
fn sweep_direction(direction: Option<&str>) -> Result<Option<f64>, CliError> {
    match direction {
        None => Ok(None),
        Some("down") => Ok(Some(-1.0)),
        Some("up") => Ok(Some(1.0)),
        Some(d) => Err(CliError::Input(format!(
            "--direction = {d}: allowed down or up"
        ))),
    }
}

/// A sweep of `parameter` from `start` to `end`.
struct SweepRange {
    parameter: Parameter,
    start: f64,
    end: f64,
}

/// The sweep the flags ask for, if any.
fn sweep_range(args: &SteadyArgs) -> Result<Option<SweepRange>, CliError> {
    let sweep = match (&args.sweep_speed, &args.sweep_frequency) {
        (Some(s), _) => Some((Parameter::SpeedRpm, parse_range("--sweep-speed", s)?)),
        (None, Some(s)) => Some((Parameter::FrequencyHz, parse_range("--sweep-frequency", s)?)),
        _ => None,
    };
    Ok(sweep.map(|(parameter, (start, end))| SweepRange {
        parameter,
        start,
        end,
    }))
}

/// One operating point: solved, written as CSV and as a scenario if asked,
/// printed with its stability if asked.
fn single_point(
    model: &Model,
    solver: &mut SteadySolver,
    op: &OperatingPoint,
    floquet_options: &StabilityOptions,
    args: &SteadyArgs,
) -> Result<(), CliError> {
    let st = solve_point(solver, op)?;
    if let Some(csv) = &args.csv {
        write_csv(csv, &[(0.0, false, &st.report)], "point")?;
    }
    if let Some(file) = &args.write_scenario {
        write_steady_scenario(model, &st, op, file)?;
        if !args.json {
            println!("wrote {}", file.display());
        }
    }
    if args.stability {
        let stability = stability_of(model, &st, floquet_options)?;
        #[derive(serde::Serialize)]
        struct PointWithStability<'a> {
            #[serde(flatten)]
            report: &'a SteadyReport,
            stability: &'a StabilityReport,
        }
        let out = PointWithStability {
            report: &st.report,
            stability: &stability,
        };
        super::emit(args.json, &out, || {
            point_text(&st.report) + &stability_text(&stability)
        });
        return Ok(());
    }
    super::emit(args.json, &st.report, || point_text(&st.report));
    Ok(())
}

/// `--write-scenario`: the scenario started on the steady state `st`.
fn write_steady_scenario(
    model: &Model,
    st: &crate::steady::SteadyState,
    op: &OperatingPoint,
    file: &Path,
) -> Result<(), CliError> {
    let mut sc = st.scenario(&model.scenario);
    let name = model.scenario.name.as_deref().unwrap_or("scenario");
    sc.name = Some(format!("{name}-steady"));
    sc.description = Some(format!(
        "{name} started on its steady state at {} Hz (usm steady --write-scenario)",
        op.frequency_hz
    ));
    let text = toml::to_string(&sc).map_err(runtime)?;
    std::fs::write(file, text)
        .map_err(|e| CliError::Runtime(format!("cannot write {}: {e}", file.display())))
}

/// The start of the sweep at `a`: a frequency sweep starts at A found as a
/// single point is (swept down from above); a speed sweep continues the
/// scenario's point in speed to A first.
fn sweep_start(
    solver: &mut SteadySolver,
    op: OperatingPoint,
    parameter: Parameter,
    a: f64,
    points: usize,
) -> Result<(OperatingPoint, crate::steady::SteadyState), CliError> {
    let mut start_op = op;
    let start = match parameter {
        Parameter::FrequencyHz => {
            start_op.frequency_hz = a;
            solve_point(solver, &start_op)?
        }
        Parameter::SpeedRpm => {
            let st = solve_point(solver, &op)?;
            start_op.load = SteadyLoad::Speed {
                speed_rpm: st.report.speed_rpm,
            };
            if st.report.speed_rpm == a {
                st
            } else {
                let to_a = sweep_options(parameter, st.report.speed_rpm, a, points);
                let b = solver
                    .continuation(&start_op, &to_a, Some(&st.unknowns))
                    .map_err(runtime)?;
                let last = b.points.last().expect("a branch has points");
                if last.parameter != a {
                    return Err(CliError::Runtime(format!(
                        "the branch through the scenario's point folds back at {:.4} rpm before the sweep start {a} rpm",
                        last.parameter
                    )));
                }
                start_op.load = SteadyLoad::Speed { speed_rpm: a };
                solver
                    .solve(&start_op, Some(&last.unknowns))
                    .map_err(runtime)?
            }
        }
    };
    Ok((start_op, start))
}

/// The sweep's printed and serialized result.
fn sweep_output<'a>(
    branch: &'a Branch,
    parameter: Parameter,
    direction: Option<&'a str>,
    jumps: Vec<Jump>,
    stability: Vec<PointStability>,
) -> SweepOutput<'a> {
    SweepOutput {
        parameter: parameter.name(),
        direction,
        turning_points: branch
            .turning_points
            .iter()
            .map(|&i| branch.points[i].parameter)
            .collect(),
        jumps,
        steps: branch.steps,
        contact_evaluations: branch.contact_evaluations,
        points: branch
            .points
            .iter()
            .map(|p| (p.parameter, p.turning_point, &p.report))
            .collect(),
        closed: branch.closed,
        largest_torque: match parameter {
            Parameter::SpeedRpm => LargestTorque::of(branch),
            Parameter::FrequencyHz => None,
        },
        stability,
    }
}

/// `--plot`: the branch's figures with their stability and references.
fn write_plots(
    branch: &Branch,
    out: &SweepOutput,
    references: &[Reference],
    dir: &Path,
    json: bool,
) -> Result<(), CliError> {
    let stable: Vec<Option<bool>> = out.stability.iter().map(|s| s.stable).collect();
    let growth: Vec<Option<f64>> = out
        .stability
        .iter()
        .map(|s| s.largest_growth_rate_per_s)
        .collect();
    for f in plot_branch(branch, &stable, &growth, references, dir)? {
        if !json {
            println!("wrote {}", f.display());
        }
    }
    Ok(())
}

fn stability_of(
    model: &Model,
    st: &crate::steady::SteadyState,
    options: &StabilityOptions,
) -> Result<StabilityReport, CliError> {
    crate::steady::stability::analyze(model, st, options).map_err(super::input)
}

fn stability_text(s: &StabilityReport) -> String {
    let mut out = format!(
        "stability        {} (largest growth rate {:.1} 1/s; Floquet map over {} point shift(s), {:.3} us, {} layer points, state {}, orbit residual {:.1e}, neutral multiplier {:.9} aligned {:.4}; {:.1} s)\n",
        match (s.reliable, s.stable) {
            (false, _) => "NOT RELIABLE (the linearization point is off the orbit)",
            (true, true) => "STABLE",
            (true, false) => "UNSTABLE",
        },
        s.largest_growth_rate_per_s,
        s.shifts,
        s.map_time_s * 1e6,
        s.layer_points,
        s.state_dimension,
        s.orbit_residual,
        s.neutral_multiplier,
        s.neutral_alignment,
        s.wall_s
    );
    for m in &s.layer_only_modes {
        out += &format!(
            "  layer-only mode growing at {:.1} 1/s ({:.1} Hz in the wave frame; {:.1e} of it in the structure): not counted (see docs/steady.md)\n",
            m.growth_rate_per_s,
            m.wave_frame_frequency_hz,
            m.stator_share + m.rotor_share + m.rigid_share
        );
    }
    for m in &s.modes {
        out += &format!(
            "  mode  growth {:>12.1} 1/s  {:>9.1} Hz in the wave frame; stator {} {:.1} Hz {} ({:.0} %), rotor {} {:.1} Hz {} ({:.0} %)  [stator {:.2} rotor {:.2} layer {:.2} rigid {:.2}]\n",
            m.growth_rate_per_s,
            m.wave_frame_frequency_hz,
            m.stator_part.harmonic,
            m.stator_part.lab_frequency_hz,
            m.stator_part.travel,
            100.0 * m.stator_part.share,
            m.rotor_part.harmonic,
            m.rotor_part.lab_frequency_hz,
            m.rotor_part.travel,
            100.0 * m.rotor_part.share,
            m.stator_share,
            m.rotor_share,
            m.layer_share,
            m.rigid_share
        );
    }
    out
}

/// The continuation settings of the CLI's sweeps from `start` to `end`.
fn sweep_options(parameter: Parameter, start: f64, end: f64, points: usize) -> ContinuationOptions {
    ContinuationOptions {
        parameter,
        start,
        end,
        points,
        max_steps: 100 * points,
        corrector_iterations: 15,
        max_turning_points: 0,
    }
}

fn point_text(r: &SteadyReport) -> String {
    let mut s = format!(
        "Steady travelling state at {:.1} Hz (wave speed {:.2} m/s), full ring\n\
         speed             {:12.4} rpm\n\
         load torque       {:12.5} N m\n\
         operating wave    {:12.5} um, {:8.3} deg behind its forcing\n\
         rotor axial shift {:12.5} um from its static position\n\
         current A         {:12.5} A, {:8.3} deg lead, Y = {:.4e} {:+.4e} i S\n\
         current B         {:12.5} A, {:8.3} deg lead\n\
         active / reactive {:12.5} W, {:.5} var\n\
         output power      {:12.5} W, efficiency {:.4}\n\
         losses            stator {:.5} W, rotor {:.5} W, slip {:.5} W, layer {:.5} + {:.5} W\n\
         balance residual  {:12.3e} W\n\
         normal force      {:12.4} N, contact {:.4}, stick {:.4}, {} zones, braking share of the shear {:.4}\n\
         Newton            {} iterations, residual {:.2e}, {} contact evaluations\n",
        r.frequency_hz,
        r.wave_speed_m_s,
        r.speed_rpm,
        r.torque_nm,
        r.operating_amplitude_m * 1e6,
        -r.operating_phase_deg,
        r.rotor_axial_deviation_m * 1e6,
        r.current_a.amplitude_a,
        r.current_a.phase_deg,
        r.current_a.admittance_re_s,
        r.current_a.admittance_im_s,
        r.current_b.amplitude_a,
        r.current_b.phase_deg,
        r.active_power_w,
        r.reactive_power_var,
        r.output_power_w,
        r.efficiency,
        r.stator_damping_loss_w,
        r.rotor_damping_loss_w,
        r.slip_loss_w,
        r.layer_viscous_zone_loss_w,
        r.layer_viscous_free_loss_w,
        r.power_balance_residual_w,
        r.normal_force_n,
        r.contact_fraction,
        r.stick_fraction,
        r.zones.len(),
        r.braking_stress_share,
        r.newton_iterations,
        r.residual,
        r.contact_evaluations
    );
    s.push_str("harmonics (stator, rotor) um:");
    for (a, b) in r.stator_harmonics.iter().zip(&r.rotor_harmonics) {
        s.push_str(&format!(
            " {}: {:.4e}, {:.4e};",
            a.harmonic,
            a.amplitude_m * 1e6,
            b.amplitude_m * 1e6
        ));
    }
    s.push('\n');
    s
}

fn sweep_text(o: &SweepOutput) -> String {
    let mut s = format!(
        "Continuation in {} ({} steps, {} contact evaluations)\n{:>12}  {:>10}  {:>10}  {:>10}  {:>10}  {:>10}  {:>8}\n",
        o.parameter,
        o.steps,
        o.contact_evaluations,
        o.parameter,
        "speed rpm",
        "torque Nm",
        "amp um",
        "P_in W",
        "P_out W",
        "contact"
    );
    for (k, (p, tp, r)) in o.points.iter().enumerate() {
        let verdict = match o.stability.get(k) {
            None => String::new(),
            Some(PointStability {
                stable: Some(st),
                largest_growth_rate_per_s: Some(g),
                ..
            }) => format!("  {} {g:.0} 1/s", if *st { "stable" } else { "UNSTABLE" }),
            Some(x) => format!("  stability unknown: {}", x.error.as_deref().unwrap_or("")),
        };
        s.push_str(&format!(
            "{:>12.4}  {:>10.4}  {:>10.5}  {:>10.5}  {:>10.4}  {:>10.4}  {:>8.4}{}{verdict}\n",
            p,
            r.speed_rpm,
            r.torque_nm,
            r.operating_amplitude_m * 1e6,
            r.active_power_w,
            r.output_power_w,
            r.contact_fraction,
            if *tp { "  turning point" } else { "" }
        ));
    }
    if o.turning_points.is_empty() {
        s.push_str("no turning point on this range\n");
    } else {
        s.push_str(&format!("turning points at {:?}\n", o.turning_points));
    }
    if o.closed {
        s.push_str("the branch is closed: it came back through its first point, and stops there\n");
    }
    if let Some(m) = o.largest_torque {
        s.push_str(&format!(
            "largest torque {:.5} N m at {:.4} rpm ({:.5} um, contact {:.4}, braking share of the shear {:.4})\n",
            m.torque_nm,
            m.speed_rpm,
            m.operating_amplitude_m * 1e6,
            m.contact_fraction,
            m.braking_stress_share
        ));
    }
    if let Some(d) = o.direction {
        if o.jumps.is_empty() {
            s.push_str(&format!(
                "a quasi-static sweep {d} does not jump on this range\n"
            ));
        }
        for j in o.jumps.iter().filter(|j| !j.landing_found) {
            s.push_str(&format!(
                "sweep {d}: the branch turns back at {:.4} ({:.5} um / {:.4} rpm / {:.5} N m); the state jumps to a branch this run did not reach\n",
                j.parameter,
                j.from_amplitude_m * 1e6,
                j.from_speed_rpm,
                j.from_torque_nm
            ));
        }
        for j in o.jumps.iter().filter(|j| j.landing_found) {
            s.push_str(&format!(
                "sweep {d}: jumps at {:.4} from {:.5} um / {:.4} rpm / {:.5} N m to {:.5} um / {:.4} rpm / {:.5} N m\n",
                j.parameter,
                j.from_amplitude_m * 1e6,
                j.from_speed_rpm,
                j.from_torque_nm,
                j.to_amplitude_m * 1e6,
                j.to_speed_rpm,
                j.to_torque_nm
            ));
        }
    }
    s
}

fn write_csv(
    path: &Path,
    points: &[(f64, bool, &SteadyReport)],
    name: &str,
) -> Result<(), CliError> {
    let mut s = format!(
        "{name},turning_point,frequency_hz,speed_rpm,torque_nm,operating_amplitude_m,operating_phase_deg,rotor_axial_position_m,current_a_a,current_a_phase_deg,current_b_a,active_power_w,reactive_power_var,output_power_w,efficiency,stator_damping_loss_w,rotor_damping_loss_w,slip_loss_w,layer_viscous_zone_loss_w,layer_viscous_free_loss_w,normal_force_n,contact_fraction,stick_fraction,braking_stress_share,zones,residual\n"
    );
    for (p, tp, r) in points {
        s.push_str(&format!(
            "{p},{tp},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.frequency_hz,
            r.speed_rpm,
            r.torque_nm,
            r.operating_amplitude_m,
            r.operating_phase_deg,
            r.rotor_axial_position_m,
            r.current_a.amplitude_a,
            r.current_a.phase_deg,
            r.current_b.amplitude_a,
            r.active_power_w,
            r.reactive_power_var,
            r.output_power_w,
            r.efficiency,
            r.stator_damping_loss_w,
            r.rotor_damping_loss_w,
            r.slip_loss_w,
            r.layer_viscous_zone_loss_w,
            r.layer_viscous_free_loss_w,
            r.normal_force_n,
            r.contact_fraction,
            r.stick_fraction,
            r.braking_stress_share,
            r.zones.len(),
            r.residual
        ));
    }
    std::fs::write(path, s)
        .map_err(|e| CliError::Runtime(format!("cannot write {}: {e}", path.display())))
}

/// File stem, title, x label, y label, points, the (x, y) quantities.
type FigureSpec = (
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    Vec<(f64, f64)>,
    (Quantity, Quantity),
);

/// A plotted quantity, as a reference file names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Quantity {
    FrequencyHz,
    SpeedRpm,
    TorqueNm,
    AmplitudeUm,
    AdmittancePhaseDeg,
}

impl Quantity {
    const ALL: [(&'static str, Quantity); 5] = [
        ("frequency_hz", Quantity::FrequencyHz),
        ("speed_rpm", Quantity::SpeedRpm),
        ("torque_nm", Quantity::TorqueNm),
        ("amplitude_um", Quantity::AmplitudeUm),
        ("admittance_phase_deg", Quantity::AdmittancePhaseDeg),
    ];

    /// Factor from the file's unit to the plot's (frequency is drawn in kHz).
    fn plot_scale(self) -> f64 {
        if self == Quantity::FrequencyHz {
            1e-3
        } else {
            1.0
        }
    }
}

/// Points from a reference CSV, in plot units.
struct Reference {
    label: String,
    axes: (Quantity, Quantity),
    points: Vec<(f64, f64)>,
}

impl Reference {
    fn read(path: &Path) -> Result<Self, CliError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| CliError::Input(format!("--reference {}: {e}", path.display())))?;
        let bad = |line: usize, what: String| {
            CliError::Input(format!(
                "--reference {} line {line}: {what}",
                path.display()
            ))
        };
        let mut rows = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let (hl, header) = rows.next().ok_or_else(|| {
            bad(
                1,
                "no header line (expected e.g. frequency_hz,speed_rpm)".into(),
            )
        })?;
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let allowed = Quantity::ALL.map(|(n, _)| n).join(", ");
        let quantity = |name: &str| {
            Quantity::ALL
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, q)| *q)
                .ok_or_else(|| bad(hl, format!("column `{name}`: allowed {allowed}")))
        };
        if names.len() != 2 {
            return Err(bad(
                hl,
                format!("header `{header}`: expected two columns of {allowed}"),
            ));
        }
        let axes = (quantity(names[0])?, quantity(names[1])?);
        let mut points = Vec::new();
        for (i, l) in rows {
            let v: Vec<&str> = l.split(',').map(str::trim).collect();
            let num = |t: &str| {
                t.parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| bad(i, format!("`{t}` is not a finite number")))
            };
            if v.len() != 2 {
                return Err(bad(i, format!("`{l}`: expected two numbers")));
            }
            points.push((
                num(v[0])? * axes.0.plot_scale(),
                num(v[1])? * axes.1.plot_scale(),
            ));
        }
        let label = text
            .lines()
            .find_map(|l| l.trim().strip_prefix("# label:"))
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty())
            .unwrap_or_else(|| {
                path.file_stem()
                    .map_or("reference".into(), |s| s.to_string_lossy().into_owned())
            });
        Ok(Self {
            label,
            axes,
            points,
        })
    }
}

/// Plots of a branch: the characteristic (torque over speed) or the resonance
/// curve (amplitude, speed and electrode A's admittance phase over
/// frequency), turning points marked, the
/// stability verdicts when computed, and reference points on the plots
/// whose axes they name.
fn plot_branch(
    branch: &Branch,
    stable: &[Option<bool>],
    growth: &[Option<f64>],
    references: &[Reference],
    dir: &Path,
) -> Result<Vec<PathBuf>, CliError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| CliError::Runtime(format!("cannot create {}: {e}", dir.display())))?;
    let pts = &branch.points;
    let figs: Vec<FigureSpec> = match branch.parameter {
        Parameter::SpeedRpm => vec![
            (
                "characteristic",
                "Speed-torque characteristic (steady, wave frame)",
                "load torque [N m]",
                "speed [rpm]",
                pts.iter()
                    .map(|p| (p.report.torque_nm, p.report.speed_rpm))
                    .collect(),
                (Quantity::TorqueNm, Quantity::SpeedRpm),
            ),
            (
                "characteristic-amplitude",
                "Operating amplitude along the characteristic",
                "speed [rpm]",
                "operating amplitude [µm]",
                pts.iter()
                    .map(|p| (p.report.speed_rpm, p.report.operating_amplitude_m * 1e6))
                    .collect(),
                (Quantity::SpeedRpm, Quantity::AmplitudeUm),
            ),
        ],
        Parameter::FrequencyHz => vec![
            (
                "resonance-amplitude",
                "Resonance curve: operating amplitude",
                "frequency [kHz]",
                "operating amplitude [µm]",
                pts.iter()
                    .map(|p| (p.parameter * 1e-3, p.report.operating_amplitude_m * 1e6))
                    .collect(),
                (Quantity::FrequencyHz, Quantity::AmplitudeUm),
            ),
            (
                "resonance-speed",
                "Resonance curve: rotor speed",
                "frequency [kHz]",
                "speed [rpm]",
                pts.iter()
                    .map(|p| (p.parameter * 1e-3, p.report.speed_rpm))
                    .collect(),
                (Quantity::FrequencyHz, Quantity::SpeedRpm),
            ),
            (
                "resonance-phase",
                "Resonance curve: admittance phase of electrode A",
                "frequency [kHz]",
                "admittance phase of electrode A [deg]",
                pts.iter()
                    .map(|p| (p.parameter * 1e-3, p.report.current_a.phase_deg))
                    .collect(),
                (Quantity::FrequencyHz, Quantity::AdmittancePhaseDeg),
            ),
        ],
    };
    let marks: Vec<usize> = branch.turning_points.clone();
    let mut written = Vec::new();
    for (file, title, xl, yl, data, axes) in figs {
        let refs: Vec<&Reference> = references.iter().filter(|r| r.axes == axes).collect();
        let stem = dir.join(file);
        let legend = branch_legend(data.len(), &marks, stable, &refs);
        written.extend(svg_and_png!(&stem, legend.canvas(SIZE), |root| draw(
            root,
            (title, xl, yl),
            (&data, &marks, stable),
            &refs,
            &legend
        )));
    }
    // With the stability computed: the largest growth rate along the
    // branch, against the swept parameter and against the contact fraction
    // (the quantity the sub-harmonic pairs' boundary follows,
    // docs/instabilities.md). Points without a verdict are left out.
    let kept: Vec<(usize, f64)> = (0..pts.len())
        .filter_map(|i| Some((i, growth.get(i).copied().flatten()?)))
        .filter(|(_, g)| g.is_finite())
        .collect();
    if !kept.is_empty() {
        type X = fn(&crate::steady::continuation::BranchPoint) -> f64;
        let along: (&str, X) = match branch.parameter {
            Parameter::SpeedRpm => ("speed [rpm]", |p| p.report.speed_rpm),
            Parameter::FrequencyHz => ("frequency [kHz]", |p| p.parameter * 1e-3),
        };
        let verdicts: Vec<Option<bool>> = kept
            .iter()
            .map(|&(i, _)| stable.get(i).copied().flatten())
            .collect();
        let kept_marks: Vec<usize> = kept
            .iter()
            .enumerate()
            .filter(|(_, (i, _))| marks.contains(i))
            .map(|(k, _)| k)
            .collect();
        let contact: X = |p| p.report.contact_fraction;
        for (file, title, (xl, x)) in [
            (
                "stability-growth",
                "Largest Floquet growth rate along the branch",
                along,
            ),
            (
                "stability-growth-vs-contact",
                "Largest Floquet growth rate against the contact fraction",
                ("contact fraction", contact),
            ),
        ] {
            let data: Vec<(f64, f64)> = kept.iter().map(|&(i, g)| (x(&pts[i]), g)).collect();
            let stem = dir.join(file);
            let legend = branch_legend(data.len(), &kept_marks, &verdicts, &[]);
            written.extend(svg_and_png!(&stem, legend.canvas(SIZE), |root| draw(
                root,
                (title, xl, "largest growth rate [1/s]"),
                (&data, &kept_marks, &verdicts),
                &[],
                &legend
            )));
        }
    }
    Ok(written)
}

/// Plot size of the branch figures before the legend (px).
const SIZE: (u32, u32) = (900, 480);

const NOT_COMPUTED: &str = "steady branch (stability not computed)";
const STABLE: &str = "stable";
const UNSTABLE: &str = "unstable (a harmonic grows)";
const UNRELIABLE: &str = "stability not reliable";
const TURNING: &str = "turning point";

/// How a segment of the given verdict is drawn, and its label: stable solid
/// blue, unstable dashed orange, unknown grey.
fn verdict_style(v: Option<bool>) -> (LineStyle, &'static str) {
    let (color, dash, width, label) = match v {
        Some(true) => (RGBColor(31, 119, 180), None, 2, STABLE),
        Some(false) => (RGBColor(230, 120, 0), Some((6, 4)), 2, UNSTABLE),
        None => (RGBColor(150, 150, 150), None, 1, UNRELIABLE),
    };
    (LineStyle { color, dash, width }, label)
}

fn reference_mark() -> ShapeStyle {
    BLACK.stroke_width(2)
}

/// The legend `draw` fills: the references, the verdicts its segments
/// carry (each segment takes its first point's) and the turning points.
fn branch_legend(
    points: usize,
    marks: &[usize],
    stable: &[Option<bool>],
    references: &[&Reference],
) -> Legend {
    let mut entries: Vec<(String, Mark)> = references
        .iter()
        .map(|r| (r.label.clone(), Mark::Cross(reference_mark())))
        .collect();
    if stable.len() != points {
        let (style, _) = verdict_style(Some(true));
        entries.push((NOT_COMPUTED.into(), Mark::Line(style, None)));
    } else {
        for v in [Some(true), Some(false), None] {
            if stable[..points.saturating_sub(1)].contains(&v) {
                let (style, label) = verdict_style(v);
                entries.push((label.into(), Mark::Line(style, None)));
            }
        }
    }
    if marks.iter().any(|&i| i < points) {
        entries.push((TURNING.into(), Mark::Circle(4, RED.filled())));
    }
    Legend::new(entries)
}

/// A branch to draw: the points, the turning points' indices and the
/// verdict per point.
type BranchSeries<'a> = (&'a [(f64, f64)], &'a [usize], &'a [Option<bool>]);

/// `labels`: title, x label, y label.
fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    labels: (&str, &str, &str),
    (data, marks, stable): BranchSeries<'_>,
    references: &[&Reference],
    legend: &Legend,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let all = data
        .iter()
        .copied()
        .chain(references.iter().flat_map(|r| r.points.iter().copied()));
    let mut chart = super::plot::chart_frame(&root, labels, all, 0.03, legend)?;
    for r in references {
        chart.draw_series(r.points.iter().map(|&p| Cross::new(p, 7, reference_mark())))?;
    }
    if stable.len() != data.len() {
        verdict_style(Some(true)).0.draw(&mut chart, data)?;
    } else {
        // Segments between points of the same verdict.
        let mut i = 0;
        while i + 1 < data.len() {
            let kind = stable[i];
            let mut j = i + 1;
            while j + 1 < data.len() && stable[j] == kind {
                j += 1;
            }
            verdict_style(kind).0.draw(&mut chart, &data[i..=j])?;
            i = j;
        }
    }
    chart.draw_series(
        marks
            .iter()
            .filter_map(|&i| data.get(i))
            .map(|&p| Circle::new(p, 5, RED.filled())),
    )?;
    super::plot::finish_chart(&chart, &root, legend)
}

/// `--bench`: one warm steady solve (from the neighbouring point of a
/// characteristic, as a continuation step uses it) and a 50-point
/// speed characteristic, on this thread.
fn bench(solver: &mut SteadySolver, op: &OperatingPoint) -> Result<(), CliError> {
    use std::time::Instant;
    let st = solve_point(solver, op)?;
    let speed = st.report.speed_rpm;
    // Single solve from a neighbour 1 rpm away, timed over repeats.
    let mut near = st.point;
    near.load = SteadyLoad::Speed {
        speed_rpm: speed + 1.0,
    };
    let neighbour = solver.solve(&near, Some(&st.unknowns)).map_err(runtime)?;
    let mut target = st.point;
    target.load = SteadyLoad::Speed { speed_rpm: speed };
    let repeats = 10;
    let mut times = Vec::new();
    for _ in 0..repeats {
        let t0 = Instant::now();
        solver
            .solve(&target, Some(&neighbour.unknowns))
            .map_err(runtime)?;
        times.push(t0.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let t0 = Instant::now();
    let cold = solver.solve(&target, None);
    let cold_s = t0.elapsed().as_secs_f64();
    // Characteristic: 50 points from 1.2x the operating speed down to -0.2x.
    let o = ContinuationOptions {
        parameter: Parameter::SpeedRpm,
        start: speed,
        end: -0.2 * speed.abs().max(1.0),
        points: 50,
        max_steps: 5000,
        corrector_iterations: 15,
        max_turning_points: 0,
    };
    let t1 = Instant::now();
    let branch = solver
        .continuation(&target, &o, Some(&st.unknowns))
        .map_err(runtime)?;
    let char_s = t1.elapsed().as_secs_f64();
    println!(
        "steady solve (warm, 1 rpm away): median {:.2} ms, min {:.2} ms over {repeats}",
        times[repeats / 2] * 1e3,
        times[0] * 1e3
    );
    match cold {
        Ok(c) => println!(
            "steady solve (cold guess): {:.2} ms, {} Newton iterations",
            cold_s * 1e3,
            c.report.newton_iterations
        ),
        Err(e) => println!(
            "steady solve (cold guess): no convergence in {:.2} ms ({e})",
            cold_s * 1e3
        ),
    }
    let lowest = branch
        .points
        .iter()
        .map(|p| p.parameter)
        .fold(f64::INFINITY, f64::min);
    println!(
        "characteristic from {:.2} rpm towards {:.2} rpm (points = 50): {} points, {} steps, {} turning points, lowest speed {:.2} rpm, ends at {:.2} rpm, {} contact evaluations, {:.3} s",
        speed,
        o.end,
        branch.points.len(),
        branch.steps,
        branch.turning_points.len(),
        lowest,
        branch.points.last().map_or(f64::NAN, |p| p.parameter),
        branch.contact_evaluations,
        char_s
    );
    Ok(())
}
