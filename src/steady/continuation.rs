//! Pseudo-arclength continuation of the steady state in the excitation
//! frequency or the rotor speed.
//!
//! Scaled unknowns `z = x / col` (fixed column scales from the start) and
//! parameter `mu = lambda / |lambda_end - lambda_start|`; equations scaled by
//! the magnitudes of their terms at the last converged point. Tangent `t` of
//! `F(z, mu) = 0` from `[F_z F_mu; t_prev^T] t = [0; 1]`, normalised;
//! predictor `y + h t`; corrector: chord Newton on `[F; t^T (y - y_pred)]`
//! with the Jacobian of the last converged point (its forward differences
//! also give the next tangent). A sign change of `t_mu = d mu / ds` between
//! two points brackets a turning point; it is located by bisection on the
//! step length from the earlier point until `|t_mu| <` [`TURNING_TOLERANCE`].
//! A branch that comes back through its start state is closed and stops
//! there ([`CLOSURE_TOLERANCE`]).

#![allow(clippy::needless_range_loop)] // index arithmetic over scaled vectors reads clearer

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::{Eval, OperatingPoint, SteadyError, SteadyLoad, SteadyReport, SteadySolver};

/// `|d mu / ds|` below which a located turning point is accepted.
pub const TURNING_TOLERANCE: f64 = 1e-6;

/// Largest gap, in unknowns scaled by the start's operating amplitude,
/// between the branch crossing its start value again and the start state
/// for the branch to count as closed (distinct branches at one parameter
/// value differ by a good part of the amplitude).
pub const CLOSURE_TOLERANCE: f64 = 0.02;

/// Scaled residual at which a corrector stops.
pub const CORRECTOR_TOLERANCE: f64 = 1e-9;

/// The continuation parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Parameter {
    FrequencyHz,
    SpeedRpm,
}

impl Parameter {
    pub fn name(self) -> &'static str {
        match self {
            Parameter::FrequencyHz => "frequency_hz",
            Parameter::SpeedRpm => "speed_rpm",
        }
    }

    /// `op` with this parameter set to `value`.
    pub fn apply(self, op: &OperatingPoint, value: f64) -> OperatingPoint {
        let mut o = *op;
        match self {
            Parameter::FrequencyHz => o.frequency_hz = value,
            Parameter::SpeedRpm => o.load = SteadyLoad::Speed { speed_rpm: value },
        }
        o
    }
}

/// Settings of a continuation run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuationOptions {
    pub parameter: Parameter,
    pub start: f64,
    pub end: f64,
    /// Largest step: the span divided by `points - 1` (in the scaled arclength).
    pub points: usize,
    pub max_steps: usize,
    pub corrector_iterations: usize,
    /// Stop after this many located turning points (0: no limit).
    pub max_turning_points: usize,
}

/// One point of a branch.
#[derive(Debug, Clone, Serialize)]
pub struct BranchPoint {
    pub parameter: f64,
    /// `d mu / ds` of the unit tangent (scaled parameter per scaled arclength).
    pub parameter_rate: f64,
    pub turning_point: bool,
    pub report: SteadyReport,
    #[serde(skip)]
    pub unknowns: Vec<f64>,
}

/// Relative amplitude change below which a landing is the state left.
pub const SAME_STATE_AMPLITUDE: f64 = 1e-3;

/// Where a quasi-static sweep jumps.
#[derive(Debug, Clone, Serialize)]
pub struct Jump {
    pub parameter: f64,
    pub from_amplitude_m: f64,
    pub to_amplitude_m: f64,
    pub from_speed_rpm: f64,
    pub to_speed_rpm: f64,
    pub from_torque_nm: f64,
    pub to_torque_nm: f64,
    /// False when no computed segment carries on past the turning point in
    /// the sweep direction (the state jumps to a branch this run did not
    /// reach; the `to_` values are then NaN).
    pub landing_found: bool,
}

