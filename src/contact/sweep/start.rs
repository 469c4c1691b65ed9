//! Where the periodic sweep starts: a free point (warm from the last
//! evaluation, or the first point of lost pressure) or, in full contact, the
//! warm start's point; and the warm start left for the next evaluation.

use super::{ContactSolver, Ctx};
use crate::contact::trig::eval_values;
use crate::contact::{ContactSolution, FreeRegion, Hint, SearchFn, SweepStart};

pub(super) enum Start {
    Free { x: f64, ec: f64, u: f64 },
    Full { x: f64, u: Option<f64>, hint: Hint },
}

impl ContactSolver {
    pub(super) fn choose_start(&mut self, sol: &mut ContactSolution, warm: bool) -> Start {
        let ctx = Ctx {
            f: &sol.frame,
            p: &sol.polys,
        };
        let l = ctx.f.length;
        let x0 = if warm { sol.start.x } else { 0.0 };
        if warm && !sol.start.full {
            let [pv] = eval_values([&ctx.p.pres], ctx.f.n, ctx.f.k, x0);
            if pv < 0.0 {
                let [ev] = eval_values([&ctx.p.eps], ctx.f.n, ctx.f.k, x0);
                let ec = if ctx.f.theta > 0.0 {
                    sol.start.compression.max(ev).max(0.0)
                } else {
                    0.0
                };
                return Start::Free {
                    x: x0,
                    ec,
                    u: if ctx.f.theta > 0.0 {
                        sol.start.shear
                    } else {
                        0.0
                    },
                };
            }
        }
        let [pv0] = eval_values([&ctx.p.pres], ctx.f.n, ctx.f.k, x0);
        let (hit, hint) = if pv0 > 0.0 {
            self.search(ctx, SearchFn::Pressure { x0 }, 0.0, l)
        } else {
            (Some((0.0, 0.0)), Hint::default())
        };
        match hit {
            Some((_, bad)) => {
                let x = ctx.x(x0, bad).rem_euclid(l);
                let [ev] = eval_values([&ctx.p.eps], ctx.f.n, ctx.f.k, x);
                Start::Free {
                    x,
                    ec: if ctx.f.theta > 0.0 { ev.max(0.0) } else { 0.0 },
                    u: 0.0,
                }
            }
            None => Start::Full {
                x: x0,
                u: if warm && sol.start.full {
                    Some(sol.start.shear)
                } else {
                    None
                },
                hint,
            },
        }
    }

    /// Warm start for the next evaluation: the middle of the longest free
    /// region (far from any zone birth), with the relaxed layer state there.
    pub(super) fn set_next_start(&self, sol: &mut ContactSolution, x_s: f64, ec_s: f64, u_s: f64) {
        let f = &sol.frame;
        let mut best: Option<&FreeRegion> = None;
        for r in &sol.topo.free {
            if best.is_none_or(|b| r.length_m > b.length_m) {
                best = Some(r);
            }
        }
        sol.start = match best {
            Some(r) if !sol.topo.zones.is_empty() => {
                let half = 0.5 * r.length_m;
                let dec = if f.theta > 0.0 {
                    (-half / f.ell).exp()
                } else {
                    0.0
                };
                SweepStart {
                    x: (r.start_x_m + f.dir * half).rem_euclid(f.length),
                    compression: r.start_compression_m * dec,
                    shear: r.start_shear_m * dec,
                    full: false,
                }
            }
            _ => SweepStart {
                x: x_s,
                compression: ec_s,
                shear: u_s,
                full: false,
            },
        };
    }
}
