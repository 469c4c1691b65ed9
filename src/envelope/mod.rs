//! The envelope engine: the slow flow of the operating wave in the wave frame.
//!
//! The stator and rotor fields are written in the frame that travels with
//! the drive, `q(t) = T(t) Q(t)`, where `T` shifts a pattern by the wave's
//! travel and `Q` holds the stationary coordinates of the steady engine
//! ([`crate::steady`]). With `Omega` the wave frame's rate operator
//! (`q' = T (Q' + Omega Q)`), the structure's equations read
//! `M Q'' + (2 M Omega + D) Q' + R(Q) = 0`, `R` the steady engine's residual
//! (the wave-frame contact of the stationary pattern at the current `Q`:
//! the layer does not respond to `Q'`, the seed's simplification of
//! Section 3.3 on the envelope's time scale).
//! - The operating pair (the stator's cos and sin coordinates of the
//!   operating harmonic) is slow: its envelope moves at the detuning and
//!   the damping (hundreds of hertz). Dropping `M Q''` against `2 M Omega Q'`
//!   (first-order averaging over the carrier) gives its slow flow
//!   `(2 M Omega + D) Q' = -R(Q)`.
//! - Every other coordinate (the constant modes, the stator's other
//!   harmonics, the rotor's) is quasi-static: in the wave frame its own
//!   dynamics rotate at 40 kHz to MHz, where the averaging does not hold, so
//!   it is solved from `R = 0` at each evaluation (a chord Newton on its
//!   rows, the Jacobian reused while it converges).
//! - The rotor's rigid speed follows `m c'' = F_rigid + F_load` (torque
//!   load) or the prescribed speed.
//!
//! Harmonics not locked to the drive (the parametric pair) are not states;
//! the drive must be a pure travelling wave (equal voltages, phase 0 or
//! 180 deg). Derivation, assumptions and validation: docs/envelope.md.
//!
//! [`run`] returns the envelope's samples; [`record::run`] (`usm run
//! --engine envelope`) writes the material-point engine's MCAP topics from
//! the lab-frame fields the envelope reconstructs ([`lab`]), and `/envelope`.

mod flow;
pub mod lab;
pub mod record;

use serde::Serialize;

use crate::contact::ContactSummary;
use crate::integrate::{Integrator, Method, Observer, Settings, Tolerance};
use crate::model::{FourierBasis, Model};
use crate::sim::system::Load;
use crate::steady::SteadyState;
use flow::{SlowFlow, ROTOR_SPEED};

/// Settings of an envelope run.
#[derive(Debug, Clone)]
pub struct EnvelopeOptions {
    pub duration_s: f64,
    /// Spacing of the recorded samples (s).
    pub sample_interval_s: f64,
    /// The largest step (s).
    pub max_step_s: f64,
    /// Relative tolerance of the slow flow's steps.
    pub relative_tolerance: f64,
    /// A steady engine's unknowns to start from ([`crate::steady::SteadyState::unknowns`]).
    pub start_unknowns: Option<Vec<f64>>,
    /// Else a lab-frame state to start from (a material-point checkpoint),
    /// else the scenario's `[initial]` modes at time 0.
    pub start: Option<LabStart>,
}

/// A lab-frame state to start the envelope from: both bodies' full-basis
/// coordinates (deviations from the static state) and the rotor at time
/// `t_s`, where the drive's phase is `phase_rad`.
#[derive(Debug, Clone, Default)]
pub struct LabStart {
    pub t_s: f64,
    pub phase_rad: f64,
    pub stator_q_m: Vec<f64>,
    pub rotor_q_m: Vec<f64>,
    pub rotor_position_m: f64,
    pub rotor_speed_m_s: f64,
}

impl EnvelopeOptions {
    /// The scenario's duration, a sample and at most a step every 0.1 ms, rtol 1e-6.
    pub fn from_model(model: &Model) -> Self {
        EnvelopeOptions {
            duration_s: model.scenario.simulation.duration_s,
            sample_interval_s: 1e-4,
            max_step_s: 1e-4,
            relative_tolerance: 1e-6,
            start_unknowns: None,
            start: None,
        }
    }
}

