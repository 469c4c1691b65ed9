//! The run loop: integrate in segments, sample, write MCAP, show progress,
//! stop cleanly on failure or interruption.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::Serialize;

use super::output::{
    open_recorder, write_checkpoint, write_log, write_sample, write_topology_events, Channels,
    SampleBuffer, SampleTrack,
};
use super::profile::RhsProfile;
use super::system::{drive_from_scenario, Layout, MotorSystem};
use crate::integrate::{Integrator, Method, Settings, Tolerance};
use crate::model::Model;
use crate::record::{Recorder, RunStatus};
use crate::scenario::Scenario;

/// Options of one run (from the scenario and the command line).
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub duration_s: f64,
    pub samples_per_period: u32,
    pub layer_points: usize,
    pub rtol: f64,
    pub method: Method,
    pub show_progress: bool,
    /// Stop the run where the energy balance first exceeds its bound.
    pub strict: bool,
    /// Start from this checkpoint of an earlier run instead of rest; the run
    /// then covers `[checkpoint.t_s, checkpoint.t_s + duration_s]`.
    pub warm_start: Option<Checkpoint>,
    /// Time the rhs stages ([`RhsProfile`]); `usm bench` sets it.
    pub profile_rhs: bool,
    /// The transient engine (`simulation.engine`, `usm run --engine`).
    pub engine: crate::scenario::SimulationEngine,
}

/// The complete state of a run at a segment boundary: what `/checkpoint`
/// stores and a warm start resumes from (see [`Checkpoint::compatible`]).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Checkpoint {
    pub t_s: f64,
    pub layer_points: usize,
    /// Integrator state: time, state vector (modes, rotor, layer points and
    /// their modes, energy accumulators), next step size, sampling position.
    pub integrator: crate::integrate::ResumePoint,
    /// The smoothed law's per-point warm start (the rhs's only memory).
    pub point_rates_m_s: Vec<f64>,
    /// Per-point contact state of the last sample (for `/contact.point_switches`).
    pub point_states: Vec<u8>,
    /// Stored energy at the original start (the balance's reference).
    pub stored0_j: f64,
    /// Drive phase `phi(t)` at the checkpoint (rad).
    pub drive_phase_rad: f64,
    /// The original run's scenario (TOML), whose model the warm start keeps.
    pub scenario_toml: String,
}

impl Checkpoint {
    /// Refuses a model that differs from the checkpoint's: every resolved
    /// parameter (`[motor]`, `[overrides]`, calibration), the sections
    /// `model`, `preload` and `friction`, and the layer points must be equal.
    /// The error names the first differing field with both values.
    pub fn compatible(&self, model: &Model, layer_points: usize) -> Result<(), String> {
        let old = Scenario::from_toml_str(&self.scenario_toml, "checkpoint scenario")
            .map_err(|e| e.to_string())?;
        let keep = "a warm start keeps the model (change only excitation, load, schedule, simulation and output)";
        if layer_points != self.layer_points {
            return Err(format!(
                "layer points = {layer_points}: the checkpoint's run has {}; {keep}",
                self.layer_points
            ));
        }
        let (was, is) = (
            old.simulation.layer_pressure,
            model.scenario.simulation.layer_pressure,
        );
        if was != is {
            return Err(format!(
                "simulation.layer_pressure = {}: the checkpoint's run has {}; a warm start keeps the layer's discretization",
                crate::scenario::layer_pressure_name(is),
                crate::scenario::layer_pressure_name(was)
            ));
        }
        let old_model = Model::build(&old).map_err(|e| e.to_string())?;
        for (a, b) in old_model
            .parameters
            .entries
            .iter()
            .zip(&model.parameters.entries)
        {
            if a.name != b.name || a.value.to_bits() != b.value.to_bits() {
                return Err(format!(
                    "{} = {:e} {}: the checkpoint's run has {:e}; {keep}",
                    b.name, b.value, b.unit, a.value
                ));
            }
        }
        let a = serde_json::to_value(&old).map_err(|e| e.to_string())?;
        let b = serde_json::to_value(&model.scenario).map_err(|e| e.to_string())?;
        for section in ["model", "preload", "friction"] {
            if let Some(path) = first_difference(&a[section], &b[section], section) {
                return Err(format!(
                    "{path} = {}: the checkpoint's run has {}; {keep}",
                    value_at(&b, &path),
                    value_at(&a, &path)
                ));
            }
        }
        Ok(())
    }
}

