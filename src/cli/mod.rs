//! Command-line interface (`usm ...`). Input errors print one line and exit 2.

pub mod bench;
mod labels;
pub mod plot;
mod steady;
mod study;

use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};

use crate::model::{modes, Model};
use crate::scenario::Scenario;

#[derive(Parser, Debug)]
#[command(
    name = "usm",
    version,
    about = "Time-domain simulator of travelling-wave ultrasonic motors"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Eigenfrequencies of the free stator, the free rotor and both in full contact.
    Modes {
        /// Scenario file (default: the built-in usr60 preset).
        scenario: Option<PathBuf>,
        /// Print JSON instead of tables.
        #[arg(long)]
        json: bool,
    },
    /// Integrate the motor in time and write an MCAP file (opens in Foxglove).
    Run(RunArgs),
    /// Rerun the exact scenario recorded in an MCAP file.
    Replay {
        file: PathBuf,
        /// Output file (default: FILE with `-replay` before the extension).
        #[arg(short, long)]
        output: Option<PathBuf>,
        #[arg(long)]
        quiet: bool,
    },
    /// Benchmark on the dragging quadrant: motor milliseconds per wall
    /// second, rhs evaluations, steps, peak memory; `--compare` runs two
    /// schemes in one process.
    Bench(BenchArgs),
    /// Steady contact of a prescribed travelling wave on the rigid rotor held
    /// at the axial position where the normal force equals the preload.
    Contact(ContactArgs),
    /// Steady travelling state in the wave frame; speed-torque characteristic, resonance curve.
    Steady(steady::SteadyArgs),
    /// A study: a base scenario over a grid of swept parameters, solved in
    /// parallel (steady or transient), resumable, summary and plots; Slurm arrays.
    Study(study::StudyArgs),
    /// What a recorded run shows: growing harmonics, beating, squeal,
    /// settling, speed, torque, powers, admittance (verdict block first).
    Analyze(AnalyzeArgs),
    /// Plot a recorded run as SVG figures (speed, torque, stator modes, currents, contact).
    Plot {
        file: PathBuf,
        /// Output folder (default: FILE without extension, plus `-plots`).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Print a field of a recorded topic as a time series (every n-th message).
    Inspect {
        file: PathBuf,
        #[arg(long, default_value = "/rotor/state")]
        topic: String,
        /// Field names (default: all scalar fields).
        #[arg(long)]
        field: Vec<String>,
        #[arg(long, default_value_t = 1)]
        every: usize,
    },
    /// Scenario files: validate, show presets.
    Scenario {
        #[command(subcommand)]
        command: ScenarioCommand,
    },
}

#[derive(Args, Debug)]
struct RunArgs {
    /// Scenario file (default: the built-in start-up of the calibrated rig, scenarios/usr60-rig-startup.toml).
    scenario: Option<PathBuf>,
    /// Output file (default: the scenario's output.path).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Simulated time in seconds (default: the scenario's simulation.duration_s).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Material points of the contact layer (default 64 per wave).
    #[arg(long)]
    layer_points: Option<usize>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Stop where the energy balance first exceeds simulation.balance_tolerance
    /// (the file is complete up to there; exit code 1).
    #[arg(long)]
    strict: bool,
    /// Warm start: begin from the complete state stored in this earlier
    /// run's /checkpoint (its end, or --at); the run then covers another
    /// duration_s of motor time. The model must be the same; either engine
    /// continues either engine's checkpoint.
    #[arg(long)]
    from: Option<PathBuf>,
    /// Motor time of the checkpoint to start from (the last at or before it).
    #[arg(long, requires = "from")]
    at: Option<f64>,
    /// The transient engine (default: the scenario's simulation.engine):
    /// material_point resolves every carrier period and layer point;
    /// envelope integrates the operating wave's slow flow (docs/envelope.md).
    #[arg(long, value_enum)]
    engine: Option<crate::scenario::SimulationEngine>,
}

