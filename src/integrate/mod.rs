//! Generic adaptive ODE integration with located events.
//!
//! Explicit Runge-Kutta pairs with dense output (Dormand-Prince 5(4) and
//! DOP853), error control on rtol/atol, and event location on the dense
//! output. The module knows nothing about motors: nonsmooth models (stick /
//! slip, contact open / closed) keep their mode inside the [`OdeSystem`],
//! expose continuous event functions whose sign change marks a switch, and
//! switch modes in [`OdeSystem::handle_event`]. Between events `rhs` must be
//! smooth, which is what keeps the high-order methods accurate.
//!
//! Output is streamed to an [`Observer`] (samples on a time grid taken from
//! the dense output, events, optionally every step); nothing keeps the
//! history, so memory is bounded by the state size. All work buffers live in
//! the [`Integrator`] and are sized once per call: the step loop does not
//! allocate.

mod events;
mod rk;
mod stepping;
mod tableau;

use std::fmt;

use events::{DenseView, EventWork};

/// Fixed-step integration (no error control, no events) for maps whose
/// derivative is taken by finite differences: every perturbed run takes the
/// same steps, so the differences are smooth in the perturbation (an
/// adaptive step sequence would add its own jitter). Dormand-Prince 5 by
/// default; the additive `Ark548` treats the system's implicit components
/// (L-stable), for stiff ones that would bound an explicit fixed step.
pub struct FixedStepper {
    method: Method,
    k: Vec<f64>,
    y_new: Vec<f64>,
    y_stage: Vec<f64>,
    scratch: Vec<f64>,
    ones: Vec<f64>,
    pub rhs_evaluations: u64,
}

impl FixedStepper {
    pub fn new(dim: usize) -> Self {
        Self::with_method(dim, Method::Dopri5)
    }

    pub fn with_method(dim: usize, method: Method) -> Self {
        Self {
            method,
            k: vec![0.0; rk::stage_count(method) * dim],
            y_new: vec![0.0; dim],
            y_stage: vec![0.0; dim],
            scratch: vec![0.0; dim],
            ones: vec![1.0; dim],
            rhs_evaluations: 0,
        }
    }

    /// Advances `y` from `t0` to `t1` in `steps` equal steps.
    pub fn advance<S: OdeSystem + ?Sized>(
        &mut self,
        system: &mut S,
        t0: f64,
        t1: f64,
        steps: usize,
        y: &mut [f64],
    ) {
        let n = y.len();
        self.k.resize(rk::stage_count(self.method) * n, 0.0);
        for v in [&mut self.y_new, &mut self.y_stage, &mut self.scratch] {
            v.resize(n, 0.0);
        }
        self.ones.resize(n, 1.0);
        let h = (t1 - t0) / steps.max(1) as f64;
        for i in 0..steps.max(1) {
            let t = t0 + i as f64 * h;
            if self.method == Method::Dopri5 {
                rk::fixed_dopri5_step(
                    system,
                    t,
                    h,
                    y,
                    &mut self.k,
                    &mut self.y_stage,
                    &mut self.y_new,
                    &mut self.rhs_evaluations,
                );
            } else {
                system.rhs(t, y, &mut self.k[..n]);
                self.rhs_evaluations += 1;
                // The error estimate is not used: unit tolerances.
                let _ = rk::attempt(
                    self.method,
                    system,
                    t,
                    h,
                    y,
                    &mut self.k,
                    &mut self.y_new,
                    &mut self.y_stage,
                    &mut self.scratch,
                    &self.ones,
                    &self.ones,
                    &mut self.rhs_evaluations,
                );
            }
            y.copy_from_slice(&self.y_new);
        }
    }
}

/// Which sign changes of an event function count.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Direction {
    /// From negative to zero or positive.
    Rising,
    /// From positive to zero or negative.
    Falling,
    #[default]
    Either,
}

/// What the integrator does after [`OdeSystem::handle_event`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EventAction {
    /// Restart from the event point with a fresh stage evaluation.
    Continue,
    /// Return from [`Integrator::integrate`] at the event time.
    Stop,
}