/// A continuation result.
#[derive(Debug, Clone, Serialize)]
pub struct Branch {
    pub parameter: Parameter,
    pub points: Vec<BranchPoint>,
    /// Indices into `points` of the located turning points.
    pub turning_points: Vec<usize>,
    pub steps: usize,
    pub contact_evaluations: usize,
    /// Why the branch stops short of the requested end, when it does: the
    /// exact solve at the end value failed after the branch had reached it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_error: Option<String>,
    /// The branch came back through its first point (a closed loop between
    /// turning points): it stops there, each turning point listed once, and
    /// its last point is the start re-solved at the start value.
    pub closed: bool,
}

struct Work {
    row: Vec<f64>,
    col: Vec<f64>,
    mu_scale: f64,
}

/// A converged point of the branch (scaled), its unit tangent and the
/// extended Jacobian there (the chord Jacobian of the next corrector).
struct ArcPoint {
    y: Vec<f64>,
    t: Vec<f64>,
    jac: DMatrix<f64>,
}

/// The next step length after a corrector of `its` iterations: the
/// parameter advances by at most `h_max` per step; the arclength may be
/// longer where the state changes fast (near resonance). Chord iterations
/// cost one evaluation each, a Jacobian ~25: long steps with more chord
/// iterations are cheaper.
fn next_step_length(h: f64, its: usize, h_max: f64, parameter_rate: f64) -> f64 {
    let h_cap = h_max / parameter_rate.abs().max(0.05);
    if its <= 6 {
        (1.5 * h).min(h_cap)
    } else if its <= 10 {
        h.min(h_cap)
    } else {
        0.7 * h
    }
}

impl Branch {
    /// Parameter ranges `[lo, hi]` of the segments between turning points
    /// (adjacent segments share their turning point).
    pub fn segments(&self) -> Vec<(usize, usize)> {
        let mut cuts = vec![0];
        cuts.extend(self.turning_points.iter().copied());
        cuts.push(self.points.len() - 1);
        cuts.dedup();
        cuts.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Number of steady states at `value` (branches coexisting there).
    pub fn coexisting_at(&self, value: f64) -> usize {
        self.points
            .windows(2)
            .filter(|w| {
                let (a, b) = (w[0].parameter, w[1].parameter);
                (a - value) * (b - value) < 0.0 || a == value
            })
            .count()
    }

    /// Jumps of a quasi-static sweep in `direction` (-1 down, +1 up): at each
    /// turning point where the followed segment turns back, the state
    /// drops onto the other segment that carries on in the sweep direction
    /// (linear interpolation in the parameter on that segment).
    pub fn jumps(&self, direction: f64) -> Vec<Jump> {
        let segs = self.segments();
        let mut out = Vec::new();
        for (si, &(a, b)) in segs.iter().enumerate() {
            let pa = self.points[a].parameter;
            let pb = self.points[b].parameter;
            // The followed segment runs in the sweep direction and ends in a turning point.
            if (pb - pa) * direction <= 0.0 || !self.turning_points.contains(&b) {
                continue;
            }
            let tp = &self.points[b];
            let v = tp.parameter;
            let before = out.len();
            // A landing on the state it left is no jump: a cluster of
            // turning points where the branch wiggles within the corrector's
            // tolerance (seen near folds at low drive voltage).
            let mut spurious = false;
            for (sj, &(c, d)) in segs.iter().enumerate() {
                if sj == si || sj + 1 == si || sj == si + 1 {
                    continue;
                }
                let pts = &self.points[c..=d];
                for w in pts.windows(2) {
                    let (x0, x1) = (w[0].parameter, w[1].parameter);
                    if (x0 - v) * (x1 - v) <= 0.0 && x1 != x0 {
                        let f = (v - x0) / (x1 - x0);
                        let lerp = |p: f64, q: f64| p + f * (q - p);
                        let to = lerp(
                            w[0].report.operating_amplitude_m,
                            w[1].report.operating_amplitude_m,
                        );
                        let from = tp.report.operating_amplitude_m;
                        if (to - from).abs() <= SAME_STATE_AMPLITUDE * from.abs() {
                            spurious = true;
                            break;
                        }
                        out.push(Jump {
                            parameter: v,
                            from_amplitude_m: tp.report.operating_amplitude_m,
                            to_amplitude_m: to,
                            from_speed_rpm: tp.report.speed_rpm,
                            to_speed_rpm: lerp(w[0].report.speed_rpm, w[1].report.speed_rpm),
                            from_torque_nm: tp.report.torque_nm,
                            to_torque_nm: lerp(w[0].report.torque_nm, w[1].report.torque_nm),
                            landing_found: true,
                        });
                        break;
                    }
                }
            }
            if out.len() == before && !spurious {
                out.push(Jump {
                    parameter: v,
                    from_amplitude_m: tp.report.operating_amplitude_m,
                    to_amplitude_m: f64::NAN,
                    from_speed_rpm: tp.report.speed_rpm,
                    to_speed_rpm: f64::NAN,
                    from_torque_nm: tp.report.torque_nm,
                    to_torque_nm: f64::NAN,
                    landing_found: false,
                });
            }
        }
        out
    }
}

impl SteadySolver<'_> {
    fn scaled_residual(
        &mut self,
        op: &OperatingPoint,
        par: Parameter,
        w: &Work,
        y: &[f64],
        out: &mut [f64],
    ) -> Result<(), SteadyError> {
        let nu = y.len() - 1;
        let o = par.apply(op, y[nu] * w.mu_scale);
        let fr = self.frame(&o)?;
        let x: Vec<f64> = (0..nu).map(|i| y[i] * w.col[i]).collect();
        let mut ev = Eval::default();
        self.evaluate(&fr, &x, &mut ev, true)?;
        for i in 0..nu {
            out[i] = ev.r[i] / w.row[i];
        }
        Ok(())
    }