#[derive(Args, Debug)]
struct BenchArgs {
    /// Simulated time in seconds (default 5 ms; 10 ms with `--engine envelope`).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Friction law (smoothed, coulomb or slip).
    #[arg(long, default_value = "smoothed")]
    law: String,
    /// Time-stepping scheme (dopri5, dop853 or ark548; default: the default scheme).
    #[arg(long)]
    scheme: Option<String>,
    /// Also run the reference scheme (dop853, the scheme of usm 0.1-0.3, or
    /// the one given) and print both throughputs, their ratio and the
    /// deviation of the mean torque, operating amplitude and current
    /// amplitude over the last 20 % of the window.
    #[arg(long, num_args = 0..=1, default_missing_value = "dop853")]
    compare: Option<String>,
    /// Relative tolerance of the candidate run (the reference keeps the
    /// scenario's 1e-7), to measure accuracy against cost.
    #[arg(long)]
    relative_tolerance: Option<f64>,
    /// Measure the transient's speed targets in one run and print them
    /// met or missed: over 1 ms, both laws (smoothed, Coulomb) with the
    /// scheme against DOP853 at rtol 1e-9 (the right-hand side's staged
    /// cost, throughput, window means, energy balance), and the wall time
    /// of the default 10 ms run (`usm run`). About a minute.
    #[arg(long)]
    targets: bool,
    /// Measure the layer's convergence in the point spacing: the 1 ms
    /// benchmark with the law at 32, 64 and 128 layer points per wavelength
    /// against 1,024, the error of the window-mean torque and its ratio per
    /// doubling (second order gives 4; the target is 3.5). About 80 seconds.
    #[arg(long)]
    convergence: bool,
    /// The pressure the layer points see (`simulation.layer_pressure`): cell
    /// (the hat average over each point's cell, the default) or point (the
    /// value at the point; with `--convergence` the 1,024-point reference then
    /// takes about 3 minutes). `--targets` measures the defaults.
    #[arg(long, default_value = "cell")]
    layer_pressure: String,
    /// Layer points per wavelength of the benchmark runs (default 64; not
    /// with `--convergence`, which sets its own, or `--targets`).
    #[arg(long)]
    layer_points_per_wave: Option<u32>,
    /// `envelope`: benchmark the envelope engine on the README's start-up
    /// instead (10 ms, or `--duration-s`): its throughput against the
    /// 100 motor ms per wall second target, its steps and contact solves.
    #[arg(long, value_enum)]
    engine: Option<crate::scenario::SimulationEngine>,
}

#[derive(Args, Debug)]
struct ContactArgs {
    /// Scenario file (default: the built-in usr60 preset).
    scenario: Option<PathBuf>,
    /// Stator wave amplitude in micrometres.
    #[arg(long)]
    amplitude_um: f64,
    /// Rotor speed in rpm, positive in the direction the wave drives it.
    #[arg(long, default_value_t = 0.0)]
    speed_rpm: f64,
    /// Tabulate torque against speed from 0 to the rigid-rotor limit (seed eq. 3.55).
    #[arg(long)]
    sweep_speed: bool,
    /// Points of the sweep.
    #[arg(long, default_value_t = 21)]
    points: usize,
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct AnalyzeArgs {
    file: PathBuf,
    /// Window start in seconds of motor time (default: the first sample).
    #[arg(long)]
    from: Option<f64>,
    /// Window end in seconds (default: the last sample).
    #[arg(long)]
    to: Option<f64>,
    /// Print JSON instead of the text report.
    #[arg(long)]
    json: bool,
    /// Also write spectra, envelopes and harmonic amplitudes as MCAP topics (Foxglove Plot panels).
    #[arg(long)]
    write: Option<PathBuf>,
    /// Squeal threshold in dB below the main peak.
    #[arg(long, default_value_t = -40.0)]
    squeal_threshold_db: f64,
}

#[derive(Subcommand, Debug)]
enum ScenarioCommand {
    /// Validate a scenario and print every resolved parameter with unit and origin.
    Check {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Print a built-in preset as a complete scenario file.
    Show {
        #[arg(default_value = "usr60")]
        preset: String,
    },
    /// Print the [motor] and [overrides] reference as Markdown tables.
    Reference,
}

/// Runs the CLI; returns the process exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    match run(cli) {
        Ok(()) => 0,
        Err(CliError::Input(msg)) => {
            eprintln!("error: {msg}");
            2
        }
        Err(CliError::Runtime(msg)) => {
            eprintln!("error: {msg}");
            1
        }
    }
}

enum CliError {
    /// Bad input (scenario, arguments): exit code 2.
    Input(String),
    /// Failure while running: exit code 1.
    Runtime(String),
}

/// Prints `value` as pretty JSON, or the text report.
fn emit<T: serde::Serialize>(json: bool, value: &T, text: impl FnOnce() -> String) {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(value).expect("serialises")
        );
    } else {
        print!("{}", text());
    }
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

fn input<E: std::fmt::Display>(e: E) -> CliError {
    CliError::Input(e.to_string())
}

fn build(scenario: Option<&Path>) -> Result<Model, CliError> {
    let sc = Scenario::load(scenario).map_err(input)?;
    Model::build(&sc).map_err(input)
}