/// The integrated system: a smooth right-hand side per mode plus continuous
/// event functions that announce mode switches.
pub trait OdeSystem {
    /// State dimension; must match the `y0` given to the integrator.
    fn dim(&self) -> usize;

    /// dy/dt at (t, y). Called millions of times: must not allocate.
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]);

    /// Components that the additive (IMEX) methods treat implicitly. Each
    /// must depend on itself only through a scalar relation that the system
    /// solves in [`OdeSystem::rhs_implicit`] (diagonal implicitness); the
    /// explicit methods ignore this. None by default.
    fn implicit_components(&self) -> std::ops::Range<usize> {
        0..0
    }

    /// Derivative at a diagonally implicit stage: the implicit components
    /// of `y` hold the explicit part `K_i` of their stage values, the other
    /// components are stage values. The system solves `Y_i = K_i + gamma_h
    /// f_i(Y)` for the implicit ones and returns `f(Y)`. With `gamma_h = 0`,
    /// or without implicit components, this is [`OdeSystem::rhs`].
    fn rhs_implicit(&mut self, t: f64, y: &[f64], _gamma_h: f64, dydt: &mut [f64]) {
        self.rhs(t, y, dydt);
    }

    /// Number of event functions (constant during one `integrate` call).
    fn event_count(&self) -> usize {
        0
    }

    /// Event function values; a sign change between two times is an event.
    /// They must be continuous in time along a trajectory of the current mode.
    fn events(&mut self, _t: f64, _y: &[f64], _g: &mut [f64]) {}

    /// Which crossings of event `i` fire (may depend on the current mode).
    fn event_direction(&self, _i: usize) -> Direction {
        Direction::Either
    }

    /// Called at a located event with the state exactly there. May switch
    /// internal modes and modify `y`; `fired` lists every event index that
    /// crossed at this time.
    fn handle_event(&mut self, _t: f64, _y: &mut [f64], _fired: &[usize]) -> EventAction {
        EventAction::Continue
    }

    /// Whether [`OdeSystem::signature`] is used.
    fn has_signature(&self) -> bool {
        false
    }

    /// A discrete description of the state (for example a contact topology)
    /// whose changes are events without a continuous event function. It is
    /// compared at every accepted step's end, and on the event sub-intervals
    /// when the dense output is computed anyway; a change is located by
    /// bisection on the dense output to the event tolerance, the step is cut
    /// there and the integration restarts with the new signature (so it does
    /// not re-trigger). A change that reverts within one step and is not on a
    /// checked sub-interval is missed.
    fn signature(&mut self, _t: f64, _y: &[f64]) -> u64 {
        0
    }
}

/// A located change of [`OdeSystem::signature`], as seen by an [`Observer`].
#[derive(Debug)]
pub struct SignatureChange<'a> {
    /// Bracket of the change: the signature is `before` at `t_before` and
    /// `after` at `t` (the restart time), `t - t_before` <= the event tolerance.
    pub t_before: f64,
    pub t: f64,
    pub before: u64,
    pub after: u64,
    pub state_before: &'a [f64],
    pub state_after: &'a [f64],
}

/// One located event as seen by an [`Observer`].
#[derive(Debug)]
pub struct EventReport<'a> {
    pub t: f64,
    /// Indices of all event functions that fired at `t`.
    pub fired: &'a [usize],
    /// State at `t` from the dense output, before `handle_event`.
    pub state_before: &'a [f64],
    /// State after `handle_event` (the restart state).
    pub state_after: &'a [f64],
}

/// Dense output of one accepted step, valid on `[t_start, t_end]`.
pub struct DenseStep<'a> {
    view: DenseView<'a>,
    t_end: f64,
}

impl DenseStep<'_> {
    pub fn t_start(&self) -> f64 {
        self.view.t_start
    }

    /// End of the valid range: the step end, or the event time if the step was
    /// cut by an event.
    pub fn t_end(&self) -> f64 {
        self.t_end
    }

    /// Interpolated state at `t` (meaningful within `[t_start, t_end]`).
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        self.view.eval(t, out);
    }
}