/// One recorded sample of the envelope.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct EnvelopeSample {
    pub t_s: f64,
    pub frequency_hz: f64,
    /// Amplitude of the stator's operating wave (m).
    pub operating_amplitude_m: f64,
    /// Its phase in the wave frame (rad).
    pub operating_phase_rad: f64,
    pub speed_rpm: f64,
}

/// An envelope run's samples and cost.
#[derive(Debug, Clone)]
pub struct EnvelopeRun {
    pub samples: Vec<EnvelopeSample>,
    pub accepted_steps: u64,
    pub rejected_steps: u64,
    pub rhs_evaluations: u64,
    /// Wave-frame contact solves (the cost: each is a steady contact evaluation).
    pub contact_evaluations: usize,
    /// Jacobians of the quasi-static coordinates computed.
    pub jacobians: usize,
    /// The largest averaging error estimate of the run ([`StepEnd::averaging_error`]).
    pub averaging_error: f64,
    /// Trial steps whose largest weighted error was in each state: the
    /// operating pair, the rotor's position, its speed (what set the step).
    pub step_set_by: [u64; 3],
}

/// The envelope at the end of an accepted step: the slow state, its rate,
/// and the steady engine's report of the quasi-static solution there.
#[derive(Debug, Clone)]
pub struct StepEnd {
    pub t_s: f64,
    /// `[Q_cos, Q_sin, c, (c_dot)]` (m, m, m, m/s).
    pub y: Vec<f64>,
    pub dydt: Vec<f64>,
    pub state: SteadyState,
    pub contact: ContactSummary,
    /// `|M Q''| / (|2 M Omega Q'| + |D Omega Q|)` of the operating pair over
    /// the step: the inertia the averaging neglects against the retained
    /// forces that set the envelope, the gyroscopic and the damping one (0 at
    /// the first record).
    pub averaging_error: f64,
    /// Contact solves since the previous step end.
    pub contact_solves: usize,
}

impl StepEnd {
    /// Rotor speed in rpm (motor convention).
    pub fn speed_rpm(&self) -> f64 {
        self.state.report.speed_rpm
    }
}

/// Above this averaging error estimate the run warns (the neglected
/// inertia is then 5 % of the retained).
pub const AVERAGING_WARNING: f64 = 0.05;

/// The warning a run gives past [`AVERAGING_WARNING`].
pub fn averaging_warning(error: f64, t_s: f64) -> String {
    format!(
        "the envelope's averaging error reaches {error:.3} at t = {t_s:.6e} s (above {AVERAGING_WARNING}): the operating wave changes too fast for the averaged flow; run the material-point engine (simulation.engine = \"material_point\"), and use usm steady --stability for whether a state is unstable to modes the envelope does not carry"
    )
}

/// The slow flow, its integrator and the last step end.
pub struct Engine<'m> {
    flow: SlowFlow<'m>,
    integrator: Integrator,
    start_s: f64,
    end_s: f64,
    y0: Vec<f64>,
    started: bool,
    last: Option<StepEnd>,
    solves_at_last: usize,
}