/// `usm bench --targets`: every target of the transient's speed work,
/// measured in one process.
fn bench_targets(
    scheme: crate::scenario::IntegrationMethod,
    relative_tolerance: Option<f64>,
) -> Result<(), CliError> {
    use crate::scenario::{FrictionLawName, IntegrationMethod};
    let duration_s = bench::TARGETS_DURATION_S;
    println!(
        "usm bench --targets: usr60-dragging over {:.1} ms, {} against dop853 at rtol {:.0e}",
        duration_s * 1e3,
        bench::scheme_name(scheme),
        bench::REFERENCE_RTOL
    );
    let mut lines = Vec::new();
    for (law, name, throughput) in [
        (
            FrictionLawName::Smoothed,
            "smoothed",
            bench::TARGET_SMOOTHED_MS_PER_S,
        ),
        (
            FrictionLawName::Coulomb,
            "coulomb",
            bench::TARGET_COULOMB_MS_PER_S,
        ),
    ] {
        let reference = bench::run_one(
            law,
            IntegrationMethod::Dop853,
            duration_s,
            Some(bench::REFERENCE_RTOL),
        )
        .map_err(CliError::Runtime)?;
        let candidate = bench::run_one(law, scheme, duration_s, relative_tolerance)
            .map_err(CliError::Runtime)?;
        println!("law {name}, reference:");
        print!("{}", bench::describe(&reference));
        println!("law {name}, candidate:");
        print!("{}", bench::describe(&candidate));
        lines.extend(bench::law_lines(name, throughput, &reference, &candidate));
    }
    let wall = bench::default_run_wall_s().map_err(CliError::Runtime)?;
    lines.push(bench::TargetLine {
        name: "the README's first command (usm run, 10 ms)".to_string(),
        measured: format!("{wall:.1} s of wall time"),
        target: format!("<= {} s", bench::TARGET_DEFAULT_RUN_S),
        met: Some(wall <= bench::TARGET_DEFAULT_RUN_S),
    });
    lines.push(bench::TargetLine {
        name: "the pair's growth rate against Floquet".to_string(),
        measured: "not measured here: tests/steady_transient.rs, floquet_growth_rate_matches_the_transient (long)".to_string(),
        target: "within 2 %".to_string(),
        met: None,
    });
    lines.push(bench::TargetLine {
        name: "second order in the point spacing".to_string(),
        measured: "not measured here: usm bench --convergence (32, 64, 128 points per wavelength against 1,024; about 80 s)".to_string(),
        target: ">= 3.5x per doubling".to_string(),
        met: None,
    });
    print!("{}", bench::targets_table(&lines));
    println!("peak memory {:.1} MB", bench::peak_memory_mb());
    Ok(())
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Modes { scenario, json } => modes_command(scenario.as_deref(), json),
        Command::Run(args) => run_command(args),
        Command::Contact(args) => contact_command(args),
        Command::Steady(args) => steady::run(args),
        Command::Study(args) => study::run(args),
        Command::Analyze(args) => analyze_command(args),
        Command::Plot { file, output } => plot_command(&file, output),
        Command::Replay {
            file,
            output,
            quiet,
        } => replay_command(&file, output, quiet),
        Command::Bench(args) => bench_command(args),
        Command::Inspect {
            file,
            topic,
            field,
            every,
        } => inspect_command(&file, &topic, &field, every),
        Command::Scenario { command } => scenario_command(command),
    }
}

/// `usm modes`.
fn modes_command(scenario: Option<&Path>, json: bool) -> Result<(), CliError> {
    let model = build(scenario)?;
    let tables = modes::mode_tables(&model).map_err(CliError::Runtime)?;
    emit(json, &tables, || tables.to_text());
    Ok(())
}

/// `usm run`: the scenario, the run's options from the flags, the run, its
/// summary; exit code 1 unless it completed.
fn run_command(args: RunArgs) -> Result<(), CliError> {
    // Without a file: the built-in USR60 start-up, not the bare preset
    // (the preset's stuck layer does not start at 41 kHz: README).
    let sc = match args.scenario.as_deref() {
        Some(p) => Scenario::from_file(p).map_err(input)?,
        None => Scenario::default_run(),
    };
    let model = Model::build(&sc).map_err(input)?;
    let options = run_options(&model, &args)?;
    let path = args
        .output
        .unwrap_or_else(|| PathBuf::from(&model.scenario.output.path));
    if args.from.as_deref().is_some_and(|f| same_file(f, &path)) {
        return Err(CliError::Input(format!(
            "-o {}: the warm start reads that file; write to another",
            path.display()
        )));
    }
    let summary = simulate(&model, &options, &path)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary).expect("serialises")
        );
    } else {
        print_summary(&summary);
    }
    match summary.status.as_str() {
        "completed" => Ok(()),
        _ => Err(CliError::Runtime(format!(
            "run {}: {} (the MCAP file {} holds everything up to then)",
            summary.status,
            summary.reason.clone().unwrap_or_default(),
            summary.output
        ))),
    }
}

/// The model's run options with `usm run`'s flags applied, each checked.
fn run_options(model: &Model, args: &RunArgs) -> Result<crate::sim::RunOptions, CliError> {
    let mut options = crate::sim::RunOptions::from_model(model);
    if let Some(d) = args.duration_s {
        if !(d.is_finite() && d > 0.0) {
            return Err(CliError::Input(format!(
                "--duration-s = {d}: must be a finite number > 0"
            )));
        }
        model
            .scenario
            .check_period_bound("--duration-s", d)
            .map_err(input)?;
        options.duration_s = d;
    }
    options.strict = args.strict;
    if let Some(p) = args.layer_points {
        if p < 8 * model.geometry.n_waves {
            return Err(CliError::Input(format!(
                "--layer-points = {p}: must be >= {} (8 per wave)",
                8 * model.geometry.n_waves
            )));
        }
        options.layer_points = p;
    }
    options.show_progress = !args.quiet;
    if let Some(engine) = args.engine {
        options.engine = engine;
    }
    if let Some(file) = &args.from {
        if let Some(t) = args.at {
            if !(t.is_finite() && t >= 0.0) {
                return Err(CliError::Input(format!(
                    "--at = {t}: must be a finite time >= 0 (s)"
                )));
            }
        }
        let c = crate::sim::run::read_checkpoint(file, args.at).map_err(CliError::Input)?;
        c.compatible(model, options.layer_points)
            .map_err(CliError::Input)?;
        options.warm_start = Some(c);
    }
    Ok(options)
}