/// Receives the streamed output. All methods have empty defaults.
pub trait Observer {
    /// A sample of [`Settings::sampling`], taken from the dense output.
    fn on_sample(&mut self, _t: f64, _y: &[f64]) {}

    /// A located event, after the system handled it.
    fn on_event(&mut self, _event: &EventReport<'_>) {}

    /// A located change of the system's signature.
    fn on_signature_change(&mut self, _change: &SignatureChange<'_>) {}

    /// Return true to receive [`Observer::on_step`]; with DOP853 this costs
    /// three extra rhs evaluations per step for the dense output.
    fn wants_steps(&self) -> bool {
        false
    }

    /// Every accepted step (only if [`Observer::wants_steps`]).
    fn on_step(&mut self, _step: &DenseStep<'_>) {}
}

/// Observer that discards everything.
impl Observer for () {}

/// Runge-Kutta pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Method {
    /// Dormand-Prince 5(4), 4th-order dense output, 6 rhs evaluations per step.
    #[default]
    Dopri5,
    /// Dormand-Prince 8(5,3), 7th-order dense output, 12 rhs evaluations per
    /// step plus 3 when the dense output is needed.
    Dop853,
    /// Additive (IMEX) Kennedy-Carpenter ARK5(4)8L\[2\]SA: explicit for every
    /// component but [`OdeSystem::implicit_components`], which take the
    /// L-stable ESDIRK part (diagonally implicit, solved by the system);
    /// 8 stages (7 rhs per step plus the derivative at the new point),
    /// cubic Hermite dense output.
    Ark548,
}

/// Scalar or per-component tolerance.
#[derive(Clone, Debug, PartialEq)]
pub enum Tolerance {
    Scalar(f64),
    PerComponent(Vec<f64>),
}

/// When the observer receives samples.
#[derive(Clone, Debug, PartialEq)]
pub enum Sampling {
    None,
    /// At `start + k * dt` for integers k >= 0 (computed by multiplication, so
    /// the grid does not drift). Continued calls never repeat a sample.
    Interval {
        start: f64,
        dt: f64,
    },
}

/// Integrator configuration. Construct with [`Settings::new`] for the
/// method's recommended controller constants, then adjust fields.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    pub method: Method,
    pub rtol: Tolerance,
    /// Must be positive: it is the error scale of components near zero.
    pub atol: Tolerance,
    /// Safety factor on the optimal step size.
    pub safety: f64,
    /// Smallest and largest ratio between consecutive step sizes.
    pub min_factor: f64,
    pub max_factor: f64,
    /// PI-controller stabilisation (0 gives the classical I controller).
    pub beta: f64,
    /// First step size; `None` picks one from the derivatives.
    pub h_init: Option<f64>,
    /// Below this step size the integration fails with a step size underflow.
    pub h_min: f64,
    pub h_max: f64,
    /// Trial steps (accepted + rejected) allowed per `integrate` call.
    pub max_steps: u64,
    /// Return early (`Stats::paused`, a valid continuation point) after this
    /// many accepted steps of one call, at a step end: the caller can write
    /// and flush, then continue with the same steps. 0: never.
    pub pause_after_accepted: u64,
    /// Sub-intervals per step on which event signs are checked, so two
    /// crossings in one step are not mistaken for none.
    pub event_subintervals: usize,
    /// Events are located to `event_abs_tol + event_rel_tol * (|t| + |h|)`.
    pub event_rel_tol: f64,
    pub event_abs_tol: f64,
    pub sampling: Sampling,
    /// Shorten steps so that every sample time is a step end: samples are
    /// then error-controlled step results, not dense-output interpolants
    /// (whose error is not controlled, and grows for modes with `h omega`
    /// near the stability limit).
    pub samples_at_step_ends: bool,
}

impl Settings {
    /// Hairer's controller constants for the chosen method.
    pub fn new(method: Method) -> Self {
        let (min_factor, max_factor, beta) = match method {
            Method::Ark548 => (0.2, 10.0, 0.04),
            Method::Dopri5 => (0.2, 10.0, 0.04),
            Method::Dop853 => (1.0 / 3.0, 6.0, 0.0),
        };
        Settings {
            method,
            rtol: Tolerance::Scalar(1e-6),
            atol: Tolerance::Scalar(1e-9),
            safety: 0.9,
            min_factor,
            max_factor,
            beta,
            h_init: None,
            h_min: 0.0,
            h_max: f64::INFINITY,
            max_steps: 10_000_000,
            pause_after_accepted: 0,
            event_subintervals: 4,
            event_rel_tol: 1e-12,
            event_abs_tol: 0.0,
            sampling: Sampling::None,
            samples_at_step_ends: false,
        }
    }

