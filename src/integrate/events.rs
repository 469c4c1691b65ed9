//! Event detection inside one accepted step: sign scan over sub-intervals of
//! the dense output, Illinois root finding, and the set of events that fire
//! together.

use super::rk;
use super::{Direction, Method, OdeSystem};

/// The dense-output polynomial of one accepted step.
#[derive(Clone, Copy)]
pub(crate) struct DenseView<'a> {
    pub method: Method,
    pub n: usize,
    pub t_start: f64,
    pub h: f64,
    pub coefficients: &'a [f64],
}

impl DenseView<'_> {
    #[inline]
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        let theta = (t - self.t_start) / self.h;
        rk::eval_dense(self.method, self.coefficients, self.n, theta, out);
    }
}

/// Preallocated buffers for event handling (m = number of event functions).
#[derive(Default)]
pub(crate) struct EventWork {
    /// Event values at the left end of the current sub-interval.
    pub g_left: Vec<f64>,
    g_right: Vec<f64>,
    g_probe: Vec<f64>,
    g_best: Vec<f64>,
    g_bracket: Vec<f64>,
    excluded: Vec<bool>,
    candidates: Vec<usize>,
    /// Events firing at the located time (valid after `scan_step` returned Some).
    pub fired: Vec<usize>,
    /// Events whose root is the last restart point (they fired there, or the
    /// call started afresh): only these are silenced in the quiet window, so
    /// another event crossing just after a restart still fires.
    pub quiet: Vec<bool>,
    y_probe: Vec<f64>,
}

impl EventWork {
    pub fn resize(&mut self, n: usize, m: usize) {
        for g in [
            &mut self.g_left,
            &mut self.g_right,
            &mut self.g_probe,
            &mut self.g_best,
            &mut self.g_bracket,
        ] {
            g.resize(m, 0.0);
        }
        self.excluded.resize(m, false);
        self.quiet.resize(m, true);
        self.candidates.clear();
        self.candidates.reserve(m);
        self.fired.clear();
        self.fired.reserve(m);
        self.y_probe.resize(n, 0.0);
    }
}

/// Parameters of one scan.
#[derive(Clone, Copy)]
pub(crate) struct ScanParams {
    pub subintervals: usize,
    /// Width to which a crossing is bracketed; also the "same time" window.
    pub tolerance: f64,
    /// Crossings located before this time are the restart point's own root.
    pub quiet_until: f64,
}

#[inline]
fn sign(x: f64) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

#[inline]
fn flipped(left: f64, right: f64) -> bool {
    let s = sign(left);
    s != 0 && sign(right) != s
}

#[inline]
fn direction_allows(direction: Direction, left_sign: i8) -> bool {
    match direction {
        Direction::Either => true,
        Direction::Rising => left_sign < 0,
        Direction::Falling => left_sign > 0,
    }
}

/// Event values at `t`: exact step end or interpolated.
#[allow(clippy::too_many_arguments)]
#[inline]
fn events_at<S: OdeSystem + ?Sized>(
    system: &mut S,
    dense: &DenseView,
    t: f64,
    t_new: f64,
    y_new: &[f64],
    y_probe: &mut [f64],
    g: &mut [f64],
    event_evaluations: &mut u64,
) {
    *event_evaluations += 1;
    if t == t_new {
        system.events(t, y_new, g);
    } else {
        dense.eval(t, y_probe);
        system.events(t, y_probe, g);
    }
}

/// Scans one accepted step `[dense.t_start, t_new]` for the earliest event.
/// On entry `work.g_left` holds the event values at the step start; without an
/// event it holds them at `t_new` on return. With an event, returns its time
/// and leaves the firing indices in `work.fired`.
pub(crate) fn scan_step<S: OdeSystem + ?Sized>(
    system: &mut S,
    dense: &DenseView,
    t_new: f64,
    y_new: &[f64],
    params: ScanParams,
    work: &mut EventWork,
    event_evaluations: &mut u64,
) -> Option<f64> {
    let m = work.g_left.len();
    if m == 0 {
        return None;
    }
    let subintervals = params.subintervals.max(1);
    let t_old = dense.t_start;
    let h = t_new - t_old;
    let mut s_left = t_old;
    for j in 1..=subintervals {
        let s_right = if j == subintervals {
            t_new
        } else {
            t_old + h * (j as f64 / subintervals as f64)
        };
        events_at(
            system,
            dense,
            s_right,
            t_new,
            y_new,
            &mut work.y_probe,
            &mut work.g_right,
            event_evaluations,
        );
        let any_flip = (0..m).any(|i| flipped(work.g_left[i], work.g_right[i]));
        if any_flip {
            if let Some(t_event) = locate_in_subinterval(
                system,
                dense,
                t_new,
                y_new,
                s_left,
                s_right,
                params,
                work,
                event_evaluations,
            ) {
                return Some(t_event);
            }
        }
        std::mem::swap(&mut work.g_left, &mut work.g_right);
        s_left = s_right;
    }
    None
}