/// Runs the model into `path`; Ctrl-C ends the run with the file complete.
fn simulate(
    model: &Model,
    options: &crate::sim::RunOptions,
    path: &Path,
) -> Result<crate::sim::RunSummary, CliError> {
    let _ = ctrlc::set_handler(|| {
        crate::sim::run::INTERRUPTED.store(true, std::sync::atomic::Ordering::SeqCst)
    });
    crate::sim::run(model, options, path).map_err(CliError::Runtime)
}

/// `FILE`'s sibling named by its stem and `suffix`.
fn beside(file: &Path, suffix: &str) -> PathBuf {
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    file.with_file_name(format!("{stem}{suffix}"))
}

/// `, it ends early: WHY` for a truncated file that says why.
fn ends_early(stopped_by: &Option<String>) -> String {
    stopped_by
        .as_ref()
        .map(|w| format!(", it ends early: {w}"))
        .unwrap_or_default()
}

/// `usm contact`.
fn contact_command(args: ContactArgs) -> Result<(), CliError> {
    let model = build(args.scenario.as_deref())?;
    let amplitude_um = args.amplitude_um;
    if !(amplitude_um.is_finite() && amplitude_um > 0.0) {
        return Err(CliError::Input(format!(
            "--amplitude-um = {amplitude_um}: must be a finite number > 0"
        )));
    }
    let speed_rpm = args.speed_rpm;
    if !speed_rpm.is_finite() {
        return Err(CliError::Input(format!(
            "--speed-rpm = {speed_rpm}: must be a finite number"
        )));
    }
    let report = contact_report(
        &model,
        amplitude_um * 1e-6,
        speed_rpm,
        args.sweep_speed,
        args.points.max(2),
    )?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("serialises")
        );
    } else {
        print!("{}", report.to_text());
    }
    Ok(())
}

/// `usm analyze`: the window and threshold checked, the report, and its
/// MCAP topics with `--write`.
fn analyze_command(args: AnalyzeArgs) -> Result<(), CliError> {
    let options = analysis_options(&args)?;
    let report = crate::analysis::analyze(&args.file, &options).map_err(CliError::Input)?;
    emit(args.json, &report, || report.to_text());
    if let Some(out) = args.write {
        crate::analysis::write_mcap(&report, &out).map_err(CliError::Runtime)?;
        if !args.json {
            println!("wrote {}", out.display());
        }
    }
    Ok(())
}

fn analysis_options(args: &AnalyzeArgs) -> Result<crate::analysis::AnalysisOptions, CliError> {
    let (from, to) = (args.from, args.to);
    for (name, v) in [("--from", from), ("--to", to)] {
        if let Some(v) = v {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CliError::Input(format!(
                    "{name} = {v}: must be a finite time >= 0 (s)"
                )));
            }
        }
    }
    if let (Some(a), Some(b)) = (from, to) {
        if b <= a {
            return Err(CliError::Input(format!(
                "--to = {b} must be later than --from = {a}"
            )));
        }
    }
    let squeal_threshold_db = args.squeal_threshold_db;
    if !(squeal_threshold_db.is_finite() && squeal_threshold_db < 0.0) {
        return Err(CliError::Input(format!(
            "--squeal-threshold-db = {squeal_threshold_db}: must be finite and < 0 (dB below the main peak)"
        )));
    }
    Ok(crate::analysis::AnalysisOptions {
        from_s: from,
        to_s: to,
        squeal_threshold_db,
        ..Default::default()
    })
}

/// `usm plot`.
fn plot_command(file: &Path, output: Option<PathBuf>) -> Result<(), CliError> {
    let dir = output.unwrap_or_else(|| beside(file, "-plots"));
    let written = plot::plot_run(file, &dir).map_err(CliError::Input)?;
    for w in written {
        println!("{}", w.display());
    }
    Ok(())
}

/// `usm replay`: the recorded scenario, the recorded run's options, the run.
fn replay_command(file: &Path, output: Option<PathBuf>, quiet: bool) -> Result<(), CliError> {
    let summary = crate::record::McapSummary::read(file).map_err(input)?;
    if let crate::record::SummarySource::Scan { stopped_by } = &summary.source {
        let last = summary
            .time_range_ns
            .map_or(0.0, |(_, end)| end as f64 * 1e-9);
        eprintln!(
            "note: {} is truncated (the writer did not finish it; killed?){}: it holds {} complete messages up to t = {last:.6e} s; replaying the recorded scenario in full",
            file.display(),
            ends_early(stopped_by),
            summary.message_count
        );
    }
    let model = recorded_model(file)?;
    let mut options = recorded_options(file, &summary, &model)?;
    options.show_progress = !quiet;
    let path = output.unwrap_or_else(|| beside(file, "-replay.mcap"));
    let s = simulate(&model, &options, &path)?;
    print_summary(&s);
    Ok(())
}

