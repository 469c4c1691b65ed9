//! Full contact: the periodic fixed point of the layer shear, re-anchored
//! at a slip -> stick transition.

use super::{ContactSolver, Ctx};
use crate::contact::trig::eval_values;
use crate::contact::{
    ContactError, ContactSolution, ContactZone, Hint, Law, SubzoneKind, SweepStart,
};

impl ContactSolver {
    fn full_sweep(
        &mut self,
        sol: &mut ContactSolution,
        x_s: f64,
        u0: f64,
        prefer_stick: bool,
        hint: Hint,
    ) -> Result<f64, ContactError> {
        let nb = sol.frame.nb;
        self.reset_acc(nb);
        sol.topo.clear();
        let ctx = Ctx {
            f: &sol.frame,
            p: &sol.polys,
        };
        let l = ctx.f.length;
        let (u_end, _) =
            self.sweep_zone(ctx, &mut sol.topo, x_s, 0.0, l, u0, true, prefer_stick)?;
        let [ev] = eval_values([&ctx.p.eps], ctx.f.n, ctx.f.k, x_s);
        sol.topo.zones.push(ContactZone {
            entry_x_m: x_s.rem_euclid(l),
            exit_x_m: x_s.rem_euclid(l),
            length_m: l,
            entry_compression_m: ev,
            entry_shear_m: u0,
            exit_compression_m: ev,
            exit_shear_m: u_end,
            entry_stick_margin: 0.0,
            first_subzone: 0,
            subzone_count: sol.topo.subzones.len(),
            hint,
        });
        self.acc.contact_len = l;
        Ok(u_end - u0)
    }

    /// Periodic shear state for full contact: scalar root of
    /// `F(u0) = u_end(u0) - u0` (non-increasing in `u0`), secant/Illinois.
    fn fixed_point(
        &mut self,
        sol: &mut ContactSolution,
        x_s: f64,
        guess: f64,
        prefer_stick: bool,
        hint: Hint,
    ) -> Result<(f64, usize), ContactError> {
        let tol = self.options.periodicity_tolerance * sol.frame.u_scale;
        let max_it = self.options.max_passes.max(2);
        let mut ua = guess;
        let mut fa = self.full_sweep(sol, x_s, ua, prefer_stick, hint)?;
        let mut sweeps = 1;
        if fa.abs() <= tol {
            return Ok((ua, sweeps));
        }
        let mut ub = ua + fa;
        let mut fb = self.full_sweep(sol, x_s, ub, prefer_stick, hint)?;
        sweeps += 1;
        let mut bracket: Option<(f64, f64, f64, f64)> = None;
        let mut side = 0i32;
        while sweeps < max_it {
            if fb.abs() <= tol {
                return Ok((ub, sweeps));
            }
            if bracket.is_none() && (fa > 0.0) != (fb > 0.0) {
                bracket = Some((ua, fa, ub, fb));
            }
            let next = if let Some((lo, flo, hi, fhi)) = bracket {
                // Illinois step inside the bracket.
                let x = (lo * fhi - hi * flo) / (fhi - flo);
                if x.is_finite() && x != lo && x != hi {
                    x
                } else {
                    0.5 * (lo + hi)
                }
            } else if fb != fa {
                let s = ub - fb * (ub - ua) / (fb - fa);
                // Limit extrapolation.
                let maxstep = 4.0 * (ub - ua).abs().max(tol);
                ub + (s - ub).clamp(-maxstep, maxstep)
            } else {
                ub + 2.0 * fb
            };
            let fnext = self.full_sweep(sol, x_s, next, prefer_stick, hint)?;
            sweeps += 1;
            if let Some((lo, flo, hi, fhi)) = bracket {
                if (fnext > 0.0) == (flo > 0.0) {
                    let fh = if side == -1 { 0.5 * fhi } else { fhi };
                    bracket = Some((next, fnext, hi, fh));
                    side = -1;
                } else {
                    let fl = if side == 1 { 0.5 * flo } else { flo };
                    bracket = Some((lo, fl, next, fnext));
                    side = 1;
                }
                if let Some((lo, _, hi, _)) = bracket {
                    if (hi - lo).abs() <= tol {
                        if fnext.abs() > tol {
                            // Accept: the map is flat to within tolerance.
                        }
                        return Ok((next, sweeps));
                    }
                }
            }
            ua = ub;
            fa = fb;
            ub = next;
            fb = fnext;
        }
        Err(ContactError::NotConverged {
            what: "periodic shear state in full contact",
        })
    }

    pub(super) fn solve_full(
        &mut self,
        sol: &mut ContactSolution,
        x_s: f64,
        guess: Option<f64>,
        hint: Hint,
    ) -> Result<(), ContactError> {
        let f = sol.frame;
        let l = f.length;
        // Pure stick needs a zero-mean V0; then u is fixed up to a constant,
        // which we choose with zero mean (no net shear force from history).
        let [ia_s] = eval_values([&sol.polys.v0_anti], f.n, f.k, x_s);
        let mean_zero = ia_s / f.rel - f.v00 * l / (2.0 * f.speed);
        let (_, mut sweeps) =
            self.fixed_point(sol, x_s, guess.unwrap_or(mean_zero), false, hint)?;
        // Re-anchor at the first slip->stick transition (or the first
        // subzone boundary of the slip law), so that the pattern starts at a
        // transition and the start state is unambiguous.
        let anchor = {
            let subs = &sol.topo.subzones;
            let mut a = None;
            for j in 1..subs.len() {
                let ok = match f.law {
                    Law::Coulomb => {
                        subs[j].kind == SubzoneKind::Stick && subs[j - 1].kind != SubzoneKind::Stick
                    }
                    Law::Slip => true,
                    Law::Smoothed => false,
                };
                if ok {
                    a = Some((subs[j].start_offset_m, subs[j].start_shear_m));
                    break;
                }
            }
            a
        };
        let mut x_final = x_s;
        if let Some((off, u_t)) = anchor {
            x_final = (x_s + f.dir * off).rem_euclid(l);
            let (_, s2) = self.fixed_point(sol, x_final, u_t, f.law == Law::Coulomb, hint)?;
            sweeps += s2;
        }
        sol.summary.passes = sweeps;
        sol.summary.full_contact = true;
        sol.start = SweepStart {
            x: x_final,
            compression: 0.0,
            shear: sol.topo.zones[0].entry_shear_m,
            full: true,
        };
        Ok(())
    }
}
