//! The adaptive step loop of [`Integrator`]: a trial step, error control,
//! the dense output, event and signature location, the samples, and the
//! restart after an event. Every stage works in the integrator's buffers:
//! the loop does not allocate.

use super::events::{self, DenseView, ScanParams};
use super::rk::{self, Trial};
use super::{
    first_sample_index, initial_facold, sample_time, DenseStep, EventAction, EventReport,
    IntegrateError, Integrator, Method, NonFiniteKind, Observer, OdeSystem, Settings,
    SignatureChange,
};

/// The call's constants: the system's sizes and the controller's settings.
#[derive(Clone, Copy)]
struct StepConstants {
    method: Method,
    /// State dimension and number of event functions.
    n: usize,
    m: usize,
    /// The stage whose derivative starts the next step (FSAL).
    fsal: usize,
    /// Exponent of the error in the step-size factor (with the PI term).
    expo1: f64,
    safety: f64,
    min_factor: f64,
    max_factor: f64,
    beta: f64,
    h_max: f64,
    subintervals: usize,
}

impl StepConstants {
    fn new(settings: &Settings, n: usize, m: usize) -> Self {
        let method = settings.method;
        let expo1 = 1.0 / rk::error_exponent_order(method)
            - settings.beta
                * match method {
                    Method::Dopri5 | Method::Ark548 => 0.75,
                    Method::Dop853 => 0.2,
                };
        StepConstants {
            method,
            n,
            m,
            fsal: rk::fsal_stage(method),
            expo1,
            safety: settings.safety,
            min_factor: settings.min_factor,
            max_factor: settings.max_factor,
            beta: settings.beta,
            h_max: settings.h_max,
            subintervals: settings.event_subintervals,
        }
    }
}

/// The step controller's state between trial steps.
struct Controller {
    /// Step size to try next.
    h: f64,
    /// Error of the last accepted step (the PI controller's memory).
    facold: f64,
    rejected_last: bool,
    /// Why the last trial failed, when it was not finite.
    last_non_finite: Option<NonFiniteKind>,
    /// Trial steps of this call.
    attempts: u64,
}

impl Controller {
    /// A rejected trial: retry with `h`.
    #[inline]
    fn reject(&mut self, h: f64, non_finite: Option<NonFiniteKind>) {
        self.last_non_finite = non_finite;
        self.rejected_last = true;
        self.h = h;
    }

    /// The next step size after an accepted trial (Hairer's PI controller).
    #[inline]
    fn accept(&mut self, k: &StepConstants, plan: &StepPlan, error: AcceptedError) {
        let fac = (error.fac11 / self.facold.powf(k.beta) / k.safety)
            .clamp(1.0 / k.max_factor, 1.0 / k.min_factor);
        let mut h_new = plan.h_step / fac;
        self.facold = error.err.max(1e-4);
        if self.rejected_last {
            h_new = h_new.min(plan.h_step);
        }
        if plan.reaches_end {
            // A step shortened to hit t_end says little about the scale.
            h_new = h_new.max(plan.h_unclamped);
        }
        self.h = h_new.min(k.h_max);
        self.rejected_last = false;
        self.last_non_finite = None;
    }
}

/// One trial step from `t` to `t_new`.
#[derive(Clone, Copy)]
struct StepPlan {
    t: f64,
    /// The controller's step, before shortening to a stop.
    h_unclamped: f64,
    h_step: f64,
    t_new: f64,
    /// The step was stretched or shortened to end at the stop time.
    reaches_end: bool,
}

/// The weighted error of an accepted trial and its power `err^expo1`.
#[derive(Clone, Copy)]
struct AcceptedError {
    err: f64,
    fac11: f64,
}

/// What an accepted step's end shows before the events are located.
#[derive(Clone, Copy)]
struct StepEnd {
    /// The signature at the step end (0 without signatures).
    sig_end: u64,
    /// The dense output covers the step.
    dense_ready: bool,
}

/// A located signature change: still `before` at `lo`, `after` at `hi`.
#[derive(Clone, Copy)]
struct SignatureBracket {
    lo: f64,
    hi: f64,
    after: u64,
}

