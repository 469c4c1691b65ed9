//! Stage arithmetic of the two Runge-Kutta pairs: trial step, error norm,
//! dense-output coefficients and their evaluation. Everything works on
//! caller-owned flat buffers so nothing allocates.

use super::tableau::{ark548, dop853, dp5};
use super::{Method, OdeSystem};

/// Result of one trial step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Trial {
    /// Weighted RMS error estimate (accept when <= 1) and the component
    /// with the largest weighted error (the one that limits the step).
    Finite(f64, usize),
    NonFiniteState,
    NonFiniteDerivative,
}

/// Stage buffers needed by a method (in units of the state dimension).
pub(crate) fn stage_count(method: Method) -> usize {
    match method {
        // The stages plus the derivative at the new point.
        Method::Ark548 => ark548::TABLEAU.c.len() + 1,
        Method::Dopri5 => dp5::STAGES,
        Method::Dop853 => dop853::TOTAL_STAGES,
    }
}

/// Coefficient vectors of the dense-output polynomial.
pub(crate) fn dense_coefficient_count(method: Method) -> usize {
    match method {
        Method::Ark548 => 4,
        Method::Dopri5 => 5,
        Method::Dop853 => 8,
    }
}

/// Order used in the initial step guess and the step-size exponent.
pub(crate) fn error_exponent_order(method: Method) -> f64 {
    match method {
        Method::Ark548 => 5.0,
        Method::Dopri5 => 5.0,
        Method::Dop853 => 8.0,
    }
}

/// Index of the stage that holds f(t + h, y_new) after an accepted step.
pub(crate) fn fsal_stage(method: Method) -> usize {
    match method {
        Method::Ark548 => ark548::TABLEAU.c.len(),
        Method::Dopri5 => 6,
        Method::Dop853 => 12,
    }
}

/// Whether the derivative at the accepted point is a separate evaluation
/// (it is not a stage of the step: DOP853, and the additive methods, whose
/// explicit part is not FSAL).
pub(crate) fn evaluates_fsal_after_accept(method: Method) -> bool {
    matches!(method, Method::Dop853 | Method::Ark548)
}

#[inline]
fn stage(k: &[f64], j: usize, n: usize) -> &[f64] {
    &k[j * n..(j + 1) * n]
}

/// `out = y + h * sum_j row[j] * k_j`, skipping zero weights.
#[inline]
fn combine(y: &[f64], h: f64, row: &[f64], k: &[f64], n: usize, out: &mut [f64]) {
    out.copy_from_slice(y);
    for (j, &a) in row.iter().enumerate() {
        if a != 0.0 {
            let ha = h * a;
            for (o, &kv) in out.iter_mut().zip(stage(k, j, n)) {
                *o += ha * kv;
            }
        }
    }
}

/// `out = sum_j weights[j] * k_j`, skipping zero weights.
#[inline]
fn weighted_stage_sum(weights: &[f64], k: &[f64], n: usize, out: &mut [f64]) {
    out.fill(0.0);
    for (j, &w) in weights.iter().enumerate() {
        if w != 0.0 {
            for (o, &kv) in out.iter_mut().zip(stage(k, j, n)) {
                *o += w * kv;
            }
        }
    }
}

/// Runs stages `first..last` (0-based) of a tableau whose stage 0 is already in `k`.
#[allow(clippy::too_many_arguments)]
fn run_stages<S: OdeSystem + ?Sized>(
    system: &mut S,
    a: &[&[f64]],
    c: &[f64],
    stages: std::ops::Range<usize>,
    t: f64,
    h: f64,
    y: &[f64],
    k: &mut [f64],
    y_stage: &mut [f64],
    rhs_evaluations: &mut u64,
) {
    let n = y.len();
    for s in stages {
        combine(y, h, a[s], k, n, y_stage);
        system.rhs(t + c[s] * h, y_stage, &mut k[s * n..(s + 1) * n]);
        *rhs_evaluations += 1;
    }
}