    /// `[F_z F_mu]` by forward differences at `y` (residual `f0`).
    fn extended_jacobian(
        &mut self,
        op: &OperatingPoint,
        par: Parameter,
        w: &Work,
        y: &[f64],
        f0: &[f64],
    ) -> Result<DMatrix<f64>, SteadyError> {
        let n = y.len();
        let nu = n - 1;
        let mut jac = DMatrix::zeros(nu, n);
        let mut yp = y.to_vec();
        let mut fp = vec![0.0; nu];
        let h_rel = self.options.difference_step;
        for j in 0..n {
            let h = h_rel * y[j].abs().max(1.0);
            yp[j] = y[j] + h;
            self.scaled_residual(op, par, w, &yp, &mut fp)?;
            yp[j] = y[j];
            for i in 0..nu {
                jac[(i, j)] = (fp[i] - f0[i]) / h;
            }
        }
        Ok(jac)
    }

    fn tangent(jac: &DMatrix<f64>, prev: &[f64]) -> Option<Vec<f64>> {
        let n = jac.ncols();
        let mut a = DMatrix::zeros(n, n);
        a.view_mut((0, 0), (n - 1, n)).copy_from(jac);
        for j in 0..n {
            a[(n - 1, j)] = prev[j];
        }
        let mut b = DVector::zeros(n);
        b[n - 1] = 1.0;
        let t = a.lu().solve(&b)?;
        let norm = t.norm();
        let mut t: Vec<f64> = t.iter().map(|v| v / norm).collect();
        let dot: f64 = t.iter().zip(prev).map(|(a, b)| a * b).sum();
        if dot < 0.0 {
            t.iter_mut().for_each(|v| *v = -*v);
        }
        Some(t)
    }

    /// Projects the axial balance of the unknowns in scaled `y`.
    fn project_scaled(
        &mut self,
        op: &OperatingPoint,
        par: Parameter,
        w: &Work,
        y: &mut [f64],
    ) -> Result<(), SteadyError> {
        let nu = y.len() - 1;
        let o = par.apply(op, y[nu] * w.mu_scale);
        let fr = self.frame(&o)?;
        let mut x: Vec<f64> = (0..nu).map(|i| y[i] * w.col[i]).collect();
        self.project_axial(&fr, &mut x)?;
        for i in 0..nu {
            y[i] = x[i] / w.col[i];
        }
        Ok(())
    }