/// The dense output of the step `plan` in `coefficients`.
#[inline]
fn dense_view<'a>(coefficients: &'a [f64], k: &StepConstants, plan: &StepPlan) -> DenseView<'a> {
    DenseView {
        method: k.method,
        n: k.n,
        t_start: plan.t,
        h: plan.h_step,
        coefficients,
    }
}

impl Integrator {
    /// One call: the start, then trial steps until `t_end`, a stopping
    /// event or a pause.
    pub(super) fn run<S, O>(
        &mut self,
        system: &mut S,
        t0: f64,
        y0: Option<&[f64]>,
        t_end: f64,
        observer: &mut O,
        continuing: bool,
    ) -> Result<(), IntegrateError>
    where
        S: OdeSystem + ?Sized,
        O: Observer + ?Sized,
    {
        let n = system.dim();
        let m = system.event_count();
        self.stats.reset(m);
        self.t = t0;
        self.load_start(y0, t0, t_end, n, m)?;
        let k = StepConstants::new(&self.settings, n, m);
        self.derivative_at(system, t0, n)?;
        let h = self.first_step_size(system, t0, &k);
        let (has_signature, mut sig_left) = self.start_events(system, t0, m);
        if !continuing {
            self.quiet_until = t0 + self.event_tolerance(t0, h);
            self.events.quiet.iter_mut().for_each(|q| *q = true);
        }
        self.deliver_start_samples(t0, observer);

        let wants_steps = observer.wants_steps();
        let mut control = Controller {
            h,
            facold: if continuing {
                self.facold
            } else {
                initial_facold()
            },
            rejected_last: false,
            last_non_finite: None,
            attempts: 0,
        };

        while self.t < t_end {
            let t = self.t;
            self.check_step(t, &control)?;
            let plan = self.plan_step(t, control.h, t_end);
            control.attempts += 1;
            let Some(error) = self.try_step(system, &plan, &k, &mut control) else {
                continue;
            };
            self.stats.accepted_steps += 1;
            control.accept(&k, &plan, error);

            let end = self.prepare_output(system, &plan, &k, wants_steps, has_signature, sig_left);
            let event_time = self.scan_events(system, &plan, &k);
            let mut t_stop = event_time.unwrap_or(plan.t_new);
            let sig_change = if has_signature {
                self.locate_signature_change(system, &plan, &k, end, t_stop, sig_left)
            } else {
                None
            };
            if let Some(b) = sig_change {
                t_stop = b.hi;
            }
            self.deliver_step(observer, &plan, &k, t_stop, t_end, wants_steps);

            if let Some(b) = sig_change {
                self.restart_at_signature_change(system, observer, &plan, &k, b, sig_left)?;
                sig_left = b.after;
                continue;
            }
            let Some(t_event) = event_time else {
                sig_left = end.sig_end;
                if self.advance_to_step_end(&plan, &k, t_end) {
                    break;
                }
                continue;
            };
            let action =
                self.handle_located_event(system, observer, &plan, &k, t_event, control.h)?;
            if action == EventAction::Stop {
                self.stats.stopped_by_event = true;
                break;
            }
            self.restart_at(system, t_event, n, m)?;
            if has_signature {
                sig_left = system.signature(t_event, &self.y);
            }
        }
        self.h_next = Some(control.h);
        self.facold = control.facold;
        Ok(())
    }

    /// Checks the call's inputs, sizes the buffers and loads the start state.
    fn load_start(
        &mut self,
        y0: Option<&[f64]>,
        t0: f64,
        t_end: f64,
        n: usize,
        m: usize,
    ) -> Result<(), IntegrateError> {
        let given = y0.map_or(self.y.len(), <[f64]>::len);
        if given != n {
            return Err(IntegrateError::InvalidInput {
                t: t0,
                reason: format!("y0 has {given} components, system dimension is {n}"),
            });
        }
        if !(t0.is_finite() && t_end.is_finite() && t_end >= t0) {
            return Err(IntegrateError::InvalidInput {
                t: t0,
                reason: format!("time span [{t0}, {t_end}] must be finite and forward"),
            });
        }
        self.prepare(n, m, t0)?;
        if let Some(y0) = y0 {
            self.y.copy_from_slice(y0);
        }
        if rk::first_non_finite(&self.y).is_some() {
            return Err(IntegrateError::NonFinite {
                t: t0,
                what: NonFiniteKind::State,
            });
        }
        Ok(())
    }