/// Stages 2-6 of a Dormand-Prince 5 step (stage 1 already in `k`) and its
/// fifth-order solution into `y_new`.
#[allow(clippy::too_many_arguments)]
fn dopri5_solution<S: OdeSystem + ?Sized>(
    system: &mut S,
    t: f64,
    h: f64,
    y: &[f64],
    k: &mut [f64],
    y_stage: &mut [f64],
    y_new: &mut [f64],
    rhs_evaluations: &mut u64,
) {
    run_stages(
        system,
        &dp5::A,
        &dp5::C,
        1..6,
        t,
        h,
        y,
        k,
        y_stage,
        rhs_evaluations,
    );
    combine(y, h, dp5::A[6], k, y.len(), y_new);
}

/// One Dormand-Prince 5 step of fixed size `h` without error estimate
/// (six evaluations, no FSAL stage): `y_new = y + h sum b_j k_j`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn fixed_dopri5_step<S: OdeSystem + ?Sized>(
    system: &mut S,
    t: f64,
    h: f64,
    y: &[f64],
    k: &mut [f64],
    y_stage: &mut [f64],
    y_new: &mut [f64],
    rhs_evaluations: &mut u64,
) {
    system.rhs(t, y, &mut k[..y.len()]);
    *rhs_evaluations += 1;
    dopri5_solution(system, t, h, y, k, y_stage, y_new, rhs_evaluations);
}

/// Error scale of component `i` (Hairer's `sk`).
#[inline]
fn scale(atol: &[f64], rtol: &[f64], i: usize, y_old: f64, y_new: f64) -> f64 {
    atol[i] + rtol[i] * y_old.abs().max(y_new.abs())
}

/// Hairer's RMS norm of the error estimate `h * error`, and the component
/// with the largest weighted error.
fn rms_error(h: f64, error: &[f64], atol: &[f64], rtol: &[f64], y: &[f64], y_new: &[f64]) -> Trial {
    let n = y.len();
    let mut sum = 0.0;
    let mut dominant = (0, 0.0);
    for i in 0..n {
        let ratio = h * error[i] / scale(atol, rtol, i, y[i], y_new[i]);
        sum += ratio * ratio;
        if ratio.abs() > dominant.1 {
            dominant = (i, ratio.abs());
        }
    }
    let err = (sum / n as f64).sqrt();
    if err.is_finite() {
        Trial::Finite(err, dominant.0)
    } else {
        Trial::NonFiniteDerivative
    }
}