    /// Shorthand for scalar tolerances.
    pub fn with_tolerances(mut self, rtol: f64, atol: f64) -> Self {
        self.rtol = Tolerance::Scalar(rtol);
        self.atol = Tolerance::Scalar(atol);
        self
    }

    /// Shorthand for a fixed sampling interval starting at `start`.
    pub fn with_sampling_interval(mut self, start: f64, dt: f64) -> Self {
        self.sampling = Sampling::Interval { start, dt };
        self
    }
}

impl Default for Settings {
    fn default() -> Self {
        Settings::new(Method::Dopri5)
    }
}

/// Work counters of one `integrate` call (or accumulated, see
/// [`Integrator::total_stats`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stats {
    pub accepted_steps: u64,
    pub rejected_steps: u64,
    pub rhs_evaluations: u64,
    /// Calls of [`OdeSystem::events`] (scan points and root-finder probes).
    pub event_evaluations: u64,
    /// Number of firings per event index.
    pub events: Vec<u64>,
    /// Located changes of [`OdeSystem::signature`].
    pub signature_changes: u64,
    /// Per state component: trial steps (accepted and rejected) in which it
    /// had the largest weighted error estimate, so it set the step size.
    pub error_dominance: Vec<u64>,
    /// Time reached: `t_end`, or the event time after [`EventAction::Stop`].
    pub t_final: f64,
    pub stopped_by_event: bool,
    /// The call returned before `t_end` after `Settings::pause_after_accepted` steps.
    pub paused: bool,
}

impl Stats {
    /// Firings summed over all event indices.
    pub fn total_events(&self) -> u64 {
        self.events.iter().sum()
    }

    fn reset(&mut self, event_count: usize) {
        self.accepted_steps = 0;
        self.rejected_steps = 0;
        self.rhs_evaluations = 0;
        self.event_evaluations = 0;
        self.signature_changes = 0;
        self.events.clear();
        self.events.resize(event_count, 0);
        self.error_dominance.iter_mut().for_each(|c| *c = 0);
        self.t_final = f64::NAN;
        self.stopped_by_event = false;
        self.paused = false;
    }

    fn accumulate(&mut self, other: &Stats) {
        self.accepted_steps += other.accepted_steps;
        self.rejected_steps += other.rejected_steps;
        self.rhs_evaluations += other.rhs_evaluations;
        self.event_evaluations += other.event_evaluations;
        self.signature_changes += other.signature_changes;
        if self.events.len() < other.events.len() {
            self.events.resize(other.events.len(), 0);
        }
        for (total, &count) in self.events.iter_mut().zip(&other.events) {
            *total += count;
        }
        if self.error_dominance.len() < other.error_dominance.len() {
            self.error_dominance.resize(other.error_dominance.len(), 0);
        }
        for (total, &count) in self.error_dominance.iter_mut().zip(&other.error_dominance) {
            *total += count;
        }
        self.t_final = other.t_final;
        self.stopped_by_event = other.stopped_by_event;
        self.paused = other.paused;
    }
}

/// What was not finite.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NonFiniteKind {
    State,
    Derivative,
}

impl fmt::Display for NonFiniteKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            NonFiniteKind::State => "state",
            NonFiniteKind::Derivative => "derivative",
        })
    }
}