    /// Corrector from `pred` along the hyperplane normal to `t`; chord
    /// Jacobian `jac`. Returns the converged point and its iterations.
    #[allow(clippy::too_many_arguments)]
    fn correct(
        &mut self,
        op: &OperatingPoint,
        par: Parameter,
        w: &Work,
        jac: &DMatrix<f64>,
        t: &[f64],
        pred: &[f64],
        max_it: usize,
    ) -> Option<(Vec<f64>, usize)> {
        let n = pred.len();
        let nu = n - 1;
        let mut a = DMatrix::zeros(n, n);
        a.view_mut((0, 0), (nu, n)).copy_from(jac);
        for j in 0..n {
            a[(nu, j)] = t[j];
        }
        let lu = a.lu();
        let mut y = pred.to_vec();
        self.project_scaled(op, par, w, &mut y).ok()?;
        let mut f = vec![0.0; nu];
        let mut last = f64::INFINITY;
        for it in 0..max_it {
            self.scaled_residual(op, par, w, &y, &mut f).ok()?;
            let norm = f.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            // Points along the way need not reach the contact solver's noise
            // floor (~1e-10 near full contact); the end point is re-solved.
            if norm <= CORRECTOR_TOLERANCE.max(self.options.tolerance) {
                return Some((y, it));
            }
            if !norm.is_finite() || (it > 2 && norm > 0.8 * last) {
                return None;
            }
            last = norm;
            let mut rhs = DVector::zeros(n);
            for i in 0..nu {
                rhs[i] = -f[i];
            }
            rhs[nu] = -t
                .iter()
                .zip(&y)
                .zip(pred)
                .map(|((t, y), p)| t * (y - p))
                .sum::<f64>();
            let d = lu.solve(&rhs)?;
            for i in 0..n {
                y[i] += d[i];
            }
        }
        None
    }

    fn branch_point(
        &mut self,
        op: &OperatingPoint,
        par: Parameter,
        w: &Work,
        y: &[f64],
        rate: f64,
        turning: bool,
    ) -> Result<BranchPoint, SteadyError> {
        let nu = y.len() - 1;
        let value = y[nu] * w.mu_scale;
        let o = par.apply(op, value);
        let fr = self.frame(&o)?;
        let x: Vec<f64> = (0..nu).map(|i| y[i] * w.col[i]).collect();
        let st = self.finish(&fr, &o, &x, 0)?;
        Ok(BranchPoint {
            parameter: value,
            parameter_rate: rate,
            turning_point: turning,
            report: st.report,
            unknowns: x,
        })
    }

    /// Row scales at `y` (the magnitudes of the equations' terms).
    fn rows_at(
        &mut self,
        op: &OperatingPoint,
        par: Parameter,
        w: &Work,
        y: &[f64],
    ) -> Result<Vec<f64>, SteadyError> {
        let nu = y.len() - 1;
        let o = par.apply(op, y[nu] * w.mu_scale);
        let fr = self.frame(&o)?;
        let x: Vec<f64> = (0..nu).map(|i| y[i] * w.col[i]).collect();
        let mut ev = Eval::default();
        self.evaluate(&fr, &x, &mut ev, true)?;
        Ok(ev.scale)
    }