    /// Restart at `(t, self.y)`: the mode or the state may have changed, so
    /// the FSAL derivative and the event values there are stale.
    fn restart_at<S: OdeSystem + ?Sized>(
        &mut self,
        system: &mut S,
        t: f64,
        n: usize,
        m: usize,
    ) -> Result<(), IntegrateError> {
        self.derivative_at(system, t, n)?;
        self.events_at(system, t, m);
        Ok(())
    }

    /// The derivative at `(t, self.y)`, the first stage of the next step.
    fn derivative_at<S: OdeSystem + ?Sized>(
        &mut self,
        system: &mut S,
        t: f64,
        n: usize,
    ) -> Result<(), IntegrateError> {
        system.rhs(t, &self.y, &mut self.k[..n]);
        self.stats.rhs_evaluations += 1;
        if rk::first_non_finite(&self.k[..n]).is_some() {
            return Err(IntegrateError::NonFinite {
                t,
                what: NonFiniteKind::Derivative,
            });
        }
        Ok(())
    }

    /// The event values at `(t, self.y)`, the left end of the next scan.
    fn events_at<S: OdeSystem + ?Sized>(&mut self, system: &mut S, t: f64, m: usize) {
        if m > 0 {
            system.events(t, &self.y, &mut self.events.g_left);
            self.stats.event_evaluations += 1;
        }
    }

    fn event_tolerance(&self, t: f64, h: f64) -> f64 {
        let scale = t.abs() + h.abs();
        (self.settings.event_abs_tol + self.settings.event_rel_tol * scale)
            .max(2.0 * f64::EPSILON * scale)
    }

    /// The kept or configured step size, else one from the derivatives.
    fn first_step_size<S: OdeSystem + ?Sized>(
        &mut self,
        system: &mut S,
        t0: f64,
        k: &StepConstants,
    ) -> f64 {
        let n = k.n;
        match self.h_next.or(self.settings.h_init) {
            Some(h) if h > 0.0 && h.is_finite() => h,
            _ => {
                let (f0, f_tmp) = self.k.split_at_mut(n);
                rk::initial_step(
                    system,
                    k.method,
                    t0,
                    &self.y,
                    f0,
                    &self.atol,
                    &self.rtol,
                    k.h_max,
                    &mut self.y_stage,
                    &mut f_tmp[..n],
                    &mut self.stats.rhs_evaluations,
                )
            }
        }
        .min(k.h_max)
    }

    /// The event values and the signature at the start; returns whether the
    /// system has a signature, and the signature there.
    fn start_events<S: OdeSystem + ?Sized>(
        &mut self,
        system: &mut S,
        t0: f64,
        m: usize,
    ) -> (bool, u64) {
        self.events_at(system, t0, m);
        let has_signature = system.has_signature();
        let sig_left = if has_signature {
            system.signature(t0, &self.y)
        } else {
            0
        };
        (has_signature, sig_left)
    }

    /// The samples up to the start time not yet delivered.
    fn deliver_start_samples<O: Observer + ?Sized>(&mut self, t0: f64, observer: &mut O) {
        self.next_sample = first_sample_index(&self.settings.sampling, t0, self.next_sample);
        while let Some(s) = sample_time(&self.settings.sampling, self.next_sample) {
            if s > t0 {
                break;
            }
            observer.on_sample(s, &self.y);
            self.next_sample += 1;
        }
    }

    /// Fails when the step budget is spent or the step size fell below the
    /// floor (a non-finite failure when that is why it shrank).
    fn check_step(&self, t: f64, control: &Controller) -> Result<(), IntegrateError> {
        if control.attempts >= self.settings.max_steps {
            return Err(IntegrateError::MaxStepsExceeded {
                t,
                max_steps: self.settings.max_steps,
            });
        }
        let h = control.h;
        let h_floor = self.settings.h_min.max(10.0 * f64::EPSILON * t.abs());
        if !(h >= h_floor && h > 0.0) {
            return Err(match control.last_non_finite {
                Some(what) => IntegrateError::NonFinite { t, what },
                None => IntegrateError::StepSizeUnderflow {
                    t,
                    h,
                    h_min: h_floor,
                },
            });
        }
        Ok(())
    }