/// One trial step. On entry `k` stage 0 holds f(t, y). On exit `y_new` holds
/// the proposed solution; for DOPRI5 the FSAL stage is already evaluated, for
/// DOP853 the caller evaluates it with [`finish_dop853`] once accepted.
#[allow(clippy::too_many_arguments)]
pub(crate) fn attempt<S: OdeSystem + ?Sized>(
    method: Method,
    system: &mut S,
    t: f64,
    h: f64,
    y: &[f64],
    k: &mut [f64],
    y_new: &mut [f64],
    y_stage: &mut [f64],
    scratch: &mut [f64],
    atol: &[f64],
    rtol: &[f64],
    rhs_evaluations: &mut u64,
) -> Trial {
    let n = y.len();
    match method {
        Method::Dopri5 => {
            dopri5_solution(system, t, h, y, k, y_stage, y_new, rhs_evaluations);
            if first_non_finite(y_new).is_some() {
                return non_finite_cause(&k[..6 * n]);
            }
            system.rhs(t + h, y_new, &mut k[6 * n..7 * n]);
            *rhs_evaluations += 1;
            let error = &mut *scratch;
            weighted_stage_sum(&dp5::E, k, n, error);
            rms_error(h, error, atol, rtol, y, y_new)
        }
        Method::Ark548 => {
            let tab = &ark548::TABLEAU;
            let implicit = system.implicit_components();
            let stages = tab.c.len();
            for s in 1..stages {
                // Explicit weights for the explicit components, the ESDIRK
                // row below its diagonal for the implicit ones (the system
                // adds the diagonal term itself).
                combine(y, h, tab.explicit[s], k, n, y_stage);
                let row = &tab.implicit[s][..s];
                for i in implicit.clone() {
                    let mut acc = y[i];
                    for (j, &a) in row.iter().enumerate() {
                        if a != 0.0 {
                            acc += h * a * k[j * n + i];
                        }
                    }
                    y_stage[i] = acc;
                }
                let gamma_h = h * tab.implicit[s][s];
                system.rhs_implicit(
                    t + tab.c[s] * h,
                    y_stage,
                    gamma_h,
                    &mut k[s * n..(s + 1) * n],
                );
                *rhs_evaluations += 1;
            }
            combine(y, h, tab.b, k, n, y_new);
            if first_non_finite(y_new).is_some() {
                return non_finite_cause(&k[..stages * n]);
            }
            let error = &mut *scratch;
            error.fill(0.0);
            for j in 0..stages {
                let w = tab.b[j] - tab.b_hat[j];
                if w != 0.0 {
                    for (e, &kv) in error.iter_mut().zip(stage(k, j, n)) {
                        *e += w * kv;
                    }
                }
            }
            rms_error(h, error, atol, rtol, y, y_new)
        }
        Method::Dop853 => {
            run_stages(
                system,
                &dop853::A,
                &dop853::C,
                1..dop853::STEP_STAGES,
                t,
                h,
                y,
                k,
                y_stage,
                rhs_evaluations,
            );
            // y_stage <- sum_j b_j k_j (the increment per unit step).
            weighted_stage_sum(&dop853::B, k, n, y_stage);
            for i in 0..n {
                y_new[i] = y[i] + h * y_stage[i];
            }
            if first_non_finite(y_new).is_some() {
                return non_finite_cause(&k[..dop853::STEP_STAGES * n]);
            }
            let error5 = &mut *scratch;
            weighted_stage_sum(&dop853::ER, k, n, error5);
            let (k1, k9, k12) = (stage(k, 0, n), stage(k, 8, n), stage(k, 11, n));
            let mut err5 = 0.0;
            let mut err3 = 0.0;
            let mut dominant = (0, 0.0);
            for i in 0..n {
                let sk = scale(atol, rtol, i, y[i], y_new[i]);
                let e3 = y_stage[i]
                    - dop853::BHH[0] * k1[i]
                    - dop853::BHH[1] * k9[i]
                    - dop853::BHH[2] * k12[i];
                err3 += (e3 / sk) * (e3 / sk);
                let r5 = (error5[i] / sk).abs();
                err5 += r5 * r5;
                if r5 > dominant.1 {
                    dominant = (i, r5);
                }
            }
            let mut deno = err5 + 0.01 * err3;
            if deno <= 0.0 {
                deno = 1.0;
            }
            let err = h.abs() * err5 * (1.0 / (n as f64 * deno)).sqrt();
            if err.is_finite() {
                Trial::Finite(err, dominant.0)
            } else {
                Trial::NonFiniteDerivative
            }
        }
    }
}

/// A non-finite trial solution comes from a non-finite stage derivative, or
/// from finite derivatives overflowing the state.
fn non_finite_cause(stages: &[f64]) -> Trial {
    if first_non_finite(stages).is_some() {
        Trial::NonFiniteDerivative
    } else {
        Trial::NonFiniteState
    }
}

/// The derivative at the accepted point, for the methods where it is not a
/// stage ([`evaluates_fsal_after_accept`]); returns false if it is not finite.
pub(crate) fn finish_fsal<S: OdeSystem + ?Sized>(
    method: Method,
    system: &mut S,
    t_new: f64,
    y_new: &[f64],
    k: &mut [f64],
    rhs_evaluations: &mut u64,
) -> bool {
    let n = y_new.len();
    let j = fsal_stage(method);
    let fsal = &mut k[j * n..(j + 1) * n];
    system.rhs(t_new, y_new, fsal);
    *rhs_evaluations += 1;
    first_non_finite(fsal).is_none()
}