/// Why an integration failed. Every variant carries the last good time `t`;
/// the state there is [`Integrator::state`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IntegrateError {
    #[error(
        "step size underflow at t = {t}: step {h:e} fell below the smallest usable step {h_min:e}"
    )]
    StepSizeUnderflow { t: f64, h: f64, h_min: f64 },
    #[error("non-finite {what} at t = {t} (steps from there give NaN or infinity)")]
    NonFinite { t: f64, what: NonFiniteKind },
    #[error("maximum number of steps ({max_steps}) exceeded at t = {t}")]
    MaxStepsExceeded { t: f64, max_steps: u64 },
    #[error("invalid input at t = {t}: {reason}")]
    InvalidInput { t: f64, reason: String },
}

impl IntegrateError {
    /// Last good time.
    pub fn time(&self) -> f64 {
        match *self {
            IntegrateError::StepSizeUnderflow { t, .. }
            | IntegrateError::NonFinite { t, .. }
            | IntegrateError::MaxStepsExceeded { t, .. }
            | IntegrateError::InvalidInput { t, .. } => t,
        }
    }
}

/// Adaptive integrator holding all work buffers and the state between calls.
pub struct Integrator {
    settings: Settings,
    t: f64,
    y: Vec<f64>,
    y_new: Vec<f64>,
    y_stage: Vec<f64>,
    y_dense: Vec<f64>,
    y_event: Vec<f64>,
    /// Bracket states of a signature change.
    y_sig_lo: Vec<f64>,
    y_sig_hi: Vec<f64>,
    /// Stage derivatives, stage-major: stage s is `k[s*n..(s+1)*n]`.
    k: Vec<f64>,
    dense: Vec<f64>,
    atol: Vec<f64>,
    rtol: Vec<f64>,
    events: EventWork,
    /// Step size to try first in the next call.
    h_next: Option<f64>,
    /// The step controller's memory (the last accepted error), kept for a
    /// continuing call so that it takes the steps an uninterrupted one would.
    facold: f64,
    /// Grid index of the next sample to deliver.
    next_sample: u64,
    /// Crossings before this time belong to the last restart point.
    quiet_until: f64,
    /// The last call ended normally (or by Stop), so an identical start continues it.
    can_continue: bool,
    stats: Stats,
    total_stats: Stats,
}

/// Everything the integrator carries from one call to the next, so a run
/// stopped at the end of a call and resumed from this point (in another
/// process) takes the same steps as one that went on.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResumePoint {
    pub t: f64,
    pub y: Vec<f64>,
    pub h_next: Option<f64>,
    pub next_sample: u64,
    pub quiet_until: f64,
    /// Events silenced in the quiet window after the last restart.
    pub quiet: Vec<bool>,
    /// The step controller's memory (files of usm <= 0.3 lack it: the
    /// controller's start value then).
    #[serde(default = "initial_facold")]
    pub facold: f64,
}

/// The step controller's memory at the start of a run (Hairer's 1e-4).
fn initial_facold() -> f64 {
    1e-4
}

impl Integrator {
    /// The state at the end of the last call, for [`Integrator::resume`];
    /// `None` if that call did not end normally.
    pub fn resume_point(&self) -> Option<ResumePoint> {
        self.can_continue.then(|| ResumePoint {
            t: self.t,
            y: self.y.clone(),
            h_next: self.h_next,
            next_sample: self.next_sample,
            quiet_until: self.quiet_until,
            quiet: self.events.quiet.clone(),
            facold: self.facold,
        })
    }

    /// Makes the next [`Integrator::integrate`] from `(p.t, p.y)` a
    /// continuation of the call that produced `p`.
    pub fn resume(&mut self, p: &ResumePoint) {
        self.t = p.t;
        self.y = p.y.clone();
        self.h_next = p.h_next;
        self.facold = p.facold;
        self.next_sample = p.next_sample;
        self.quiet_until = p.quiet_until;
        self.events.quiet = p.quiet.clone();
        self.can_continue = true;
    }