/// The model of the scenario attached to a recorded run.
fn recorded_model(file: &Path) -> Result<Model, CliError> {
    let text = crate::record::read_attachment(file, "scenario.toml").map_err(input)?;
    let text = String::from_utf8(text).map_err(|e| {
        CliError::Input(format!(
            "{}: scenario.toml is not UTF-8: {e}",
            file.display()
        ))
    })?;
    let sc = Scenario::from_toml_str(&text, &format!("{} (scenario.toml)", file.display()))
        .map_err(input)?;
    Model::build(&sc).map_err(input)
}

/// The run options a recorded run's metadata and warm start give.
fn recorded_options(
    file: &Path,
    summary: &crate::record::McapSummary,
    model: &Model,
) -> Result<crate::sim::RunOptions, CliError> {
    let mut options = crate::sim::RunOptions::from_model(model);
    if let Some(meta) = summary.metadata.get("usm") {
        if let Some(v) = meta.get("usm_version") {
            if v != env!("CARGO_PKG_VERSION") {
                eprintln!(
                    "note: recorded with usm {v}, replaying with {}",
                    env!("CARGO_PKG_VERSION")
                );
            }
        }
        if let Some(p) = meta.get("layer_points").and_then(|v| v.parse().ok()) {
            options.layer_points = p;
        }
        if let Some(d) = meta.get("duration_s").and_then(|v| v.parse().ok()) {
            options.duration_s = d;
        }
        if let Some(n) = meta.get("samples_per_period").and_then(|v| v.parse().ok()) {
            options.samples_per_period = n;
        }
        if let Some(e) = meta.get("engine") {
            options.engine = match e.as_str() {
                "envelope" => crate::scenario::SimulationEngine::Envelope,
                _ => crate::scenario::SimulationEngine::MaterialPoint,
            };
        }
    }
    // A warm-started run replays from the same checkpoint.
    if summary.attachment_names().contains(&"warm_start.json") {
        let bytes = crate::record::read_attachment(file, "warm_start.json").map_err(input)?;
        let c: crate::sim::run::Checkpoint = serde_json::from_slice(&bytes)
            .map_err(|e| CliError::Input(format!("{}: warm_start.json: {e}", file.display())))?;
        options.warm_start = Some(c);
    }
    Ok(options)
}

/// `usm bench`: one run of the scheme, after the reference's with
/// `--compare`; or every target with `--targets`.
fn bench_command(args: BenchArgs) -> Result<(), CliError> {
    let scheme_or_default = match &args.scheme {
        Some(s) => bench::parse_scheme(s).map_err(CliError::Input)?,
        None => crate::scenario::IntegrationMethod::default(),
    };
    if args.targets {
        return bench_targets(scheme_or_default, args.relative_tolerance);
    }
    if let Some(d) = args.duration_s {
        if !(d.is_finite() && d > 0.0) {
            return Err(CliError::Input(format!(
                "--duration-s = {d}: must be a finite number > 0"
            )));
        }
    }
    if args.engine == Some(crate::scenario::SimulationEngine::Envelope) {
        print!(
            "{}",
            bench::envelope_bench(args.duration_s).map_err(CliError::Runtime)?
        );
        return Ok(());
    }
    let (law, duration_s) = (&args.law, args.duration_s.unwrap_or(5e-3));
    let law_name = bench::parse_law(law).map_err(CliError::Input)?;
    let pressure = bench::parse_layer_pressure(&args.layer_pressure).map_err(CliError::Input)?;
    if args.convergence {
        return bench_convergence(law_name, law, scheme_or_default, pressure);
    }
    if let Some(p) = args.layer_points_per_wave {
        if p < 8 {
            return Err(CliError::Input(format!(
                "--layer-points-per-wave = {p}: must be an integer >= 8"
            )));
        }
    }
    let layer = bench::LayerSetting {
        points_per_wave: args.layer_points_per_wave,
        pressure,
    };
    let scheme = scheme_or_default;
    let reference = args
        .compare
        .map(|s| bench::parse_scheme(&s))
        .transpose()
        .map_err(CliError::Input)?;
    let sc = bench::scenario(law_name).map_err(CliError::Input)?;
    let model = Model::build(&sc).map_err(input)?;
    let points = layer.points_per_wave.map_or(
        crate::sim::RunOptions::from_model(&model).layer_points,
        |p| p as usize * model.geometry.n_waves,
    );
    println!(
        "usm bench: usr60-dragging, n_waves = {}, N = {}, {points} layer points ({} pressures), law {law}, {:.3} ms",
        model.geometry.n_waves,
        model.stator_basis.harmonics,
        crate::scenario::layer_pressure_name(pressure),
        duration_s * 1e3
    );
    let reference_run = match reference {
        Some(r) => {
            let run = bench::run_with_points(law_name, r, duration_s, None, layer)
                .map_err(CliError::Runtime)?;
            print!("{}", bench::describe(&run));
            Some(run)
        }
        None => None,
    };
    let run = bench::run_with_points(law_name, scheme, duration_s, args.relative_tolerance, layer)
        .map_err(CliError::Runtime)?;
    print!("{}", bench::describe(&run));
    if let Some(reference_run) = &reference_run {
        print!("{}", bench::compare(reference_run, &run));
    }
    let peak = bench::peak_memory_mb();
    println!(
        "peak memory {:.1} MB (target: below {} MB for a 100 ms run)",
        peak,
        bench::TARGET_PEAK_MB
    );
    Ok(())
}

