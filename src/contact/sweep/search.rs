//! Root searches along the sweep: the search functions with their slopes
//! and curvature bounds, the certified first-root search, and the extremum
//! hints its samples leave.

use super::{sgn, ContactSolver, Ctx};
use crate::contact::roots::{first_root, refine_bracket, Probe, SampleLog};
use crate::contact::trig::eval_polys;
use crate::contact::{Hint, SearchFn};

impl Ctx<'_> {
    /// `G`, `dG/dxi`, `d2G/dxi2` and the `|G''|` bound of a search function.
    #[inline]
    pub fn eval_search(&self, sf: &SearchFn, xi: f64) -> ([f64; 3], f64) {
        let f = self.f;
        let p = self.p;
        let (n, k, dir) = (f.n, f.k, f.dir);
        match *sf {
            SearchFn::Free { x0, xi0, ec0 } => {
                let [[v, d1, d2]] = eval_polys([&p.eps], n, k, self.x(x0, xi));
                // Beyond 40 relaxation lengths the free compression is below
                // 1e-17 of its exit value: skip the exponential.
                let t = (xi - xi0) / f.ell;
                let (e, il) = if f.theta > 0.0 && ec0 != 0.0 && t < 40.0 {
                    (ec0 * (-t).exp(), 1.0 / f.ell)
                } else {
                    (0.0, 0.0)
                };
                // The exponential is convex (ec0 >= 0): its tangent lines are
                // lower bounds, so only the trig part needs a curvature bound.
                let m2 = if e >= 0.0 {
                    f.m2_eps
                } else {
                    f.m2_eps - e * il * il
                };
                ([e - v, -e * il - dir * d1, e * il * il - d2], m2)
            }
            SearchFn::Pressure { x0 } => {
                let [[v, d1, d2]] = eval_polys([&p.pres], n, k, self.x(x0, xi));
                ([v, dir * d1, d2], f.m2_pres)
            }
            SearchFn::Stick {
                x0,
                xi_a,
                u_a,
                ia_a,
            } => {
                let [[pv, p1, p2], [t, t1, t2]] =
                    eval_polys([&p.pres, &p.stick_var], n, k, self.x(x0, xi));
                let base = f.kt * (u_a - ia_a / f.rel + f.v00 * (xi - xi_a) / f.speed);
                let tau = base + t;
                let dtau = f.kt * f.v00 / f.speed + dir * t1;
                let s = if tau != 0.0 { sgn(tau) } else { sgn(dtau) };
                (
                    [
                        f.mu_s * pv - s * tau,
                        f.mu_s * dir * p1 - s * dtau,
                        f.mu_s * p2 - s * t2,
                    ],
                    f.m2_stick,
                )
            }
            SearchFn::Slip { x0, xi_a, sigma, c } => {
                let [[v, v1, v2], [r, r1, r2]] = eval_polys([&p.v0, &p.rhat], n, k, self.x(x0, xi));
                let mu = f.mu_k;
                let t = (xi - xi_a) / f.ell;
                let (e, il) = if f.theta > 0.0 && c != 0.0 && t < 40.0 {
                    (sigma * c / f.theta * (-t).exp(), 1.0 / f.ell)
                } else {
                    (0.0, 0.0)
                };
                let m2 = if sigma > 0.0 {
                    f.m2_slip_pos
                } else {
                    f.m2_slip_neg
                };
                // A convex transient (e > 0) needs no curvature bound (see Free).
                let m2 = if e >= 0.0 { m2 } else { m2 - e * il * il };
                (
                    [
                        sigma * v - mu * r + e,
                        dir * (sigma * v1 - mu * r1) - e * il,
                        sigma * v2 - mu * r2 + e * il * il,
                    ],
                    m2,
                )
            }
            SearchFn::SlipLaw { x0, sigma } => {
                let [[v, v1, v2]] = eval_polys([&p.v0], n, k, self.x(x0, xi));
                ([sigma * v, sigma * dir * v1, sigma * v2], f.m2_v0)
            }
            SearchFn::None => ([1.0, 0.0, 0.0], 0.0),
        }
    }

    #[inline]
    pub(super) fn probe(&self, sf: &SearchFn, xi: f64) -> Probe {
        let ([g, dg, _], m2) = self.eval_search(sf, xi);
        Probe { g, dg, m2 }
    }

    /// Refined interior minimum of a hint's function (its indicator value),
    /// or the largest sample if the search saw no interior minimum.
    pub fn refine_hint(&self, h: &Hint, tol: f64) -> f64 {
        if !h.has_min {
            return h.max_sample;
        }
        let ([_, dlo, d2lo], _) = self.eval_search(&h.f, h.lo);
        let ([_, dhi, d2hi], _) = self.eval_search(&h.f, h.hi);
        if !(dlo < 0.0 && dhi > 0.0) {
            return h.min_sample;
        }
        let xi = refine_bracket(
            |t| {
                let ([_, d1, d2], _) = self.eval_search(&h.f, t);
                (d1, d2)
            },
            (h.lo, dlo, d2lo),
            (h.hi, dhi, d2hi),
            tol,
        );
        let ([g, _, _], _) = self.eval_search(&h.f, xi);
        g.min(h.min_sample)
    }
}

impl ContactSolver {
    /// First root of `sf` in `(start, end]` and the extremum hint of the search.
    pub(super) fn search(
        &mut self,
        ctx: Ctx,
        sf: SearchFn,
        start: f64,
        end: f64,
    ) -> (Option<(f64, f64)>, Hint) {
        self.log.clear();
        let probes = &self.probes;
        let first = (0.125 * self.settings.min_step).min(0.5 * (end - start));
        let hit = first_root(
            |xi| {
                probes.set(probes.get() + 1);
                ctx.probe(&sf, xi)
            },
            start,
            end,
            first,
            &self.settings,
            &mut self.log,
        );
        let hint = hint_from_log(&mut self.log, sf);
        (hit.map(|h| (h.xi.min(end), h.bad_xi)), hint)
    }
}

/// Extremum hint from a search log: the bracket of the lowest interior local
/// minimum (derivative sign change among samples with `g > 0`).
fn hint_from_log(log: &mut SampleLog, sf: SearchFn) -> Hint {
    let n = log.xi.len();
    // Insertion sort by xi (the log is nearly sorted).
    for i in 1..n {
        let mut j = i;
        while j > 0 && log.xi[j - 1] > log.xi[j] {
            log.xi.swap(j - 1, j);
            log.g.swap(j - 1, j);
            log.dg.swap(j - 1, j);
            j -= 1;
        }
    }
    let mut h = Hint {
        f: sf,
        has_min: false,
        lo: 0.0,
        hi: 0.0,
        min_sample: f64::INFINITY,
        max_sample: 0.0,
    };
    let mut prev: Option<usize> = None;
    for i in 0..n {
        if log.g[i] <= 0.0 {
            break;
        }
        h.max_sample = h.max_sample.max(log.g[i]);
        if let Some(pi) = prev {
            if log.dg[pi] < 0.0 && log.dg[i] >= 0.0 {
                let m = log.g[pi].min(log.g[i]);
                if m < h.min_sample {
                    h.min_sample = m;
                    h.has_min = true;
                    h.lo = log.xi[pi];
                    h.hi = log.xi[i];
                }
            }
        }
        prev = Some(i);
    }
    if !h.has_min {
        h.min_sample = h.max_sample;
    }
    h
}