    /// Continues the steady state of `op` in `options.parameter` from
    /// `start` to `end` (`guess`: unknowns at the start, else solved cold):
    /// predictor and chord corrector, the end solved exactly, turning points
    /// located, a closed branch stopped at its start, the step controlled.
    pub fn continuation(
        &mut self,
        op: &OperatingPoint,
        options: &ContinuationOptions,
        guess: Option<&[f64]>,
    ) -> Result<Branch, SteadyError> {
        let par = options.parameter;
        let span = options.end - options.start;
        if !(span.is_finite() && span != 0.0) {
            return Err(SteadyError::Input {
                field: par.name(),
                value: options.end,
                allowed: "an end different from the start (a finite range A..B)",
            });
        }
        let evals0 = self.evaluations;
        let op0 = par.apply(op, options.start);
        let (mut w, mut at) = self.branch_start(op, &op0, options, guess)?;
        let nu = at.y.len() - 1;
        let mu_scale = w.mu_scale;
        let h_max = 1.0 / (options.points.max(2) - 1) as f64;
        let mut h = 0.25 * h_max;
        let mut points = vec![self.branch_point(op, par, &w, &at.y, at.t[nu], false)?];
        let mut turning = Vec::new();
        let mut end_error = None;
        let mut closed = false;
        let y_start = at.y.clone();
        let end_mu = options.end / mu_scale;
        let mut steps = 0;
        while steps < options.max_steps {
            steps += 1;
            let Some((yn, its)) =
                self.predict_correct(op, par, &w, &at, h, options.corrector_iterations)
            else {
                h *= 0.5;
                if h < 1e-7 * h_max {
                    return Err(SteadyError::NotConverged {
                        point: self.describe(&par.apply(op, at.y[nu] * mu_scale)),
                        residual: f64::NAN,
                        tolerance: self.options.tolerance,
                        iterations: steps,
                        equation: "continuation corrector (step length below 1e-7 of the largest)"
                            .into(),
                    });
                }
                continue;
            };
            // Passed the end: finish exactly there with the parameter fixed.
            if (yn[nu] - end_mu) * span.signum() > 0.0 {
                match self.solve_at_end(op, options, &w, &at, &yn) {
                    Ok(p) => points.push(p),
                    Err(e) => end_error = Some(e.to_string()),
                }
                break;
            }
            let next = self.arc_point(op, par, &mut w, yn, &at.t)?;
            if next.t[nu] * at.t[nu] < 0.0 {
                let tp = self.locate_turning_point(op, options, &w, &at, h, &next)?;
                turning.push(points.len());
                points.push(tp);
                if options.max_turning_points > 0 && turning.len() >= options.max_turning_points {
                    points.push(self.branch_point(op, par, &w, &next.y, next.t[nu], false)?);
                    break;
                }
            }
            // After two turning points the branch may come back through its
            // start: without this test a loop is followed round until max_steps.
            if turning.len() >= 2 {
                if let Some(p) = self.closing_point(&op0, options, &w, &at, &next, &y_start)? {
                    points.push(p);
                    closed = true;
                    break;
                }
            }
            points.push(self.branch_point(op, par, &w, &next.y, next.t[nu], false)?);
            // Folded back behind the start by half the range: the branch
            // does not reach the end (a quasi-static sweep would jump).
            let back = (next.y[nu] - options.start / mu_scale) * span.signum();
            if back < -0.5 {
                break;
            }
            h = next_step_length(h, its, h_max, next.t[nu]);
            at = next;
        }
        Ok(Branch {
            parameter: par,
            points,
            turning_points: turning,
            end_error,
            closed,
            steps,
            contact_evaluations: self.evaluations - evals0,
        })
    }

    /// The branch's start: the state solved at `op0`, the scales fixed for
    /// the run and the first tangent (towards the end).
    fn branch_start(
        &mut self,
        op: &OperatingPoint,
        op0: &OperatingPoint,
        options: &ContinuationOptions,
        guess: Option<&[f64]>,
    ) -> Result<(Work, ArcPoint), SteadyError> {
        let par = options.parameter;
        let span = options.end - options.start;
        let first = self.solve(op0, guess)?;
        let fr0 = self.frame(op0)?;
        let x0 = first.unknowns.clone();
        let nu = x0.len();
        let mut col = self.column_scales(&fr0, &x0);
        // Fixed for the run: the amplitude may change by orders of magnitude.
        col.iter_mut().take(nu - 1).for_each(|c| *c = c.max(1e-6));
        let mu_scale = span.abs();
        let mut w = Work {
            row: vec![1.0; nu],
            col,
            mu_scale,
        };
        let mut y: Vec<f64> = (0..nu).map(|i| x0[i] / w.col[i]).collect();
        y.push(options.start / mu_scale);
        let mut towards_end = vec![0.0; nu + 1];
        towards_end[nu] = span.signum();
        let at = self.arc_point(op, par, &mut w, y, &towards_end)?;
        Ok((w, at))
    }