fn first_difference(a: &serde_json::Value, b: &serde_json::Value, path: &str) -> Option<String> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                first_difference(
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                    &format!("{path}.{k}"),
                )
            })
        }
        _ if a == b => None,
        _ => Some(path.to_string()),
    }
}

fn value_at(v: &serde_json::Value, path: &str) -> String {
    let mut cur = v;
    for k in path.split('.') {
        cur = &cur[k];
    }
    match cur {
        serde_json::Value::Null => "(not set)".to_string(),
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Reads the checkpoint of `file` at motor time `at_s` (the last one at or
/// before it), or its last checkpoint.
pub fn read_checkpoint(file: &Path, at_s: Option<f64>) -> Result<Checkpoint, String> {
    let all: Vec<(u64, Checkpoint)> = crate::record::read_messages_as(file, "/checkpoint")
        .map_err(|e| {
            format!("{e} (a warm start needs a file written by usm run with checkpoints)")
        })?;
    let pick = match at_s {
        None => all.last(),
        Some(t) => all
            .iter()
            .rev()
            .find(|(_, c)| c.t_s <= t * (1.0 + 1e-12) + 1e-15),
    };
    pick.map(|(_, c)| c.clone()).ok_or_else(|| {
        let times: Vec<String> = all.iter().map(|(_, c)| format!("{:e}", c.t_s)).collect();
        let which = at_s.map_or(String::new(), |t| format!(" at or before t = {t:e} s"));
        let listed = if times.is_empty() {
            "none".to_string()
        } else {
            times.join(", ")
        };
        format!(
            "{}: no checkpoint{which} (checkpoints at: {listed})",
            file.display()
        )
    })
}

impl RunOptions {
    pub fn from_model(model: &Model) -> Self {
        let s = &model.scenario;
        Self {
            duration_s: s.simulation.duration_s,
            samples_per_period: s.output.samples_per_period,
            layer_points: s.simulation.layer_points_per_wave.unwrap_or(64) as usize
                * model.geometry.n_waves,
            rtol: s.simulation.relative_tolerance,
            method: match s.simulation.scheme {
                crate::scenario::IntegrationMethod::Dop853 => Method::Dop853,
                crate::scenario::IntegrationMethod::Dopri5 => Method::Dopri5,
                crate::scenario::IntegrationMethod::Ark548 => Method::Ark548,
            },
            show_progress: true,
            strict: false,
            warm_start: None,
            profile_rhs: false,
            engine: s.simulation.engine,
        }
    }
}

/// End-of-run figures.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RunSummary {
    /// `simulation.engine` of the run.
    pub engine: String,
    pub status: String,
    pub reason: Option<String>,
    pub simulated_s: f64,
    pub wall_s: f64,
    /// Averages over the last 20 % of the run.
    pub mean_speed_rpm: f64,
    pub mean_torque_nm: f64,
    pub mean_input_power_w: f64,
    pub mean_output_power_w: f64,
    pub efficiency: f64,
    pub topology_events: u64,
    /// Located stick/slip switches of single layer points (switched Coulomb).
    pub point_switch_events: u64,
    pub accepted_steps: u64,
    pub rejected_steps: u64,
    pub rhs_evaluations: u64,
    /// Trial steps whose largest weighted error estimate lay in each state
    /// group (what set the step size): see [`StepLimiters`].
    pub step_limiters: StepLimiters,
    /// Energy balance residual / energy supplied (input and preload work) at the last sample.
    pub energy_balance_residual: f64,
    /// Largest |residual| / energy supplied over the samples, the bound, and
    /// the first sample time it was exceeded.
    pub energy_balance_worst: f64,
    pub balance_tolerance: f64,
    pub balance_exceeded_at_s: Option<f64>,
    pub samples: u64,
    pub output: String,
    /// Wall time of the rhs stages, when [`RunOptions::profile_rhs`] is set.
    pub rhs_profile: RhsProfile,
    /// The envelope engine's largest averaging error estimate (0 for the
    /// material-point engine).
    pub averaging_error_worst: f64,
}

/// Trial steps grouped by the part of the state whose error estimate was
/// the largest (so it set the step size).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StepLimiters {
    /// Stator and rotor modal coordinates and velocities.
    pub structure: u64,
    /// Rotor position and speed.
    pub rotor_rigid: u64,
    /// Shear states of the layer points.
    pub layer_shear: u64,
    /// Energy accumulators.
    pub energy: u64,
}

impl StepLimiters {
    pub fn from_dominance(layout: &Layout, counts: &[u64]) -> Self {
        let sum = |r: std::ops::Range<usize>| -> u64 { r.filter_map(|i| counts.get(i)).sum() };
        Self {
            structure: sum(0..layout.c()),
            rotor_rigid: sum(layout.c()..layout.c() + 2),
            layer_shear: sum(layout.shear()) + sum(layout.modes()),
            energy: sum(layout.energy()),
        }
    }

    pub fn total(&self) -> u64 {
        self.structure + self.rotor_rigid + self.layer_shear + self.energy
    }
}

/// The energy balance's entries of the file's `run_status` metadata.
pub(crate) fn balance_metadata(
    balance_tolerance: f64,
    worst: f64,
    exceeded_at_s: Option<f64>,
) -> BTreeMap<String, String> {
    let mut extra = BTreeMap::from([
        (
            "balance_tolerance".to_string(),
            format!("{balance_tolerance:e}"),
        ),
        ("balance_worst".to_string(), format!("{worst:e}")),
    ]);
    if let Some(at) = exceeded_at_s {
        extra.insert("balance_exceeded_at_s".to_string(), format!("{at:e}"));
    }
    extra
}

/// Set by the SIGINT handler; checked between segments.
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Accepted steps after which a segment pauses to write and flush what it
/// sampled (a deterministic count, so reruns take the same steps): with the
/// default scheme about 0.5-2 s of wall time, the most a killed run loses.
pub const PAUSE_STEPS: u64 = 2000;

/// Integrator settings of a run: per-component absolute tolerances scaled
/// to the physical size of each state (modal amplitudes ~1 um at 40 kHz,
/// layer shear, energies of the model strip), sampling on the output grid,
/// and steps below a quarter period.
pub fn integrator_settings(model: &Model, layout: &Layout, options: &RunOptions) -> Settings {
    let period = 1.0 / model.scenario.excitation.frequency_hz;
    let dt_sample = period / options.samples_per_period as f64;
    let mut settings = Settings::new(options.method).with_sampling_interval(0.0, dt_sample);
    let amp = 1e-6;
    let omega = 2.0 * std::f64::consts::PI * model.scenario.excitation.frequency_hz;
    let mut atol = vec![0.0; layout.dim()];
    for i in layout.qs().chain(layout.qr()) {
        atol[i] = 1e-6 * amp;
    }
    for i in layout.vs().chain(layout.vr()) {
        atol[i] = 1e-6 * amp * omega;
    }
    atol[layout.c()] = 1e-9;
    atol[layout.cd()] = 1e-7;
    for i in layout.shear() {
        atol[i] = 1e-13;
    }
    // Point modes are constant between events (derivative zero).
    for i in layout.modes() {
        atol[i] = 1.0;
    }
    // Energies of the model strip are micro- to millijoules; the accumulators
    // must resolve the balance to 1e-6 of the input from the first period on.
    // The error norm is the RMS over all components, so one component may
    // carry sqrt(dim) times the tolerance unseen: the accumulators, which the
    // balance checks, meet the tolerance on their own.
    let dilution = (layout.dim() as f64).sqrt();
    let mut rtol = vec![options.rtol; layout.dim()];
    for i in layout.energy() {
        atol[i] = 1e-18 / dilution;
        rtol[i] = options.rtol / dilution;
    }
    settings.rtol = Tolerance::PerComponent(rtol);
    settings.atol = Tolerance::PerComponent(atol);
    settings.h_max = period / 4.0;
    settings.samples_at_step_ends = true;
    settings.pause_after_accepted = PAUSE_STEPS;
    settings
}

/// Runs the scenario of `model` and writes `output`. The MCAP file is always
/// finished (completed, failed with the reason, or interrupted).
pub fn run(model: &Model, options: &RunOptions, output: &Path) -> Result<RunSummary, String> {
    if options.engine == crate::scenario::SimulationEngine::Envelope {
        return crate::envelope::record::run(model, options, output);
    }
    let wall = Instant::now();
    let mut run = RunLoop::open(model, options, output)?;
    let progress = progress_bar(options);
    if let Some(c) = &options.warm_start {
        run.resume(c)?;
    }
    while run.t < run.end_s {
        if let Some(stop) = run.stop_before_segment(&wall) {
            run.status = stop;
            // The last segment ended normally: its end is a valid restart point.
            run.checkpoint()?;
            break;
        }
        if !run.segment()? {
            break;
        }
        if let Some(pb) = &progress {
            pb.set_position(((run.t - run.t_start) * 1e6).round() as u64);
            pb.set_message(format!(
                "{} topology events, {:.1} rpm",
                run.tally.events, run.tally.last_speed
            ));
        }
        let _ = run.rec.flush();
    }
    if let Some(pb) = &progress {
        pb.finish_and_clear();
    }
    run.finish(&wall)
}

pub(crate) fn progress_bar(options: &RunOptions) -> Option<indicatif::ProgressBar> {
    options.show_progress.then(|| {
        let pb = indicatif::ProgressBar::new((options.duration_s * 1e6).round() as u64);
        pb.set_style(
            indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} us motor time, {msg} (ETA {eta})")
                .expect("template"),
        );
        pb
    })
}