/// `usm bench --convergence`: the study's table and its target line.
fn bench_convergence(
    law: crate::scenario::FrictionLawName,
    law_label: &str,
    scheme: crate::scenario::IntegrationMethod,
    pressure: crate::scenario::LayerPressure,
) -> Result<(), CliError> {
    let duration_s = bench::TARGETS_DURATION_S;
    println!(
        "usm bench --convergence: usr60-dragging over {:.1} ms, law {law_label}, {}, layer pressure {}",
        duration_s * 1e3,
        bench::scheme_name(scheme),
        crate::scenario::layer_pressure_name(pressure)
    );
    let study = bench::convergence(law, scheme, duration_s, pressure, &mut |per_wave| {
        eprintln!("running {per_wave} layer points per wavelength");
    })
    .map_err(CliError::Runtime)?;
    print!("{}", study.to_text());
    print!("{}", bench::targets_table(&[study.target_line()]));
    Ok(())
}

/// `usm inspect`: a header, then one line per `every`-th message of `topic`.
fn inspect_command(
    file: &Path,
    topic: &str,
    field: &[String],
    every: usize,
) -> Result<(), CliError> {
    let summary = crate::record::McapSummary::read(file).map_err(input)?;
    println!(
        "# {}: {} messages, status {:?}",
        file.display(),
        summary.message_count,
        summary.run_status()
    );
    if let crate::record::SummarySource::Scan { stopped_by } = &summary.source {
        println!(
            "# truncated: the writer did not finish the file (killed?){}; showing the {} complete messages it holds",
            ends_early(stopped_by),
            summary.message_count
        );
    }
    let mut k = 0usize;
    let mut bad = None;
    let result = crate::record::for_each_message(file, Some(topic), |m| {
        if k % every.max(1) == 0 {
            match m.json::<serde_json::Value>() {
                Ok(v) => {
                    let obj = v.as_object().cloned().unwrap_or_default();
                    let mut line = format!("{:.9}", m.time_ns as f64 * 1e-9);
                    for (name, value) in obj.iter() {
                        if (field.is_empty() && value.is_number()) || field.contains(name) {
                            line.push_str(&format!(" {name}={value}"));
                        }
                    }
                    println!("{line}");
                }
                Err(e) => {
                    bad = Some(format!("{topic} at {} ns is not JSON: {e}", m.time_ns));
                    return std::ops::ControlFlow::Break(());
                }
            }
        }
        k += 1;
        std::ops::ControlFlow::Continue(())
    });
    if let Some(b) = bad {
        return Err(CliError::Input(b));
    }
    match result {
        Ok(_) => {}
        // A truncated file: what it holds was printed; the header said so.
        Err(_) if matches!(summary.source, crate::record::SummarySource::Scan { .. }) => {}
        Err(e) => return Err(input(e)),
    }
    Ok(())
}

/// `usm scenario check | show | reference`.
fn scenario_command(command: ScenarioCommand) -> Result<(), CliError> {
    match command {
        ScenarioCommand::Check { file, json } => {
            let model = build(Some(&file))?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&model.parameters).expect("serialises")
                );
            } else {
                println!("{}: valid", file.display());
                print!("{}", model.parameters.to_table());
            }
            Ok(())
        }
        ScenarioCommand::Reference => {
            print!("{}", reference_markdown());
            Ok(())
        }
        ScenarioCommand::Show { preset } => {
            let sc = Scenario::preset(&preset).map_err(input)?;
            print!("{}", preset_toml(&sc));
            Ok(())
        }
    }
}

/// A preset written out with every motor value explicit and its source as a comment.
fn preset_toml(sc: &Scenario) -> String {
    let (params, _) = sc.motor_parameters().expect("preset resolves");
    let mut out = String::from("# usm scenario: every value of the preset written out.\n");
    let mut rest = sc.clone();
    rest.motor = Default::default();
    let text = rest.to_toml_string();
    // Header keys (name, preset...) come before the first table.
    let (head, tables) = match text.find("\n[") {
        Some(i) => (&text[..=i], &text[i + 1..]),
        None => (text.as_str(), ""),
    };
    out.push_str(head);
    out.push_str("\n[motor]\n");
    for (spec, (name, value)) in crate::scenario::MOTOR_PARAMETERS
        .iter()
        .zip(params.values())
    {
        out.push_str(&format!(
            "# [{}] {}\n{name} = {value:e}\n",
            spec.unit, spec.source
        ));
    }
    out.push('\n');
    out.push_str(tables.trim_start_matches("[motor]\n\n"));
    out
}