    /// The converged point `y` with the row scales there (kept in `w`), its
    /// Jacobian and its tangent, oriented along `t_prev`.
    fn arc_point(
        &mut self,
        op: &OperatingPoint,
        par: Parameter,
        w: &mut Work,
        y: Vec<f64>,
        t_prev: &[f64],
    ) -> Result<ArcPoint, SteadyError> {
        let nu = y.len() - 1;
        w.row = self.rows_at(op, par, w, &y)?;
        let mut f = vec![0.0; nu];
        self.scaled_residual(op, par, w, &y, &mut f)?;
        let jac = self.extended_jacobian(op, par, w, &y, &f)?;
        let t = Self::tangent(&jac, t_prev).ok_or_else(|| self.singular(op, &y, w, par))?;
        Ok(ArcPoint { y, t, jac })
    }

    /// Predictor `y + h t` from `at`, corrected with its chord Jacobian.
    fn predict_correct(
        &mut self,
        op: &OperatingPoint,
        par: Parameter,
        w: &Work,
        at: &ArcPoint,
        h: f64,
        max_it: usize,
    ) -> Option<(Vec<f64>, usize)> {
        let pred: Vec<f64> = at.y.iter().zip(&at.t).map(|(y, t)| y + h * t).collect();
        self.correct(op, par, w, &at.jac, &at.t, &pred, max_it)
    }

    /// The state at the end value, the step from `at` to `yn` having passed
    /// it: the interpolated guess first, then the converged states on either
    /// side of the end (measured: the guess can miss where the rigid rotor's
    /// torque balance is flat, at no load). A failure of all three loses
    /// nothing already computed: the branch ends at its last converged point
    /// and says why.
    fn solve_at_end(
        &mut self,
        op: &OperatingPoint,
        options: &ContinuationOptions,
        w: &Work,
        at: &ArcPoint,
        yn: &[f64],
    ) -> Result<BranchPoint, SteadyError> {
        let y = &at.y;
        let nu = y.len() - 1;
        let end_mu = options.end / w.mu_scale;
        let ope = options.parameter.apply(op, options.end);
        let frac = (end_mu - y[nu]) / (yn[nu] - y[nu]);
        let xg: Vec<f64> = (0..nu)
            .map(|i| (y[i] + frac * (yn[i] - y[i])) * w.col[i])
            .collect();
        let scaled = |v: &[f64]| -> Vec<f64> { (0..nu).map(|i| v[i] * w.col[i]).collect() };
        let st = self
            .solve(&ope, Some(&xg))
            .or_else(|e| self.solve(&ope, Some(&scaled(y))).map_err(|_| e))
            .or_else(|e| self.solve(&ope, Some(&scaled(yn))).map_err(|_| e))?;
        Ok(BranchPoint {
            parameter: options.end,
            parameter_rate: at.t[nu],
            turning_point: false,
            report: st.report,
            unknowns: st.unknowns,
        })
    }