/// Finds the earliest allowed crossing in `[s_left, s_right]` (g values in
/// `g_left` / `g_right`) and fills `work.fired`.
#[allow(clippy::too_many_arguments)]
fn locate_in_subinterval<S: OdeSystem + ?Sized>(
    system: &mut S,
    dense: &DenseView,
    t_new: f64,
    y_new: &[f64],
    s_left: f64,
    s_right: f64,
    params: ScanParams,
    work: &mut EventWork,
    event_evaluations: &mut u64,
) -> Option<f64> {
    let m = work.g_left.len();
    let tol = params.tolerance;

    // Exclusions: wrong direction, or the crossing is the restart point's own
    // root (already flipped by the end of the quiet window).
    let quiet_probe = if s_left < params.quiet_until {
        let q = params.quiet_until.min(s_right);
        if q < s_right {
            events_at(
                system,
                dense,
                q,
                t_new,
                y_new,
                &mut work.y_probe,
                &mut work.g_probe,
                event_evaluations,
            );
        } else {
            work.g_probe.copy_from_slice(&work.g_right);
        }
        true
    } else {
        false
    };
    work.candidates.clear();
    for i in 0..m {
        let left_sign = sign(work.g_left[i]);
        let quiet = quiet_probe && work.quiet[i] && flipped(work.g_left[i], work.g_probe[i]);
        work.excluded[i] =
            left_sign == 0 || quiet || !direction_allows(system.event_direction(i), left_sign);
        if !work.excluded[i] && flipped(work.g_left[i], work.g_right[i]) {
            work.candidates.push(i);
        }
    }
    if work.candidates.is_empty() {
        return None;
    }

    // Earliest root: each candidate that has already flipped at the current
    // best time is bracketed within [s_left, best].
    let mut best = s_right;
    work.g_best.copy_from_slice(&work.g_right);
    for c in 0..work.candidates.len() {
        let i = work.candidates[c];
        if !flipped(work.g_left[i], work.g_best[i]) {
            continue;
        }
        work.g_bracket.copy_from_slice(&work.g_best);
        let b = illinois(
            system,
            dense,
            t_new,
            y_new,
            i,
            s_left,
            work.g_left[i],
            best,
            work.g_best[i],
            tol,
            work,
            event_evaluations,
        );
        if b < best {
            best = b;
            std::mem::swap(&mut work.g_best, &mut work.g_bracket);
        }
    }

    // Everything that has crossed by `best`, or within one tolerance after it,
    // fires now; the later ones would otherwise fall into the quiet window.
    let probe = (best + tol).min(s_right);
    if probe == s_right {
        work.g_probe.copy_from_slice(&work.g_right);
    } else {
        events_at(
            system,
            dense,
            probe,
            t_new,
            y_new,
            &mut work.y_probe,
            &mut work.g_probe,
            event_evaluations,
        );
    }
    work.fired.clear();
    for i in 0..m {
        if !work.excluded[i]
            && (flipped(work.g_left[i], work.g_best[i]) || flipped(work.g_left[i], work.g_probe[i]))
        {
            work.fired.push(i);
        }
    }
    Some(best)
}

/// Illinois (modified regula falsi) on event `index` over `[a, b]`, where
/// g(a) has a nonzero sign and g(b) has the other sign or is zero. Returns the
/// right end of a bracket no wider than `tol`; `work.g_bracket` then holds all
/// event values there.
#[allow(clippy::too_many_arguments)]
fn illinois<S: OdeSystem + ?Sized>(
    system: &mut S,
    dense: &DenseView,
    t_new: f64,
    y_new: &[f64],
    index: usize,
    mut a: f64,
    mut fa: f64,
    mut b: f64,
    mut fb: f64,
    tol: f64,
    work: &mut EventWork,
    event_evaluations: &mut u64,
) -> f64 {
    const ILLINOIS_ITERATIONS: usize = 60;
    const MAX_ITERATIONS: usize = 200;
    let left_sign = sign(fa);
    let mut last_side = 0i8;
    let mut iteration = 0;
    while b - a > tol && fb != 0.0 && iteration < MAX_ITERATIONS {
        iteration += 1;
        let mut m = if iteration <= ILLINOIS_ITERATIONS {
            b - fb * (b - a) / (fb - fa)
        } else {
            0.5 * (a + b)
        };
        if !m.is_finite() {
            m = 0.5 * (a + b);
        }
        // Keep the probe half a tolerance inside so the bracket must close.
        let half = 0.5 * tol;
        m = m.clamp(a + half, b - half);
        if m <= a || m >= b {
            break; // floating-point resolution reached
        }
        events_at(
            system,
            dense,
            m,
            t_new,
            y_new,
            &mut work.y_probe,
            &mut work.g_probe,
            event_evaluations,
        );
        let fm = work.g_probe[index];
        if sign(fm) == left_sign {
            a = m;
            fa = fm;
            if last_side == -1 {
                fb *= 0.5;
            }
            last_side = -1;
        } else {
            b = m;
            fb = fm;
            work.g_bracket.copy_from_slice(&work.g_probe);
            if last_side == 1 {
                fa *= 0.5;
            }
            last_side = 1;
        }
    }
    b
}