/// Markdown tables of the scalar parameters (the README's scenario reference).
fn reference_markdown() -> String {
    let preset = crate::scenario::MotorParameters::usr60();
    let mut out = String::from(
        "| `[motor]` key | unit | usr60 value | source or choice |\n|---|---|---|---|\n",
    );
    for (spec, (_, value)) in crate::scenario::MOTOR_PARAMETERS
        .iter()
        .zip(preset.values())
    {
        out.push_str(&format!(
            "| `{}` | {} | {value:e} | {} |\n",
            spec.name, spec.unit, spec.source
        ));
    }
    out.push_str(
        "\n| `[overrides]` key | unit | meaning (used as given when set) |\n|---|---|---|\n",
    );
    for spec in crate::scenario::OVERRIDE_PARAMETERS {
        out.push_str(&format!(
            "| `{}` | {} | {} |\n",
            spec.name, spec.unit, spec.source
        ));
    }
    out
}

fn print_summary(s: &crate::sim::RunSummary) {
    println!(
        "run {}: {:.3} ms simulated in {:.2} s wall",
        s.status,
        s.simulated_s * 1e3,
        s.wall_s
    );
    println!(
        "  mean speed          {:10.2} rpm   (last 20 % of the run)",
        s.mean_speed_rpm
    );
    println!("  mean torque         {:10.4} N m", s.mean_torque_nm);
    println!("  input power         {:10.3} W", s.mean_input_power_w);
    println!("  output power        {:10.3} W", s.mean_output_power_w);
    println!("  efficiency          {:10.2} %", 100.0 * s.efficiency);
    println!("  topology events     {:10}", s.topology_events);
    println!("  point switch events {:10}", s.point_switch_events);
    println!(
        "  steps               {:10} accepted, {} rejected, {} rhs evaluations",
        s.accepted_steps, s.rejected_steps, s.rhs_evaluations
    );
    println!(
        "  energy balance      {:10.2e} of the energy supplied (input + preload work + the rig's work)",
        s.energy_balance_residual
    );
    println!("  samples             {:10} -> {}", s.samples, s.output);
    if s.engine == "envelope" {
        println!(
            "  averaging error     {:10.2e} at most (the neglected inertia of the operating wave's change against the retained; warns above {})",
            s.averaging_error_worst,
            crate::envelope::AVERAGING_WARNING
        );
        if s.energy_balance_worst > s.balance_tolerance {
            println!(
                "note: the envelope's energy balance reached {:.2e} of the energy supplied: the averaged flow closes it to the order of its averaging error, not to simulation.balance_tolerance (docs/envelope.md)",
                s.energy_balance_worst
            );
        }
    } else if let Some(at) = s.balance_exceeded_at_s {
        println!(
            "warning: the energy balance exceeded simulation.balance_tolerance = {:e} first at t = {:.6e} s (worst {:.2e}): the run is not accurate from there; tighten simulation.relative_tolerance or see the README's known limitations",
            s.balance_tolerance, at, s.energy_balance_worst
        );
    }
}

/// Output of `usm contact` (full-ring torque, per-wave forces).
#[derive(serde::Serialize)]
struct ContactReport {
    amplitude_um: f64,
    frequency_hz: f64,
    wave_speed_m_s: f64,
    rigid_rotor_speed_limit_rpm: f64,
    law: String,
    points: Vec<ContactRow>,
}

#[derive(serde::Serialize)]
struct ContactRow {
    speed_rpm: f64,
    torque_nm: f64,
    normal_force_per_wave_n: f64,
    tangential_force_per_wave_n: f64,
    slip_power_w: f64,
    layer_viscous_power_w: f64,
    contact_fraction: f64,
    stick_fraction: f64,
    /// Zones as `[entry, exit]` in fractions of a wavelength, with subzones `(kind, start, end)`.
    zones: Vec<ContactZoneRow>,
}

#[derive(serde::Serialize)]
struct ContactZoneRow {
    entry_wavelengths: f64,
    exit_wavelengths: f64,
    subzones: Vec<(String, f64, f64)>,
}