impl<'m> Engine<'m> {
    /// The engine of `model`'s scenario from rest (the static state, the
    /// rotor at the scenario's initial speed under a torque load) or from
    /// `options.start_unknowns`, sampling every `options.sample_interval_s`.
    pub fn new(model: &'m Model, options: &EnvelopeOptions) -> Result<Self, String> {
        let solver = flow::solver(model)?;
        let nu = solver.unknown_count();
        let start = match &options.start {
            Some(s) => s.clone(),
            None => initial_start(model, &solver)?,
        };
        let x = match &options.start_unknowns {
            Some(u) if u.len() == nu => u.clone(),
            Some(u) => {
                return Err(format!(
                    "envelope start: {} unknowns where the model has {nu}",
                    u.len()
                ))
            }
            None => lab_unknowns(model, &solver, &start)?,
        };
        let rpm_per_m_s = 1.0 / solver.speed_m_s_from_rpm(1.0);
        let flow = SlowFlow::new(solver, x);
        let mut y0 = flow.initial_state();
        y0[flow::ROTOR_POSITION] = start.rotor_position_m;
        let mut settings =
            Settings::new(Method::Dopri5).with_sampling_interval(0.0, options.sample_interval_s);
        // Amplitudes to 1e-6 of a micron, the position to a nanometre, the
        // speed to 1e-6 of 1 rpm.
        let mut atol = vec![1e-12, 1e-12, 1e-9];
        if flow.speed_state() {
            atol.push(1e-6 * rpm_per_m_s.recip().abs());
        }
        settings.rtol = Tolerance::Scalar(options.relative_tolerance);
        settings.atol = Tolerance::PerComponent(atol);
        settings.h_max = options.max_step_s;
        // A quarter carrier period: below every envelope time scale (the
        // starting-step estimate meets a state at rest with a derivative of
        // a few components only).
        settings.h_init = Some(0.25 / model.scenario.excitation.frequency_hz);
        // One accepted step per call: each step end's quasi-static solution
        // is then the flow's last (DOPRI5's last stage is at the step end).
        settings.pause_after_accepted = 1;
        Ok(Engine {
            flow,
            integrator: Integrator::new(settings),
            start_s: start.t_s,
            end_s: start.t_s + options.duration_s,
            y0,
            started: false,
            last: None,
            solves_at_last: 0,
        })
    }

    /// Contact solves, Jacobians and the integrator's counters so far.
    pub fn cost(&self) -> (usize, usize, &crate::integrate::Stats) {
        (
            self.flow.solver.contact_evaluations(),
            self.flow.jacobians,
            self.integrator.total_stats(),
        )
    }

    /// The layer's shear displacement `u` (m) at wave-frame position `x_m`
    /// in the last contact solve.
    pub fn shear_at(&self, x_m: f64) -> f64 {
        self.flow.solver.last_shear_at(x_m)
    }

    /// The time reached (s).
    pub fn time(&self) -> f64 {
        if self.started {
            self.integrator.time()
        } else {
            self.start_s
        }
    }

    /// Whether the run has reached its end.
    pub fn finished(&self) -> bool {
        self.started && self.integrator.time() >= self.end_s
    }

    /// The record at the start, before any step.
    pub fn start(&mut self) -> Result<StepEnd, String> {
        let y0 = self.y0.clone();
        let t0 = self.start_s;
        self.flow.evaluate_at(t0, &y0)?;
        let end = self.step_end(t0);
        self.last = Some(end.clone());
        Ok(end)
    }

    /// Integrates one accepted step, the samples it passes to `observer`;
    /// returns the step's end.
    pub fn step<O: Observer>(&mut self, observer: &mut O) -> Result<StepEnd, String> {
        let result = if self.started {
            self.integrator
                .continue_to(&mut self.flow, self.end_s, observer)
        } else {
            self.started = true;
            let y0 = self.y0.clone();
            self.integrator
                .integrate(&mut self.flow, self.start_s, &y0, self.end_s, observer)
        };
        if let Err(e) = result {
            let reason = self.flow.error.take().unwrap_or_else(|| e.to_string());
            return Err(format!(
                "envelope engine: {reason}; the averaged flow has no quasi-static state there at any step (an impact, a jump or a mode faster than the envelope): run the material-point engine (simulation.engine = \"material_point\")"
            ));
        }
        let t = self.integrator.time();
        let y = self.integrator.state().to_vec();
        self.flow.evaluate_at(t, &y)?;
        let end = self.step_end(t);
        self.last = Some(end.clone());
        Ok(end)
    }