    pub fn new(settings: Settings) -> Self {
        Integrator {
            settings,
            t: f64::NAN,
            y: Vec::new(),
            y_new: Vec::new(),
            y_stage: Vec::new(),
            y_dense: Vec::new(),
            y_event: Vec::new(),
            y_sig_lo: Vec::new(),
            y_sig_hi: Vec::new(),
            k: Vec::new(),
            dense: Vec::new(),
            atol: Vec::new(),
            rtol: Vec::new(),
            events: EventWork::default(),
            h_next: None,
            facold: initial_facold(),
            next_sample: 0,
            quiet_until: f64::NEG_INFINITY,
            can_continue: false,
            stats: Stats::default(),
            total_stats: Stats::default(),
        }
    }

    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Last good time (end of the last call, event time, or failure point).
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Last good state, at [`Integrator::time`].
    pub fn state(&self) -> &[f64] {
        &self.y
    }

    /// Step size the next call will try first.
    pub fn step_size(&self) -> Option<f64> {
        self.h_next
    }

    /// Counters of the most recent call, also after a failure.
    pub fn last_stats(&self) -> &Stats {
        &self.stats
    }

    /// Counters summed over all calls since construction or [`Integrator::reset`].
    pub fn total_stats(&self) -> &Stats {
        &self.total_stats
    }

    /// Forgets the step size, the sampling position and the statistics, for
    /// an unrelated new run with the same settings and buffers.
    pub fn reset(&mut self) {
        self.h_next = None;
        self.facold = initial_facold();
        self.next_sample = 0;
        self.quiet_until = f64::NEG_INFINITY;
        self.can_continue = false;
        self.stats = Stats::default();
        self.total_stats = Stats::default();
        self.t = f64::NAN;
    }

    /// Integrates from `(t0, y0)` to `t_end`, streaming output to `observer`.
    ///
    /// Can be called repeatedly to continue in segments: the last step size is
    /// kept and samples already delivered are not repeated. Each call starts
    /// with a fresh rhs evaluation, so the caller may change the system
    /// between calls. Only forward integration (`t_end >= t0`) is supported.
    ///
    /// A call starting exactly where the previous one ended (same time,
    /// bit-identical state) is a continuation: a crossing just after the
    /// boundary still fires. Any other start is a restart: event functions
    /// that are zero at `t0`, or cross within the event tolerance after it, do
    /// not fire there.
    ///
    /// On error the last good time and state are kept ([`Integrator::time`],
    /// [`Integrator::state`]).
    pub fn integrate<S, O>(
        &mut self,
        system: &mut S,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        observer: &mut O,
    ) -> Result<Stats, IntegrateError>
    where
        S: OdeSystem + ?Sized,
        O: Observer + ?Sized,
    {
        let continuing = self.can_continue && t0 == self.t && self.y.as_slice() == y0;
        self.finish_call(system, t0, Some(y0), t_end, observer, continuing)
    }

    /// Continues from [`Integrator::time`] and [`Integrator::state`] to
    /// `t_end`, without the caller copying the state. Same as calling
    /// [`Integrator::integrate`] with them.
    pub fn continue_to<S, O>(
        &mut self,
        system: &mut S,
        t_end: f64,
        observer: &mut O,
    ) -> Result<Stats, IntegrateError>
    where
        S: OdeSystem + ?Sized,
        O: Observer + ?Sized,
    {
        if self.y.is_empty() || !self.t.is_finite() {
            let t = self.t;
            self.stats.reset(0);
            return Err(IntegrateError::InvalidInput {
                t,
                reason: "continue_to needs a previous integrate call".into(),
            });
        }
        let continuing = self.can_continue;
        self.finish_call(system, self.t, None, t_end, observer, continuing)
    }

    fn finish_call<S, O>(
        &mut self,
        system: &mut S,
        t0: f64,
        y0: Option<&[f64]>,
        t_end: f64,
        observer: &mut O,
        continuing: bool,
    ) -> Result<Stats, IntegrateError>
    where
        S: OdeSystem + ?Sized,
        O: Observer + ?Sized,
    {
        self.can_continue = false;
        let result = self.run(system, t0, y0, t_end, observer, continuing);
        self.can_continue = result.is_ok();
        self.stats.t_final = self.t;
        self.total_stats.accumulate(&self.stats);
        result.map(|()| self.stats.clone())
    }