/// Builds the dense-output coefficients of an accepted step. DOP853 needs
/// three extra stages here, so callers only ask when something is to be
/// interpolated.
#[allow(clippy::too_many_arguments)]
pub(crate) fn prepare_dense<S: OdeSystem + ?Sized>(
    method: Method,
    system: &mut S,
    t: f64,
    h: f64,
    y: &[f64],
    y_new: &[f64],
    k: &mut [f64],
    y_stage: &mut [f64],
    dense: &mut [f64],
    rhs_evaluations: &mut u64,
) {
    let n = y.len();
    let fsal = fsal_stage(method);
    {
        let (r0, rest) = dense.split_at_mut(n);
        let (r1, rest) = rest.split_at_mut(n);
        let (r2, rest) = rest.split_at_mut(n);
        let r3 = &mut rest[..n];
        for i in 0..n {
            let ydiff = y_new[i] - y[i];
            let bspl = h * k[i] - ydiff;
            r0[i] = y[i];
            r1[i] = ydiff;
            r2[i] = bspl;
            r3[i] = ydiff - h * k[fsal * n + i] - bspl;
        }
    }
    match method {
        Method::Ark548 => {}
        Method::Dopri5 => {
            let r4 = &mut dense[4 * n..5 * n];
            weighted_stage_sum(&dp5::D, k, n, r4);
            r4.iter_mut().for_each(|r| *r *= h);
        }
        Method::Dop853 => {
            run_stages(
                system,
                &dop853::A,
                &dop853::C,
                13..16,
                t,
                h,
                y,
                k,
                y_stage,
                rhs_evaluations,
            );
            for (row, d) in dop853::D.iter().enumerate() {
                let r = &mut dense[(4 + row) * n..(5 + row) * n];
                weighted_stage_sum(d, k, n, r);
                r.iter_mut().for_each(|v| *v *= h);
            }
        }
    }
}

/// Evaluates the dense-output polynomial at `theta = (t - t_start) / h`.
pub(crate) fn eval_dense(method: Method, dense: &[f64], n: usize, theta: f64, out: &mut [f64]) {
    let theta1 = 1.0 - theta;
    let r = |c: usize| &dense[c * n..(c + 1) * n];
    let (r0, r1, r2, r3) = (r(0), r(1), r(2), r(3));
    let out = &mut out[..n];
    match method {
        Method::Ark548 => {
            for i in 0..n {
                out[i] = r0[i] + theta * (r1[i] + theta1 * (r2[i] + theta * r3[i]));
            }
        }
        Method::Dopri5 => {
            let r4 = r(4);
            for i in 0..n {
                out[i] =
                    r0[i] + theta * (r1[i] + theta1 * (r2[i] + theta * (r3[i] + theta1 * r4[i])));
            }
        }
        Method::Dop853 => {
            let (r4, r5, r6, r7) = (r(4), r(5), r(6), r(7));
            for i in 0..n {
                let par = r4[i] + theta * (r5[i] + theta1 * (r6[i] + theta * r7[i]));
                out[i] =
                    r0[i] + theta * (r1[i] + theta1 * (r2[i] + theta * (r3[i] + theta1 * par)));
            }
        }
    }
}

/// Index of the first non-finite entry, if any.
pub(crate) fn first_non_finite(v: &[f64]) -> Option<usize> {
    v.iter().position(|x| !x.is_finite())
}