    /// The trial step from `t`: `h`, or to the stop (the end, or the next
    /// sample when samples are step ends) when that is at most 1 % further.
    #[inline]
    fn plan_step(&self, t: f64, h: f64, t_end: f64) -> StepPlan {
        let stop_at = match sample_time(&self.settings.sampling, self.next_sample) {
            Some(s) if self.settings.samples_at_step_ends && s > t && s < t_end => s,
            _ => t_end,
        };
        let reaches_end = t + 1.01 * h >= stop_at;
        let (h_step, t_new) = if reaches_end {
            (stop_at - t, stop_at)
        } else {
            (h, t + h)
        };
        StepPlan {
            t,
            h_unclamped: h,
            h_step,
            t_new,
            reaches_end,
        }
    }

    /// One trial of the method with its error test (and, for methods that
    /// need it, the derivative at the new point); `None` when rejected, with
    /// the controller set for the retry.
    fn try_step<S: OdeSystem + ?Sized>(
        &mut self,
        system: &mut S,
        plan: &StepPlan,
        k: &StepConstants,
        control: &mut Controller,
    ) -> Option<AcceptedError> {
        let trial = rk::attempt(
            k.method,
            system,
            plan.t,
            plan.h_step,
            &self.y,
            &mut self.k,
            &mut self.y_new,
            &mut self.y_stage,
            &mut self.y_dense,
            &self.atol,
            &self.rtol,
            &mut self.stats.rhs_evaluations,
        );
        let err = match trial {
            Trial::Finite(err, dominant) => {
                if self.stats.error_dominance.len() != self.y.len() {
                    self.stats.error_dominance.resize(self.y.len(), 0);
                }
                self.stats.error_dominance[dominant] += 1;
                err
            }
            Trial::NonFiniteState | Trial::NonFiniteDerivative => {
                // Shrink hard; if this keeps happening the step floor
                // turns it into a non-finite error.
                let what = if trial == Trial::NonFiniteState {
                    NonFiniteKind::State
                } else {
                    NonFiniteKind::Derivative
                };
                self.stats.rejected_steps += 1;
                control.reject(plan.h_step * k.min_factor, Some(what));
                return None;
            }
        };

        let fac11 = err.powf(k.expo1);
        if err > 1.0 {
            self.stats.rejected_steps += 1;
            control.reject(
                plan.h_step / (1.0 / k.min_factor).min(fac11 / k.safety),
                None,
            );
            return None;
        }
        if rk::evaluates_fsal_after_accept(k.method)
            && !rk::finish_fsal(
                k.method,
                system,
                plan.t_new,
                &self.y_new,
                &mut self.k,
                &mut self.stats.rhs_evaluations,
            )
        {
            self.stats.rejected_steps += 1;
            control.reject(plan.h_step * k.min_factor, Some(NonFiniteKind::Derivative));
            return None;
        }
        Some(AcceptedError { err, fac11 })
    }

    /// The signature at the accepted step's end, and the dense output when
    /// anything needs it (events, steps, a sample inside, a signature change).
    fn prepare_output<S: OdeSystem + ?Sized>(
        &mut self,
        system: &mut S,
        plan: &StepPlan,
        k: &StepConstants,
        wants_steps: bool,
        has_signature: bool,
        sig_left: u64,
    ) -> StepEnd {
        let sample_inside =
            sample_time(&self.settings.sampling, self.next_sample).is_some_and(|s| s < plan.t_new);
        let sig_end = if has_signature {
            system.signature(plan.t_new, &self.y_new)
        } else {
            0
        };
        let sig_changed_at_end = sig_end != sig_left;
        let dense_ready = k.method != Method::Dop853 || k.m > 0 || wants_steps || sample_inside;
        if dense_ready || sig_changed_at_end {
            rk::prepare_dense(
                k.method,
                system,
                plan.t,
                plan.h_step,
                &self.y,
                &self.y_new,
                &mut self.k,
                &mut self.y_stage,
                &mut self.dense,
                &mut self.stats.rhs_evaluations,
            );
        }
        StepEnd {
            sig_end,
            dense_ready,
        }
    }