impl ContactReport {
    fn to_text(&self) -> String {
        let mut out = format!(
            "Steady contact: travelling wave {:.3} um at {:.1} Hz (wave speed {:.1} m/s), rigid rotor, {} friction\n\
             rigid-rotor speed limit (seed eq. 3.55): {:.2} rpm; torque for the full ring, forces per wave\n\n",
            self.amplitude_um, self.frequency_hz, self.wave_speed_m_s, self.law, self.rigid_rotor_speed_limit_rpm
        );
        out.push_str(&format!(
            "{:>10}  {:>10}  {:>10}  {:>10}  {:>9}  {:>9}  {:>7}  {:>7}  zones [entry, exit] in wavelengths (subzones)\n",
            "speed rpm", "torque Nm", "N/wave N", "T/wave N", "slip W", "visc W", "contact", "stick"
        ));
        for r in &self.points {
            let zones: Vec<String> = r
                .zones
                .iter()
                .map(|z| {
                    let subs: Vec<String> = z
                        .subzones
                        .iter()
                        .map(|(k, a, b)| format!("{k} {a:.4}..{b:.4}"))
                        .collect();
                    format!(
                        "[{:.4}, {:.4}] ({})",
                        z.entry_wavelengths,
                        z.exit_wavelengths,
                        subs.join(", ")
                    )
                })
                .collect();
            out.push_str(&format!(
                "{:>10.3}  {:>10.5}  {:>10.4}  {:>10.5}  {:>9.4}  {:>9.4}  {:>7.4}  {:>7.4}  {}\n",
                r.speed_rpm,
                r.torque_nm,
                r.normal_force_per_wave_n,
                r.tangential_force_per_wave_n,
                r.slip_power_w,
                r.layer_viscous_power_w,
                r.contact_fraction,
                r.stick_fraction,
                zones.join(" ")
            ));
        }
        out
    }
}

fn contact_report(
    model: &Model,
    amplitude_m: f64,
    speed_rpm: f64,
    sweep: bool,
    points: usize,
) -> Result<ContactReport, CliError> {
    use crate::contact::{speed_torque_sweep, AxialCondition, ContactOptions, TravellingWaveSetup};
    let sc = &model.scenario;
    let params = crate::steady::contact_parameters(model);
    let omega = 2.0 * std::f64::consts::PI * sc.excitation.frequency_hz;
    let k_op = model.geometry.operating_wave_number();
    let wave_speed = omega / k_op;
    let setup = TravellingWaveSetup {
        length_m: model.geometry.model_length_m,
        harmonics: model.stator_basis.harmonics,
        mode: model.geometry.n_waves,
        amplitude_m,
        wave_speed_m_s: wave_speed,
        precompression_m: 0.0,
        axial: AxialCondition::NormalForce {
            force_n: model.model_preload_n,
        },
    };
    let r = model.geometry.contact_radius_m;
    let rpm_per_m_s = 60.0 / (2.0 * std::f64::consts::PI * r);
    // Seed eq. (3.55): crest speed of the stator surface, a k^2 A v_w = a k A Omega.
    let limit_m_s = model.stator.contact_offset_m * k_op * amplitude_m * omega;
    let speeds_rpm: Vec<f64> = if sweep {
        (0..points)
            .map(|i| limit_m_s * rpm_per_m_s * i as f64 / (points - 1) as f64)
            .collect()
    } else {
        vec![speed_rpm]
    };
    // Motor convention: the forward wave drives the rotor towards -x.
    let speeds_m_s: Vec<f64> = speeds_rpm.iter().map(|v| -v / rpm_per_m_s).collect();
    let result = speed_torque_sweep(&params, &ContactOptions::default(), &setup, &speeds_m_s)
        .map_err(|e| CliError::Input(e.to_string()))?;
    let frac = model.geometry.ring_fraction;
    let waves = model.geometry.n_waves as f64;
    let lambda = model.geometry.wavelength_m;
    let rows = result
        .iter()
        .zip(&speeds_rpm)
        .map(|(p, &v)| ContactRow {
            speed_rpm: v,
            torque_nm: -p.rotor_force_n * r / frac,
            normal_force_per_wave_n: p.normal_force_n / waves,
            tangential_force_per_wave_n: -p.tangential_force_n / waves,
            slip_power_w: p.slip_loss_w / frac,
            layer_viscous_power_w: (p.viscous_loss_zone_w + p.viscous_loss_free_w) / frac,
            contact_fraction: p.contact_fraction,
            stick_fraction: p.stick_fraction,
            zones: {
                let mut zones: Vec<_> = p.zones.iter().collect();
                // Report zones in order of position (the solver keeps sweep order).
                zones.sort_by(|a, b| a.exit_x_m.total_cmp(&b.exit_x_m));
                zones
            }
            .into_iter()
            .map(|z| ContactZoneRow {
                entry_wavelengths: z.entry_x_m / lambda,
                exit_wavelengths: z.exit_x_m / lambda,
                subzones: z
                    .subzones
                    .iter()
                    .map(|s| {
                        (
                            format!("{:?}", s.kind).to_lowercase(),
                            s.start_x_m / lambda,
                            s.end_x_m / lambda,
                        )
                    })
                    .collect(),
            })
            .collect(),
        })
        .collect();
    Ok(ContactReport {
        amplitude_um: amplitude_m * 1e6,
        frequency_hz: sc.excitation.frequency_hz,
        wave_speed_m_s: wave_speed,
        rigid_rotor_speed_limit_rpm: limit_m_s * rpm_per_m_s,
        law: format!("{:?}", sc.friction.law).to_lowercase(),
        points: rows,
    })
}