    /// The turning point between `at` and `next` (`d mu / ds` changes sign):
    /// bisection on the step from `at`, `h` the step to `next`, until
    /// `|d mu / ds| <` [`TURNING_TOLERANCE`]; the last corrected point.
    fn locate_turning_point(
        &mut self,
        op: &OperatingPoint,
        options: &ContinuationOptions,
        w: &Work,
        at: &ArcPoint,
        h: f64,
        next: &ArcPoint,
    ) -> Result<BranchPoint, SteadyError> {
        let par = options.parameter;
        let (y, t) = (&at.y, &at.t);
        let nu = y.len() - 1;
        let mut f = vec![0.0; nu];
        let (mut lo, mut hi) = (0.0, h);
        let (mut tp_y, mut tp_t) = (next.y.clone(), next.t.clone());
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            let pm: Vec<f64> = y.iter().zip(t).map(|(y, t)| y + mid * t).collect();
            let Some((ym, _)) = self.correct(
                op,
                par,
                w,
                &at.jac,
                t,
                &pm,
                options.corrector_iterations + 10,
            ) else {
                break;
            };
            self.scaled_residual(op, par, w, &ym, &mut f)?;
            let jm = self.extended_jacobian(op, par, w, &ym, &f)?;
            let Some(tm) = Self::tangent(&jm, t) else {
                break;
            };
            let done = tm[nu].abs() < TURNING_TOLERANCE;
            if tm[nu] * t[nu] > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
            (tp_y, tp_t) = (ym, tm);
            if done {
                break;
            }
        }
        self.branch_point(op, par, w, &tp_y, tp_t[nu], true)
    }

    /// The start re-solved at `op0` when the step from `at` to `next` comes
    /// back through the start value in the start's direction with the state
    /// there the start's (scaled unknowns within [`CLOSURE_TOLERANCE`]).
    fn closing_point(
        &mut self,
        op0: &OperatingPoint,
        options: &ContinuationOptions,
        w: &Work,
        at: &ArcPoint,
        next: &ArcPoint,
        y_start: &[f64],
    ) -> Result<Option<BranchPoint>, SteadyError> {
        let (y, yn) = (&at.y, &next.y);
        let nu = y.len() - 1;
        let span = options.end - options.start;
        let mu0 = options.start / w.mu_scale;
        let crosses_start =
            (y[nu] - mu0) * span.signum() < 0.0 && (yn[nu] - mu0) * span.signum() >= 0.0;
        if !crosses_start {
            return Ok(None);
        }
        let frac = (mu0 - y[nu]) / (yn[nu] - y[nu]);
        let gap = (0..nu)
            .map(|i| (y[i] + frac * (yn[i] - y[i]) - y_start[i]).abs())
            .fold(0.0, f64::max);
        if gap < CLOSURE_TOLERANCE {
            let xg: Vec<f64> = (0..nu).map(|i| y_start[i] * w.col[i]).collect();
            let st = self.solve(op0, Some(&xg))?;
            return Ok(Some(BranchPoint {
                parameter: options.start,
                parameter_rate: next.t[nu],
                turning_point: false,
                report: st.report,
                unknowns: st.unknowns,
            }));
        }
        Ok(None)
    }

    /// The steady state at `op` reached the way drivers start a motor: solved
    /// `above_hz` above the target frequency (where the response is small
    /// and Newton from the free stator's response converges) and continued
    /// down to it, the branch a downward quasi-static sweep reaches. Falls
    /// back to Newton from the free response when that branch folds back
    /// before the target.
    pub fn solve_swept_down(
        &mut self,
        op: &OperatingPoint,
        above_hz: f64,
    ) -> Result<super::SteadyState, SteadyError> {
        // Newton from the free response can miss at one start frequency and
        // not at its neighbours (measured: usr60-rig at no load from
        // 46.9 kHz, while 46.5 and 47.3 kHz converge), so a few starts are
        // tried before the fallback.
        for factor in [1.0, 0.8, 1.25, 0.6] {
            let o = ContinuationOptions {
                parameter: Parameter::FrequencyHz,
                start: op.frequency_hz + factor * above_hz,
                end: op.frequency_hz,
                points: 40,
                max_steps: 4000,
                corrector_iterations: 15,
                max_turning_points: 0,
            };
            match self.continuation(op, &o, None) {
                Ok(b) => {
                    let last = b.points.last().expect("a branch has points");
                    if last.parameter == op.frequency_hz {
                        return self.solve(op, Some(&last.unknowns));
                    }
                    // Folded back before the target (or its end solve
                    // failed): not a start problem, so no other start.
                    break;
                }
                Err(_) => continue,
            }
        }
        self.solve(op, None)
    }

    fn singular(&self, op: &OperatingPoint, y: &[f64], w: &Work, par: Parameter) -> SteadyError {
        let nu = y.len() - 1;
        SteadyError::NotConverged {
            point: self.describe(&par.apply(op, y[nu] * w.mu_scale)),
            residual: f64::NAN,
            tolerance: self.options.tolerance,
            iterations: 0,
            equation: "singular extended Jacobian (a branch point)".into(),
        }
    }
}
