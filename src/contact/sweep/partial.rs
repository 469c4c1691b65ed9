//! Partial contact: periodic passes around the period, zones separated by
//! free regions in which the layer relaxes.

use super::{ContactSolver, Ctx};
use crate::contact::trig::eval_values;
use crate::contact::{
    ContactError, ContactSolution, ContactZone, Frame, FreeRegion, Hint, SearchFn, MAX_ZONES,
};

impl ContactSolver {
    pub(super) fn solve_partial(
        &mut self,
        sol: &mut ContactSolution,
        x_s: f64,
        ec_s: f64,
        u_s: f64,
    ) -> Result<(), ContactError> {
        let (mut ec, mut u) = (ec_s, u_s);
        let tol = self.options.periodicity_tolerance;
        let max_passes = self.options.max_passes.max(1);
        for pass in 1..=max_passes {
            let (ec_end, u_end, d1) = self.run_pass(sol, x_s, ec, u)?;
            let f = &sol.frame;
            // The start state matters only through its relaxed value at the
            // first entry (factor d1).
            let done = f.theta == 0.0
                || ((ec_end - ec).abs() * d1 <= tol * f.eps_scale
                    && (u_end - u).abs() * d1 <= tol * f.u_scale);
            if done {
                sol.summary.passes = pass;
                sol.summary.full_contact = false;
                self.set_next_start(sol, x_s, ec_end, u_end);
                return Ok(());
            }
            ec = ec_end;
            u = u_end;
        }
        Err(ContactError::NotConverged {
            what: "periodic layer state (free relaxation between zones)",
        })
    }

    /// One sweep around the period from the free point `x_s` with the guessed
    /// layer state there; returns the relaxed state arriving back at `x_s`.
    fn run_pass(
        &mut self,
        sol: &mut ContactSolution,
        x_s: f64,
        ec_s: f64,
        u_s: f64,
    ) -> Result<(f64, f64, f64), ContactError> {
        let nb = sol.frame.nb;
        self.reset_acc(nb);
        sol.topo.clear();
        let ctx = Ctx {
            f: &sol.frame,
            p: &sol.polys,
        };
        let topo = &mut sol.topo;
        let f = ctx.f;
        let l = f.length;
        let wrap = |x: f64| x.rem_euclid(l);
        let (mut xi_f, mut ec0, mut u0) = (0.0, ec_s, u_s);
        let mut first_hint = Hint::default();
        let mut first_entry = (0.0, 0.0, 0.0);
        loop {
            let sf = SearchFn::Free {
                x0: x_s,
                xi0: xi_f,
                ec0: if f.theta > 0.0 { ec0 } else { 0.0 },
            };
            let (hit, hint) = self.search(ctx, sf, xi_f, l);
            let Some((xi_e, _)) = hit else {
                let dec = ctx.decay(l - xi_f);
                let (ec_end, u_end) = (ec0 * dec, u0 * dec);
                if topo.zones.is_empty() {
                    topo.free.push(FreeRegion {
                        start_x_m: x_s,
                        end_x_m: x_s,
                        length_m: l,
                        start_compression_m: ec_end,
                        start_shear_m: u_end,
                        end_compression_m: ec_end,
                        end_shear_m: u_end,
                        hints: [hint, Hint::default()],
                    });
                } else {
                    let (xi_e1, ec_e1, u_e1) = first_entry;
                    let last = topo.zones[topo.zones.len() - 1];
                    topo.free.push(FreeRegion {
                        start_x_m: last.exit_x_m,
                        end_x_m: topo.zones[0].entry_x_m,
                        length_m: (l - xi_f) + xi_e1,
                        start_compression_m: ec0,
                        start_shear_m: u0,
                        end_compression_m: ec_e1,
                        end_shear_m: u_e1,
                        hints: [hint, first_hint],
                    });
                    self.acc.visc_free += free_loss(f, ec0, u0, ec_e1, u_e1);
                }
                let d1 = if topo.zones.is_empty() {
                    ctx.decay(l)
                } else {
                    ctx.decay(first_entry.0)
                };
                return Ok((ec_end, u_end, d1));
            };
            let dec = ctx.decay(xi_e - xi_f);
            let (ec_e, u_e) = if f.theta > 0.0 {
                (ec0 * dec, u0 * dec)
            } else {
                (0.0, 0.0)
            };
            if topo.zones.is_empty() {
                first_hint = hint;
                first_entry = (xi_e, ec_e, u_e);
            } else {
                let last = topo.zones[topo.zones.len() - 1];
                topo.free.push(FreeRegion {
                    start_x_m: last.exit_x_m,
                    end_x_m: wrap(ctx.x(x_s, xi_e)),
                    length_m: xi_e - xi_f,
                    start_compression_m: ec0,
                    start_shear_m: u0,
                    end_compression_m: ec_e,
                    end_shear_m: u_e,
                    hints: [hint, Hint::default()],
                });
                self.acc.visc_free += free_loss(f, ec0, u0, ec_e, u_e);
            }
            if topo.zones.len() >= MAX_ZONES {
                return Err(ContactError::CapacityExceeded {
                    what: "contact zones",
                    capacity: MAX_ZONES,
                });
            }
            let (hx, zhint) = self.search(ctx, SearchFn::Pressure { x0: x_s }, xi_e, l);
            let xi_x = hx.map_or(l, |h| h.0);
            let first_sub = topo.subzones.len();
            let (u_x, margin) = self.sweep_zone(ctx, topo, x_s, xi_e, xi_x, u_e, false, false)?;
            let ec_x = if f.theta > 0.0 {
                eval_values([&ctx.p.eps], f.n, f.k, ctx.x(x_s, xi_x))[0]
            } else {
                0.0
            };
            topo.zones.push(ContactZone {
                entry_x_m: wrap(ctx.x(x_s, xi_e)),
                exit_x_m: wrap(ctx.x(x_s, xi_x)),
                length_m: xi_x - xi_e,
                entry_compression_m: ec_e,
                entry_shear_m: u_e,
                exit_compression_m: ec_x,
                exit_shear_m: u_x,
                entry_stick_margin: margin,
                first_subzone: first_sub,
                subzone_count: topo.subzones.len() - first_sub,
                hint: zhint,
            });
            self.acc.contact_len += xi_x - xi_e;
            xi_f = xi_x;
            ec0 = ec_x;
            u0 = if f.theta > 0.0 { u_x } else { 0.0 };
        }
    }
}

/// Free relaxation loss between an exit state and the next entry state (per width).
fn free_loss(f: &Frame, ec0: f64, u0: f64, ec1: f64, u1: f64) -> f64 {
    f.speed * 0.5 * (f.kn * (ec0 * ec0 - ec1 * ec1) + f.kt * (u0 * u0 - u1 * u1))
}