    /// The first located event in the accepted step, if any.
    fn scan_events<S: OdeSystem + ?Sized>(
        &mut self,
        system: &mut S,
        plan: &StepPlan,
        k: &StepConstants,
    ) -> Option<f64> {
        if k.m == 0 {
            return None;
        }
        let params = ScanParams {
            subintervals: k.subintervals,
            tolerance: self.event_tolerance(plan.t, plan.h_step),
            quiet_until: self.quiet_until,
        };
        let view = dense_view(&self.dense, k, plan);
        events::scan_step(
            system,
            &view,
            plan.t_new,
            &self.y_new,
            params,
            &mut self.events,
            &mut self.stats.event_evaluations,
        )
    }

    /// The first checked point in `(t, t_stop]` where the signature differs
    /// from `sig_left`, bracketed by bisection.
    fn locate_signature_change<S: OdeSystem + ?Sized>(
        &mut self,
        system: &mut S,
        plan: &StepPlan,
        k: &StepConstants,
        end: StepEnd,
        t_stop: f64,
        sig_left: u64,
    ) -> Option<SignatureBracket> {
        let (t, h_step) = (plan.t, plan.h_step);
        let checks = if end.dense_ready { k.subintervals } else { 1 };
        let mut lo = t;
        for j in 1..=checks {
            let tj = if j == checks {
                t_stop
            } else {
                (t + h_step * j as f64 / checks as f64).min(t_stop)
            };
            if tj <= lo {
                continue;
            }
            let sj = if tj == plan.t_new {
                end.sig_end
            } else {
                dense_view(&self.dense, k, plan).eval(tj, &mut self.y_sig_hi);
                system.signature(tj, &self.y_sig_hi)
            };
            if sj != sig_left {
                return Some(self.bisect_signature(system, plan, k, lo, tj, sj, sig_left));
            }
            lo = tj;
        }
        None
    }

    /// Bisects `[lo, hi]` (signature `sig_left` at `lo`, `s_hi` at `hi`) on
    /// the dense output to the event tolerance.
    #[allow(clippy::too_many_arguments)]
    fn bisect_signature<S: OdeSystem + ?Sized>(
        &mut self,
        system: &mut S,
        plan: &StepPlan,
        k: &StepConstants,
        mut lo: f64,
        mut hi: f64,
        mut s_hi: u64,
        sig_left: u64,
    ) -> SignatureBracket {
        let tol = self.event_tolerance(plan.t, plan.h_step);
        let view = dense_view(&self.dense, k, plan);
        while hi - lo > tol {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            view.eval(mid, &mut self.y_sig_hi);
            let sm = system.signature(mid, &self.y_sig_hi);
            if sm == sig_left {
                lo = mid;
            } else {
                hi = mid;
                s_hi = sm;
            }
        }
        SignatureBracket {
            lo,
            hi,
            after: s_hi,
        }
    }

    /// The samples in the step up to `t_stop`, then the step itself to an
    /// observer that wants steps.
    fn deliver_step<O: Observer + ?Sized>(
        &mut self,
        observer: &mut O,
        plan: &StepPlan,
        k: &StepConstants,
        t_stop: f64,
        t_end: f64,
        wants_steps: bool,
    ) {
        let view = dense_view(&self.dense, k, plan);
        while let Some(s) = sample_time(&self.settings.sampling, self.next_sample) {
            if s > t_stop || s > t_end {
                break;
            }
            if s == plan.t_new {
                observer.on_sample(s, &self.y_new);
            } else {
                view.eval(s, &mut self.y_dense);
                observer.on_sample(s, &self.y_dense);
            }
            self.next_sample += 1;
        }
        if wants_steps {
            observer.on_step(&DenseStep {
                view,
                t_end: t_stop,
            });
        }
    }