/// One segment of the run: integrated to `end_s`, after which the run
/// goes on from `next_s` (a schedule breakpoint's own time), with a
/// checkpoint at the end when one is due.
#[derive(Debug, Clone, Copy)]
struct Segment {
    end_s: f64,
    next_s: f64,
    checkpoint_due: bool,
}

/// What the samples add up to over the run: the summary's counts and the
/// energy balance's worst residual.
#[derive(Debug, Default)]
struct Tally {
    events: u64,
    samples: u64,
    last_balance: f64,
    worst_balance: f64,
    balance_exceeded_at: Option<f64>,
    last_speed: f64,
}

/// The run in progress: the model's system, the integrator, the file and
/// what has been written so far. Each stage of the loop is a method.
struct RunLoop<'m> {
    model: &'m Model,
    options: &'m RunOptions,
    system: MotorSystem<'m>,
    integrator: Integrator,
    rec: Recorder,
    ch: Channels,
    track: SampleTrack,
    buffer: SampleBuffer,
    y: Vec<f64>,
    t: f64,
    t_start: f64,
    end_s: f64,
    /// Short segments: SIGINT and progress are checked between them, and
    /// the file is flushed; a segment also pauses every PAUSE_STEPS steps.
    segment_s: f64,
    paused: Option<Segment>,
    breakpoints: Vec<f64>,
    /// The scenario the checkpoints store (a warm start keeps the original run's).
    scenario_toml: String,
    status: RunStatus,
    tally: Tally,
}