    fn step_end(&mut self, t: f64) -> StepEnd {
        let state = self.flow.state();
        let contact = self.flow.solver.last_contact_summary();
        let solves = self.flow.solver.contact_evaluations();
        let dydt = self.flow.last_dydt.clone();
        let averaging_error = match &self.last {
            Some(prev) if t > prev.t_s => {
                let omega = 2.0 * std::f64::consts::PI * state.point.frequency_hz;
                let rate = dydt[0].hypot(dydt[1]);
                let second =
                    (dydt[0] - prev.dydt[0]).hypot(dydt[1] - prev.dydt[1]) / (t - prev.t_s);
                let amplitude = self.flow.last_y[0].hypot(self.flow.last_y[1]);
                // The retained forces that set the envelope: the gyroscopic
                // `2 M Omega Q'` and the damping `D Omega Q` (per unit mass).
                let retained =
                    2.0 * omega * rate + self.flow.operating_damping_rate() * omega * amplitude;
                if retained > 0.0 {
                    second / retained
                } else {
                    0.0
                }
            }
            _ => 0.0,
        };
        let end = StepEnd {
            t_s: t,
            y: self.flow.last_y.clone(),
            dydt,
            state,
            contact,
            averaging_error,
            contact_solves: solves - self.solves_at_last,
        };
        self.solves_at_last = solves;
        end
    }
}

/// The note a run gives when the scenario seeds a perturbation.
pub fn perturbation_note(model: &Model) -> Option<String> {
    let p = model.scenario.initial.perturbation_m;
    (p != 0.0).then(|| format!(
        "initial.perturbation_m = {p:e} is not applied: the envelope engine carries only the harmonics locked to the drive (the material-point engine seeds the others)"
    ))
}

/// The scenario's `[initial]` state at time 0: its modes (deviations from
/// the static state) and the rotor's initial speed. Modes outside the
/// operating family are refused.
fn initial_start(model: &Model, solver: &crate::steady::SteadySolver) -> Result<LabStart, String> {
    let init = &model.scenario.initial;
    let n = model.geometry.n_waves;
    let mut start = LabStart {
        t_s: 0.0,
        phase_rad: model.scenario.excitation.start_phase_deg.to_radians(),
        stator_q_m: vec![0.0; model.stator_basis.dim()],
        rotor_q_m: vec![0.0; model.rotor_basis.dim()],
        rotor_position_m: 0.0,
        rotor_speed_m_s: solver.speed_m_s_from_rpm(init.rotor_speed_rpm),
    };
    for (body, modes, q) in [
        ("stator", &init.stator, &mut start.stator_q_m),
        ("rotor", &init.rotor, &mut start.rotor_q_m),
    ] {
        for mode in modes {
            let j = mode.harmonic as usize;
            if j % n != 0 {
                return Err(format!(
                    "initial.{body} harmonic {j}: the envelope engine carries only the operating family (multiples of n_waves = {n}); run the material-point engine (simulation.engine = \"material_point\")"
                ));
            }
            if j == 0 {
                q[0] = mode.cos_m;
            } else if FourierBasis::sin_index(j) < q.len() {
                q[FourierBasis::cos_index(j)] = mode.cos_m;
                q[FourierBasis::sin_index(j)] = mode.sin_m;
            }
        }
    }
    Ok(start)
}