/// Hairer's starting step guess (one extra rhs evaluation). `f0` = f(t, y).
#[allow(clippy::too_many_arguments)]
pub(crate) fn initial_step<S: OdeSystem + ?Sized>(
    system: &mut S,
    method: Method,
    t: f64,
    y: &[f64],
    f0: &[f64],
    atol: &[f64],
    rtol: &[f64],
    h_max: f64,
    y_tmp: &mut [f64],
    f_tmp: &mut [f64],
    rhs_evaluations: &mut u64,
) -> f64 {
    let n = y.len();
    let mut dnf = 0.0;
    let mut dny = 0.0;
    for i in 0..n {
        let sk = atol[i] + rtol[i] * y[i].abs();
        dnf += (f0[i] / sk) * (f0[i] / sk);
        dny += (y[i] / sk) * (y[i] / sk);
    }
    let mut h = if dnf <= 1e-10 || dny <= 1e-10 {
        1e-6
    } else {
        (dny / dnf).sqrt() * 0.01
    };
    h = h.min(h_max);
    for i in 0..n {
        y_tmp[i] = y[i] + h * f0[i];
    }
    system.rhs(t + h, y_tmp, f_tmp);
    *rhs_evaluations += 1;
    let mut der2 = 0.0;
    for i in 0..n {
        let sk = atol[i] + rtol[i] * y[i].abs();
        let d = (f_tmp[i] - f0[i]) / sk;
        der2 += d * d;
    }
    let der2 = der2.sqrt() / h;
    let der12 = der2.abs().max(dnf.sqrt());
    let h1 = if der12 <= 1e-15 || !der12.is_finite() {
        (h * 1e-3).max(1e-6)
    } else {
        (0.01 / der12).powf(1.0 / error_exponent_order(method))
    };
    (100.0 * h).min(h1).min(h_max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Damped pendulum: smooth and nonlinear, so order conditions beyond the
    /// linear ones matter. With `implicit`, the additive methods treat the
    /// velocity implicitly (its damping `c` is then the implicit part).
    struct Pendulum {
        damping: f64,
        implicit: bool,
    }
    const PENDULUM: Pendulum = Pendulum {
        damping: 0.0,
        implicit: false,
    };
    impl OdeSystem for Pendulum {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) {
            dydt[0] = y[1];
            dydt[1] = -y[0].sin() - self.damping * y[1];
        }
        fn implicit_components(&self) -> std::ops::Range<usize> {
            if self.implicit {
                1..2
            } else {
                0..0
            }
        }
        fn rhs_implicit(&mut self, _t: f64, y: &[f64], gamma_h: f64, dydt: &mut [f64]) {
            // v = K + gamma_h (-sin x - c v), solved for v.
            let v = if self.implicit {
                (y[1] - gamma_h * y[0].sin()) / (1.0 + gamma_h * self.damping)
            } else {
                y[1]
            };
            dydt[0] = v;
            dydt[1] = -y[0].sin() - self.damping * v;
        }
    }

    /// Fixed-step integration over [0, 2]: state after every step and the
    /// dense output at every step midpoint.
    fn fixed_steps(method: Method, steps: usize) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
        fixed_steps_of(PENDULUM, method, steps)
    }

    fn fixed_steps_of(
        mut sys: Pendulum,
        method: Method,
        steps: usize,
    ) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
        let n = 2;
        let mut k = vec![0.0; stage_count(method) * n];
        let mut y = [1.0, 0.0];
        let mut y_new = [0.0; 2];
        let mut y_stage = [0.0; 2];
        let mut scratch = [0.0; 2];
        let mut dense = vec![0.0; dense_coefficient_count(method) * n];
        let tol = [1.0; 2];
        let mut nfev = 0;
        let h = 2.0 / steps as f64;
        sys.rhs(0.0, &y, &mut k[..n]);
        let mut ends = Vec::new();
        let mut mids = Vec::new();
        for s in 0..steps {
            let t = s as f64 * h;
            let trial = attempt(
                method,
                &mut sys,
                t,
                h,
                &y,
                &mut k,
                &mut y_new,
                &mut y_stage,
                &mut scratch,
                &tol,
                &tol,
                &mut nfev,
            );
            assert!(matches!(trial, Trial::Finite(..)));
            if evaluates_fsal_after_accept(method) {
                assert!(finish_fsal(
                    method,
                    &mut sys,
                    t + h,
                    &y_new,
                    &mut k,
                    &mut nfev
                ));
            }
            prepare_dense(
                method,
                &mut sys,
                t,
                h,
                &y,
                &y_new,
                &mut k,
                &mut y_stage,
                &mut dense,
                &mut nfev,
            );
            let mut mid = [0.0; 2];
            eval_dense(method, &dense, n, 0.5, &mut mid);
            mids.push(mid);
            y = y_new;
            ends.push(y);
            let fsal = fsal_stage(method);
            k.copy_within(fsal * n..(fsal + 1) * n, 0);
        }
        (ends, mids)
    }

    fn max_diff(a: &[f64; 2], b: &[f64; 2]) -> f64 {
        (a[0] - b[0]).abs().max((a[1] - b[1]).abs())
    }

    fn convergence_order(method: Method, coarse: usize) -> f64 {
        let (reference, _) = fixed_steps(Method::Dop853, 2048);
        let reference = reference.last().unwrap();
        let (y1, _) = fixed_steps(method, coarse);
        let (y2, _) = fixed_steps(method, 2 * coarse);
        let e1 = max_diff(y1.last().unwrap(), reference);
        let e2 = max_diff(y2.last().unwrap(), reference);
        (e1 / e2).log2()
    }

    #[test]
    fn dopri5_is_fifth_order() {
        let order = convergence_order(Method::Dopri5, 8);
        assert!((order - 5.0).abs() < 0.3, "observed order {order}");
    }

    #[test]
    fn ark548_is_fifth_order_explicit_and_additive() {
        // Without implicit components the explicit part alone.
        let order = convergence_order(Method::Ark548, 8);
        assert!(
            (order - 5.0).abs() < 0.3,
            "explicit part: observed order {order}"
        );
        // Velocity implicit, position explicit, damping in the implicit part:
        // the additive order conditions of the pair (order 5) apply.
        let damped = |implicit| Pendulum {
            damping: 0.7,
            implicit,
        };
        let (reference, _) = fixed_steps_of(damped(false), Method::Dop853, 2048);
        let reference = reference.last().unwrap();
        let error = |steps| {
            let (y, _) = fixed_steps_of(damped(true), Method::Ark548, steps);
            max_diff(y.last().unwrap(), reference)
        };
        let order = (error(8) / error(16)).log2();
        assert!(
            (order - 5.0).abs() < 0.3,
            "additive: observed order {order}"
        );
    }

    /// Stiff implicit part: the velocity relaxes with `c = 1e8` while the
    /// step is 0.25. The explicit pairs are unstable there (`h c` far beyond
    /// their stability intervals); the L-stable implicit part follows the
    /// slow manifold `v = -sin(x)/c`, so `x' = -sin(x)/c` to first order:
    /// `tan(x/2) = tan(x0/2) exp(-t/c)`.
    #[test]
    fn ark548_implicit_part_is_l_stable() {
        let c = 1e8;
        let sys = Pendulum {
            damping: c,
            implicit: true,
        };
        let (ends, _) = fixed_steps_of(sys, Method::Ark548, 8);
        let x = ends.last().unwrap()[0];
        let exact = 2.0 * ((0.5f64).tan() * (-2.0 / c).exp()).atan();
        // Relative size of the neglected terms: O(1/c^2) on the manifold.
        assert!((x - exact).abs() < 1e-12, "x {x}, slow manifold {exact}");
        let v = ends.last().unwrap()[1];
        assert!(
            (v + x.sin() / c).abs() < 1e-15,
            "v {v}, manifold {}",
            -x.sin() / c
        );
    }

    #[test]
    fn dop853_is_eighth_order() {
        let order = convergence_order(Method::Dop853, 4);
        assert!((order - 8.0).abs() < 0.5, "observed order {order}");
    }

    /// Largest midpoint error of the dense output against a fine DOP853 run
    /// whose step ends fall on the coarse midpoints.
    fn dense_midpoint_error(method: Method, steps: usize) -> f64 {
        const REFINE: usize = 32;
        let (_, mids) = fixed_steps(method, steps);
        let (fine_ends, _) = fixed_steps(Method::Dop853, steps * 2 * REFINE);
        mids.iter()
            .enumerate()
            .map(|(idx, mid)| max_diff(mid, &fine_ends[2 * REFINE * idx + REFINE - 1]))
            .fold(0.0, f64::max)
    }

    #[test]
    fn dense_outputs_have_expected_order() {
        // Midpoint error = global error at the step start + local interpolation
        // error: O(h^5) for DP5 (4th-order interpolant), O(h^8) for DOP853.
        let o5 = (dense_midpoint_error(Method::Dopri5, 8)
            / dense_midpoint_error(Method::Dopri5, 16))
        .log2();
        assert!(o5 > 4.5, "DP5 dense order {o5}");
        let o8 = (dense_midpoint_error(Method::Dop853, 4)
            / dense_midpoint_error(Method::Dop853, 8))
        .log2();
        assert!(o8 > 7.0, "DOP853 dense order {o8}");
    }
}