impl<'m> RunLoop<'m> {
    /// The system at rest (or before its warm start), the file with its
    /// channels, the integrator.
    fn open(model: &'m Model, options: &'m RunOptions, output: &Path) -> Result<Self, String> {
        let (excitation, load) = drive_from_scenario(&model.scenario);
        let mut system = MotorSystem::new(model, excitation, load, options.layer_points)
            .map_err(|e| e.to_string())?;
        system.ws.profile.enabled = options.profile_rhs;
        let (rec, ch) = open_recorder(model, options, output)?;
        let period = 1.0 / model.scenario.excitation.frequency_hz;
        let layout = system.layout;
        let integrator = Integrator::new(integrator_settings(model, &layout, options));
        let mut y = system.initial_state();
        system.start_accumulators(0.0, &mut y);
        let stored0_j = system.stored_energy(0.0, &y);
        let t_start = options.warm_start.as_ref().map_or(0.0, |c| c.t_s);
        let breakpoints = system.schedule_breakpoints();
        let scenario_toml = options.warm_start.as_ref().map_or_else(
            || model.scenario.to_toml_string(),
            |c| c.scenario_toml.clone(),
        );
        Ok(Self {
            model,
            options,
            system,
            integrator,
            rec,
            ch,
            track: SampleTrack {
                scratch: vec![0.0; layout.dim()],
                tail: Vec::new(),
                tail_from_s: t_start + 0.8 * options.duration_s,
                stored0_j,
                prev_states: Vec::new(),
            },
            buffer: SampleBuffer {
                times: Vec::new(),
                states: Vec::new(),
                change_times: Vec::new(),
                change_states: Vec::new(),
            },
            y,
            t: 0.0,
            t_start,
            end_s: t_start + options.duration_s,
            segment_s: (5.0 * period).min(options.duration_s),
            paused: None,
            breakpoints,
            scenario_toml,
            status: RunStatus::Completed,
            tally: Tally::default(),
        })
    }