/// The wave-frame unknowns of a lab-frame state: every stationary
/// coordinate (the constant modes and the multiples of `n_waves`) turned
/// back by the drive's phase; a stationary pattern's velocities are its
/// travel, so the lab velocities are not needed. Content at other
/// harmonics is not carried.
pub fn lab_unknowns(
    model: &Model,
    solver: &crate::steady::SteadySolver,
    start: &LabStart,
) -> Result<Vec<f64>, String> {
    let nu = solver.unknown_count();
    let mut x = vec![0.0; nu];
    x[nu - 1] = start.rotor_speed_m_s;
    let mut op = crate::steady::OperatingPoint::from_scenario(&model.scenario);
    if solver.options.lifted_rotor {
        // The wave's direction is the drive's; a lifted rotor takes no torque.
        op.load = crate::steady::SteadyLoad::Speed { speed_rpm: 0.0 };
    }
    let direction = solver.frame(&op).map_err(|e| e.to_string())?.direction;
    let n = model.geometry.n_waves as f64;
    let ns = solver.stator_coordinates().len();
    for (q, coords, offset) in [
        (&start.stator_q_m, solver.stator_coordinates(), 0),
        (&start.rotor_q_m, solver.rotor_coordinates(), ns),
    ] {
        for (k, &i) in coords.iter().enumerate() {
            let j = FourierBasis::harmonic_of(i);
            if j == 0 {
                x[offset + k] = q[0];
                continue;
            }
            let (c, s) = (FourierBasis::cos_index(j), FourierBasis::sin_index(j));
            let (sn, cs) = (-direction * j as f64 * start.phase_rad / n).sin_cos();
            x[offset + k] = if i == c {
                q[c] * cs - q[s] * sn
            } else {
                q[c] * sn + q[s] * cs
            };
        }
    }
    Ok(x)
}

/// The slow state's sample as an [`EnvelopeSample`].
fn sample(t: f64, y: &[f64], frequency_hz: f64, load: &Load, rpm_per_m_s: f64) -> EnvelopeSample {
    let speed_rpm = match load {
        Load::Torque(_) => y[ROTOR_SPEED] * rpm_per_m_s,
        Load::Speed(s) => s.value(t),
    };
    EnvelopeSample {
        t_s: t,
        frequency_hz,
        operating_amplitude_m: y[0].hypot(y[1]),
        operating_phase_rad: y[1].atan2(y[0]),
        speed_rpm,
    }
}

/// Collects the integrator's samples.
#[derive(Default)]
pub(crate) struct SampleBuffer {
    pub(crate) times: Vec<f64>,
    pub(crate) states: Vec<f64>,
}

impl Observer for SampleBuffer {
    fn on_sample(&mut self, t: f64, y: &[f64]) {
        self.times.push(t);
        self.states.extend_from_slice(y);
    }
}

/// Runs the scenario of `model` with the envelope engine, with its schedules
/// of frequency, voltages, preload and load: from rest or from
/// `options.start_unknowns`. Returns the samples of the slow state.
pub fn run(model: &Model, options: &EnvelopeOptions) -> Result<EnvelopeRun, String> {
    let mut engine = Engine::new(model, options)?;
    let rpm_per_m_s = 1.0 / engine.flow.solver.speed_m_s_from_rpm(1.0);
    let before = engine.flow.solver.contact_evaluations();
    engine.start()?;
    let mut buffer = SampleBuffer::default();
    let mut samples = Vec::new();
    let mut averaging_error = 0.0_f64;
    while !engine.finished() {
        let end = engine.step(&mut buffer)?;
        averaging_error = averaging_error.max(end.averaging_error);
        let dim = end.y.len();
        for (k, &t) in buffer.times.iter().enumerate() {
            let y = &buffer.states[k * dim..(k + 1) * dim];
            let f = engine.flow.excitation.frequency_hz.value(t);
            samples.push(sample(t, y, f, &engine.flow.load, rpm_per_m_s));
        }
        buffer.times.clear();
        buffer.states.clear();
    }
    let (solves, jacobians, stats) = engine.cost();
    let d = &stats.error_dominance;
    let count = |i: usize| d.get(i).copied().unwrap_or(0);
    Ok(EnvelopeRun {
        step_set_by: [count(0) + count(1), count(2), count(3)],
        samples,
        accepted_steps: stats.accepted_steps,
        rejected_steps: stats.rejected_steps,
        rhs_evaluations: stats.rhs_evaluations,
        contact_evaluations: solves - before,
        jacobians,
        averaging_error,
    })
}