    /// Cuts the step at a located signature change: the states at both
    /// ends of the bracket, the restart there and the observer's report.
    fn restart_at_signature_change<S, O>(
        &mut self,
        system: &mut S,
        observer: &mut O,
        plan: &StepPlan,
        k: &StepConstants,
        b: SignatureBracket,
        sig_left: u64,
    ) -> Result<(), IntegrateError>
    where
        S: OdeSystem + ?Sized,
        O: Observer + ?Sized,
    {
        let (t, lo, hi) = (plan.t, b.lo, b.hi);
        let view = dense_view(&self.dense, k, plan);
        if lo == t {
            self.y_sig_lo.copy_from_slice(&self.y);
        } else {
            view.eval(lo, &mut self.y_sig_lo);
        }
        if hi == plan.t_new {
            self.y_sig_hi.copy_from_slice(&self.y_new);
        } else {
            // The restart state by a step of the method from t to
            // hi (shorter than the accepted one, so within its
            // error), not by the dense output, whose lower order
            // would add an error at every restart (measured: DOPRI5
            // on the standing wave, 1,295 topology restarts in 3 ms).
            let trial = rk::attempt(
                k.method,
                system,
                t,
                hi - t,
                &self.y,
                &mut self.k,
                &mut self.y_sig_hi,
                &mut self.y_stage,
                &mut self.y_dense,
                &self.atol,
                &self.rtol,
                &mut self.stats.rhs_evaluations,
            );
            if !matches!(trial, Trial::Finite(..)) {
                view.eval(hi, &mut self.y_sig_hi);
            }
        }
        self.y.copy_from_slice(&self.y_sig_hi);
        self.t = hi;
        self.stats.signature_changes += 1;
        observer.on_signature_change(&SignatureChange {
            t_before: lo,
            t: hi,
            before: sig_left,
            after: b.after,
            state_before: &self.y_sig_lo,
            state_after: &self.y_sig_hi,
        });
        self.restart_at(system, hi, k.n, k.m)
    }

    /// Moves to the accepted step's end (its last stage is the next step's
    /// first); returns true when the call pauses there.
    #[inline]
    fn advance_to_step_end(&mut self, plan: &StepPlan, k: &StepConstants, t_end: f64) -> bool {
        let (fsal, n) = (k.fsal, k.n);
        std::mem::swap(&mut self.y, &mut self.y_new);
        self.k.copy_within(fsal * n..(fsal + 1) * n, 0);
        self.t = plan.t_new;
        let pause = self.settings.pause_after_accepted;
        if pause > 0 && self.stats.accepted_steps >= pause && self.t < t_end {
            self.stats.paused = true;
            return true;
        }
        false
    }

    /// Moves to a located event: the state there from the dense output, the
    /// system's handling, the observer's report and the quiet window after
    /// it; returns the system's action.
    fn handle_located_event<S, O>(
        &mut self,
        system: &mut S,
        observer: &mut O,
        plan: &StepPlan,
        k: &StepConstants,
        t_event: f64,
        h: f64,
    ) -> Result<EventAction, IntegrateError>
    where
        S: OdeSystem + ?Sized,
        O: Observer + ?Sized,
    {
        if t_event == plan.t_new {
            self.y_event.copy_from_slice(&self.y_new);
        } else {
            dense_view(&self.dense, k, plan).eval(t_event, &mut self.y_event);
        }
        self.y.copy_from_slice(&self.y_event);
        self.t = t_event;
        let fired = &self.events.fired;
        self.events.quiet.iter_mut().for_each(|q| *q = false);
        for &i in fired {
            self.events.quiet[i] = true;
        }
        let action = system.handle_event(t_event, &mut self.y, fired);
        for &i in fired {
            self.stats.events[i] += 1;
        }
        observer.on_event(&EventReport {
            t: t_event,
            fired,
            state_before: &self.y_event,
            state_after: &self.y,
        });
        if rk::first_non_finite(&self.y).is_some() {
            // Keep a finite last good state for the caller.
            self.y.copy_from_slice(&self.y_event);
            return Err(IntegrateError::NonFinite {
                t: t_event,
                what: NonFiniteKind::State,
            });
        }
        self.quiet_until = t_event + self.event_tolerance(t_event, h);
        Ok(action)
    }
}