    /// Continues from checkpoint `c`: its state, its drive phase, its
    /// integrator and rhs memory; the restart state is the file's first
    /// sample.
    fn resume(&mut self, c: &Checkpoint) -> Result<(), String> {
        let dim = self.system.layout.dim();
        if c.integrator.y.len() != dim {
            return Err(format!(
                "the checkpoint holds {} state variables, this model has {dim}",
                c.integrator.y.len()
            ));
        }
        self.t = c.t_s;
        self.y.copy_from_slice(&c.integrator.y);
        self.track.stored0_j = c.stored0_j;
        // The drive goes on with the phase it had: a changed frequency or
        // schedule would otherwise jump the phase at the restart.
        let phase_here = self.system.excitation.at(self.t).phase_rad;
        if phase_here != c.drive_phase_rad {
            self.system.excitation.start_phase_rad += c.drive_phase_rad - phase_here;
        }
        // The restart state as the file's first sample; then the memory of
        // the uninterrupted run.
        write_sample(
            &mut self.rec,
            &self.ch,
            &mut self.system,
            self.t,
            &self.y,
            &mut self.track,
        )?;
        self.tally.samples += 1;
        self.integrator.resume(&c.integrator);
        self.system.set_warm_start_rates(&c.point_rates_m_s);
        self.track.prev_states = c.point_states.clone();
        Ok(())
    }

    /// Why the run stops before the next segment, if it does: SIGINT, or
    /// (from the end of the first segment on, when a restart point exists)
    /// the wall-time or step limit.
    fn stop_before_segment(&self, wall: &Instant) -> Option<RunStatus> {
        let t = self.t;
        if INTERRUPTED.load(Ordering::SeqCst) {
            return Some(RunStatus::Interrupted {
                reason: format!("interrupted (SIGINT) at t = {t:.6e} s"),
            });
        }
        if t <= self.t_start {
            return None;
        }
        let sim = &self.model.scenario.simulation;
        let steps = {
            let st = self.integrator.total_stats();
            st.accepted_steps + st.rejected_steps
        };
        let why = if let Some(w) = sim.max_wall_s.filter(|&w| wall.elapsed().as_secs_f64() > w) {
            format!("simulation.max_wall_s = {w} reached")
        } else if let Some(m) = sim.max_steps.filter(|&m| steps > m) {
            format!("simulation.max_steps = {m} reached ({steps} steps)")
        } else {
            return None;
        };
        Some(RunStatus::Interrupted {
            reason: format!("{why} at t = {t:.6e} s"),
        })
    }