    fn prepare(&mut self, n: usize, m: usize, t0: f64) -> Result<(), IntegrateError> {
        let s = &self.settings;
        let invalid = |reason: String| IntegrateError::InvalidInput { t: t0, reason };
        fill_tolerance(&s.rtol, n, &mut self.rtol).map_err(|e| invalid(format!("rtol: {e}")))?;
        fill_tolerance(&s.atol, n, &mut self.atol).map_err(|e| invalid(format!("atol: {e}")))?;
        if self.rtol.iter().any(|&r| !(r >= 0.0 && r.is_finite())) {
            return Err(invalid("rtol must be finite and >= 0".into()));
        }
        if self.atol.iter().any(|&a| !(a > 0.0 && a.is_finite())) {
            return Err(invalid("atol must be finite and > 0".into()));
        }
        if !(s.safety > 0.0 && s.safety <= 1.0) {
            return Err(invalid("safety must be in (0, 1]".into()));
        }
        if !(s.min_factor > 0.0 && s.min_factor <= 1.0 && s.max_factor >= 1.0) {
            return Err(invalid("need 0 < min_factor <= 1 <= max_factor".into()));
        }
        if !(0.0..0.2).contains(&s.beta) {
            return Err(invalid("beta must be in [0, 0.2)".into()));
        }
        if !(s.h_min >= 0.0 && s.h_max > 0.0 && s.h_max >= s.h_min) {
            return Err(invalid("need 0 <= h_min <= h_max, h_max > 0".into()));
        }
        if s.event_subintervals == 0 {
            return Err(invalid("event_subintervals must be >= 1".into()));
        }
        if !(s.event_rel_tol >= 0.0 && s.event_abs_tol >= 0.0) {
            return Err(invalid("event tolerances must be >= 0".into()));
        }
        if let Sampling::Interval { start, dt } = s.sampling {
            if !(dt > 0.0 && dt.is_finite() && start.is_finite()) {
                return Err(invalid("sampling interval must be finite and > 0".into()));
            }
        }
        let method = s.method;
        for v in [
            &mut self.y,
            &mut self.y_new,
            &mut self.y_stage,
            &mut self.y_dense,
            &mut self.y_event,
            &mut self.y_sig_lo,
            &mut self.y_sig_hi,
        ] {
            v.resize(n, 0.0);
        }
        self.k.resize(rk::stage_count(method) * n, 0.0);
        self.dense
            .resize(rk::dense_coefficient_count(method) * n, 0.0);
        self.events.resize(n, m);
        Ok(())
    }
}

fn fill_tolerance(tol: &Tolerance, n: usize, out: &mut Vec<f64>) -> Result<(), String> {
    match tol {
        Tolerance::Scalar(v) => {
            out.clear();
            out.resize(n, *v);
        }
        Tolerance::PerComponent(values) => {
            if values.len() != n {
                return Err(format!(
                    "{} components given, system dimension is {n}",
                    values.len()
                ));
            }
            out.clear();
            out.extend_from_slice(values);
        }
    }
    Ok(())
}

fn sample_time(sampling: &Sampling, index: u64) -> Option<f64> {
    match *sampling {
        Sampling::None => None,
        Sampling::Interval { start, dt } => Some(start + index as f64 * dt),
    }
}

/// First grid index not before `t0` and not already delivered.
fn first_sample_index(sampling: &Sampling, t0: f64, already_delivered: u64) -> u64 {
    let Sampling::Interval { start, dt } = *sampling else {
        return already_delivered;
    };
    if t0 <= start {
        return already_delivered;
    }
    let mut index = ((t0 - start) / dt).ceil() as u64;
    while start + index as f64 * dt < t0 {
        index += 1;
    }
    while index > 0 && start + (index - 1) as f64 * dt >= t0 {
        index -= 1;
    }
    index.max(already_delivered)
}