    /// The next segment: a paused one goes on to its own end; otherwise
    /// `segment_s` on, shortened to a due checkpoint or to just before a
    /// schedule breakpoint.
    fn plan_segment(&mut self) -> Segment {
        if let Some(paused) = self.paused.take() {
            return paused;
        }
        let t = self.t;
        let mut end_s = (t + self.segment_s).min(self.end_s);
        // Checkpoints at multiples of output.checkpoint_every_s end a segment.
        let mut checkpoint_due = false;
        if let Some(every) = self.model.scenario.output.checkpoint_every_s {
            let next = ((t / every).floor() + 1.0) * every;
            if next <= end_s {
                end_s = next;
                checkpoint_due = true;
            }
        }
        // A schedule step or kink ends the segment just before it (every stage
        // sees the values before it) and the next one starts at it.
        let mut next_s = end_s;
        if let Some(&b) = self.breakpoints.iter().find(|&&b| b > t && b <= end_s) {
            end_s = f64::from_bits(b.to_bits() - 1).max(t);
            next_s = b;
        }
        Segment {
            end_s,
            next_s,
            checkpoint_due,
        }
    }

    /// Integrates one segment and writes what it sampled; false when the
    /// run ends here (failed, or stopped by `--strict`).
    fn segment(&mut self) -> Result<bool, String> {
        let segment = self.plan_segment();
        self.buffer.clear();
        let result = self.integrator.integrate(
            &mut self.system,
            self.t,
            &self.y,
            segment.end_s,
            &mut self.buffer,
        );
        // The samples' evaluations below must not change the rhs's memory
        // (the smoothed law's warm start) that the continuation sees.
        let paused = matches!(&result, Ok(stats) if stats.paused);
        let rhs_memory = paused.then(|| self.system.warm_start_rates().to_vec());
        // Written also when the segment failed.
        if self.record_segment()? {
            return Ok(false);
        }
        match result {
            Ok(_) if paused => {
                self.t = self.integrator.time();
                self.y.copy_from_slice(self.integrator.state());
                self.paused = Some(segment);
                if let Some(rates) = &rhs_memory {
                    self.system.set_warm_start_rates(rates);
                }
            }
            Ok(_) => {
                self.t = segment.next_s;
                self.y.copy_from_slice(self.integrator.state());
                if segment.checkpoint_due || self.t >= self.end_s {
                    self.checkpoint()?;
                }
            }
            Err(e) => {
                self.status = RunStatus::Failed {
                    reason: format!("integration failed: {e}"),
                };
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// Writes the segment's samples, with the topology events in time
    /// order between them, and checks the energy balance at each; true when
    /// `--strict` stops the run at a sample.
    fn record_segment(&mut self) -> Result<bool, String> {
        let dim = self.system.layout.dim();
        let tolerance = self.model.scenario.simulation.balance_tolerance;
        let mut next_change = 0;
        for k in 0..self.buffer.times.len() {
            let ts = self.buffer.times[k];
            let upto = next_change
                + self.buffer.change_times[next_change..]
                    .iter()
                    .take_while(|c| c.1 <= ts)
                    .count();
            self.write_events(next_change..upto)?;
            next_change = upto;
            let ys = &self.buffer.states[k * dim..(k + 1) * dim];
            let (balance, speed) = write_sample(
                &mut self.rec,
                &self.ch,
                &mut self.system,
                ts,
                ys,
                &mut self.track,
            )?;
            let tally = &mut self.tally;
            tally.last_balance = balance;
            tally.last_speed = speed;
            tally.samples += 1;
            tally.worst_balance = tally.worst_balance.max(balance.abs());
            if balance.abs() > tolerance && tally.balance_exceeded_at.is_none() {
                tally.balance_exceeded_at = Some(ts);
                if self.options.strict {
                    self.status = RunStatus::Failed {
                        reason: format!(
                            "energy balance residual {balance:.3e} of the energy supplied exceeds simulation.balance_tolerance = {tolerance:e} at t = {ts:.6e} s (--strict)"
                        ),
                    };
                    self.t = ts;
                    return Ok(true);
                }
            }
        }
        let n_changes = self.buffer.change_times.len();
        self.write_events(next_change..n_changes)?;
        Ok(false)
    }

    /// The segment's located topology changes `range`, as `/events`.
    fn write_events(&mut self, range: std::ops::Range<usize>) -> Result<(), String> {
        self.tally.events += write_topology_events(
            &mut self.rec,
            self.ch.events,
            self.ch.log,
            &mut self.system,
            &self.buffer,
            range,
        )?;
        Ok(())
    }

    /// `/checkpoint` at the current time, the end of a segment.
    fn checkpoint(&mut self) -> Result<(), String> {
        write_checkpoint(
            &mut self.rec,
            self.ch.checkpoint,
            &self.integrator,
            &self.system,
            self.t,
            self.options.layer_points,
            &self.track.prev_states,
            self.track.stored0_j,
            &self.scenario_toml,
        )
    }

    /// The run's last log lines, the finished file, the summary.
    fn finish(mut self, wall: &Instant) -> Result<RunSummary, String> {
        let t = self.t;
        let tally = &self.tally;
        let stats = self.integrator.total_stats().clone();
        let balance_tolerance = self.model.scenario.simulation.balance_tolerance;
        let level = match &self.status {
            RunStatus::Completed => 2,
            RunStatus::Interrupted { .. } => 3,
            _ => 4,
        };
        let end_text = match self.status.reason() {
            Some(r) => format!("run {} at t = {t:.6e} s: {r}", self.status.as_str()),
            None => format!("run {} at t = {t:.6e} s", self.status.as_str()),
        };
        let time_ns = (t * 1e9).round() as u64;
        write_log(&mut self.rec, self.ch.log, time_ns, level, &end_text)?;
        if let Some(at) = tally.balance_exceeded_at {
            let text = format!(
                "energy balance exceeded simulation.balance_tolerance = {balance_tolerance:e} first at t = {at:.6e} s (worst {:.3e})",
                tally.worst_balance
            );
            write_log(&mut self.rec, self.ch.log, time_ns, 3, &text)?;
        }
        let extra = balance_metadata(
            balance_tolerance,
            tally.worst_balance,
            tally.balance_exceeded_at,
        );
        let (reason, status_name) = (
            self.status.reason().map(str::to_string),
            self.status.as_str().to_string(),
        );
        let finished = self
            .rec
            .finish_with(self.status, extra)
            .map_err(|e| e.to_string())?;
        let tail = &self.track.tail;
        let n = tail.len().max(1) as f64;
        let mean = |k: usize| {
            tail.iter()
                .map(|s| [s.0, s.1, s.2, s.3, s.4][k])
                .sum::<f64>()
                / n
        };
        let (p_in, p_out) = (mean(3), mean(4));
        Ok(RunSummary {
            engine: "material_point".into(),
            status: status_name,
            reason,
            simulated_s: t,
            wall_s: wall.elapsed().as_secs_f64(),
            mean_speed_rpm: mean(1),
            mean_torque_nm: mean(2),
            mean_input_power_w: p_in,
            mean_output_power_w: p_out,
            efficiency: if p_in > 0.0 { p_out / p_in } else { 0.0 },
            topology_events: tally.events,
            point_switch_events: stats.total_events(),
            accepted_steps: stats.accepted_steps,
            rejected_steps: stats.rejected_steps,
            step_limiters: StepLimiters::from_dominance(
                &self.system.layout,
                &stats.error_dominance,
            ),
            rhs_evaluations: stats.rhs_evaluations,
            energy_balance_residual: tally.last_balance,
            energy_balance_worst: tally.worst_balance,
            balance_tolerance,
            balance_exceeded_at_s: tally.balance_exceeded_at,
            samples: tally.samples,
            output: finished.path.display().to_string(),
            rhs_profile: self.system.ws.profile,
            averaging_error_worst: 0.0,
        })
    }
}
