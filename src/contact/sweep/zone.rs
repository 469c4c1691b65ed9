//! One contact zone: its stick and slip subzones (Coulomb and pure-slip
//! laws; the smoothed law is in `smoothed`).

use super::{sgn, ContactSolver, Ctx};
use crate::contact::trig::{derivative_bound, eval_polys, eval_values};
use crate::contact::{
    ContactError, Hint, Law, SearchFn, Subzone, SubzoneKind, Topo, MAX_SUBZONES_PER_ZONE,
};

impl ContactSolver {
    /// Sweeps one zone `[xi_e, xi_x]` (sweep coordinates from `x0`) with the
    /// entering shear `u_e`; appends subzones, accumulates integrals, and
    /// returns the leaving shear and the Coulomb entry stick margin.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn sweep_zone(
        &mut self,
        ctx: Ctx,
        topo: &mut Topo,
        x0: f64,
        xi_e: f64,
        xi_x: f64,
        u_e: f64,
        full: bool,
        prefer_stick: bool,
    ) -> Result<(f64, f64), ContactError> {
        match ctx.f.law {
            Law::Coulomb => self.coulomb_zone(ctx, topo, x0, xi_e, xi_x, u_e, full, prefer_stick),
            Law::Slip => self.slip_law_zone(ctx, topo, x0, xi_e, xi_x, u_e),
            Law::Smoothed => self.smooth_zone(ctx, topo, x0, xi_e, xi_x, u_e),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn coulomb_zone(
        &mut self,
        ctx: Ctx,
        topo: &mut Topo,
        x0: f64,
        xi_e: f64,
        xi_x: f64,
        u_e: f64,
        full: bool,
        prefer_stick: bool,
    ) -> Result<(f64, f64), ContactError> {
        let f = ctx.f;
        let x_e = ctx.x(x0, xi_e);
        let [[pv, p1, _], [v, _, _]] = eval_polys([&ctx.p.pres, &ctx.p.v0], f.n, f.k, x_e);
        // Entry: stick if the stick stress stays inside the friction cone.
        // The elastic layer enters with p = tau = 0: compare their rates.
        let (margin, mut sigma) = if f.theta > 0.0 || full {
            let tau = f.kt * (u_e + f.theta * v);
            (
                f.mu_s * pv - tau.abs(),
                if tau != 0.0 { sgn(tau) } else { sgn(v) },
            )
        } else {
            let dtau = f.kt * v / f.speed;
            let dp = f.dir * p1;
            (f.mu_s * dp - dtau.abs(), sgn(v))
        };
        let mut stick = margin > 0.0 || (prefer_stick && margin > -1e-9 * f.mu_s * f.p_scale);
        let first = topo.subzones.len();
        let (mut xi_a, mut u_a) = (xi_e, u_e);
        let tangency = self.settings.tangency_length;
        let mut merge = false;
        loop {
            if topo.subzones.len() - first >= MAX_SUBZONES_PER_ZONE {
                return Err(ContactError::CapacityExceeded {
                    what: "subzones in a zone",
                    capacity: MAX_SUBZONES_PER_ZONE,
                });
            }
            let x_a = ctx.x(x0, xi_a);
            if stick {
                let [ia_a] = eval_values([&ctx.p.v0_anti], f.n, f.k, x_a);
                let sf = SearchFn::Stick {
                    x0,
                    xi_a,
                    u_a,
                    ia_a,
                };
                let (hit, hint) = self.search(ctx, sf, xi_a, xi_x);
                let xi_b = hit.map_or(xi_x, |h| h.0);
                let x_b = ctx.x(x0, xi_b);
                let [ia_b, st_b, p_b] = eval_values(
                    [&ctx.p.v0_anti, &ctx.p.stick_var, &ctx.p.pres],
                    f.n,
                    f.k,
                    x_b,
                );
                let u_b = u_a + f.v00 * (xi_b - xi_a) / f.speed + (ia_b - ia_a) / f.rel;
                if hit.is_some()
                    && xi_b < xi_x
                    && xi_b - xi_a <= tangency
                    && topo.subzones.len() > first
                    && !merge
                {
                    // Stick undone at once: the slip function only touched zero
                    // (a tangency). Continue the slip subzone.
                    xi_a = xi_b;
                    u_a = u_b;
                    stick = false;
                    merge = true;
                    continue;
                }
                self.integrate_stick(ctx, x0, xi_a, xi_b, u_a, ia_a);
                push_or_merge(
                    topo,
                    merge,
                    ctx,
                    x0,
                    xi_e,
                    xi_a,
                    xi_b,
                    SubzoneKind::Stick,
                    u_a,
                    u_b,
                    ia_a,
                    hint,
                );
                merge = false;
                self.acc.stick_len += xi_b - xi_a;
                if hit.is_none() || xi_b >= xi_x {
                    return Ok((u_b, margin));
                }
                let tau_b = f.kt * (u_b - ia_b / f.rel) + st_b;
                sigma = sgn(tau_b);
                let mut u_next = u_b;
                if f.theta == 0.0 && f.mu_s > f.mu_k {
                    // Elastic layer: the shear drops instantly to the kinetic
                    // value; the released energy is a slip loss.
                    u_next = f.mu_k * sigma * p_b / f.kt;
                    self.acc.slip += f.speed * 0.5 * f.kt * (u_b * u_b - u_next * u_next);
                }
                xi_a = xi_b;
                u_a = u_next;
                stick = false;
            } else {
                let [up_a] = eval_values([&ctx.p.up], f.n, f.k, x_a);
                let c = if f.theta > 0.0 {
                    u_a - f.mu_k * sigma * up_a
                } else {
                    0.0
                };
                let sf = SearchFn::Slip { x0, xi_a, sigma, c };
                let (hit, hint) = self.search(ctx, sf, xi_a, xi_x);
                let xi_b = hit.map_or(xi_x, |h| h.0);
                let [up_b] = eval_values([&ctx.p.up], f.n, f.k, ctx.x(x0, xi_b));
                let u_b = f.mu_k * sigma * up_b + c * ctx.decay(xi_b - xi_a);
                if hit.is_some()
                    && xi_b < xi_x
                    && xi_b - xi_a <= tangency
                    && topo.subzones.len() > first
                    && !merge
                {
                    // Slip undone at once (tangency of the stick margin): continue sticking.
                    xi_a = xi_b;
                    u_a = u_b;
                    stick = true;
                    merge = true;
                    continue;
                }
                self.integrate_slip(ctx, x0, xi_a, xi_b, sigma, f.mu_k, c);
                let kind = SubzoneKind::slip(sigma);
                push_or_merge(
                    topo, merge, ctx, x0, xi_e, xi_a, xi_b, kind, u_a, u_b, c, hint,
                );
                merge = false;
                if hit.is_none() || xi_b >= xi_x {
                    return Ok((u_b, margin));
                }
                xi_a = xi_b;
                u_a = u_b;
                stick = true;
            }
        }
    }

    fn slip_law_zone(
        &mut self,
        ctx: Ctx,
        topo: &mut Topo,
        x0: f64,
        xi_e: f64,
        xi_x: f64,
        u_e: f64,
    ) -> Result<(f64, f64), ContactError> {
        let f = ctx.f;
        let [[v, v1, _]] = eval_polys([&ctx.p.v0], f.n, f.k, ctx.x(x0, xi_e));
        let mut sigma = if v != 0.0 { sgn(v) } else { sgn(f.dir * v1) };
        if derivative_bound(&ctx.p.v0, f.n, f.k, 0) == 0.0 {
            // No relative surface motion at all: no friction direction, tau = 0.
            let c = if f.theta > 0.0 { u_e } else { 0.0 };
            self.integrate_slip(ctx, x0, xi_e, xi_x, 0.0, f.mu_k, c);
            let u_b = c * ctx.decay(xi_x - xi_e);
            // No birth indicator exists here (any V0 changes the pattern; the
            // signature comparison catches it): report the largest finite value.
            let hint = Hint {
                max_sample: f64::MAX,
                min_sample: f64::MAX,
                ..Hint::default()
            };
            push_sub(
                topo,
                ctx,
                x0,
                xi_e,
                xi_e,
                xi_x,
                SubzoneKind::SlipPositive,
                u_e,
                u_b,
                c,
                hint,
            );
            if let Some(last) = topo.subzones.last_mut() {
                last.sigma = 0.0;
            }
            return Ok((u_b, 0.0));
        }
        let first = topo.subzones.len();
        let (mut xi_a, mut u_a) = (xi_e, u_e);
        let tangency = self.settings.tangency_length;
        let mut merge = false;
        loop {
            if topo.subzones.len() - first >= MAX_SUBZONES_PER_ZONE {
                return Err(ContactError::CapacityExceeded {
                    what: "subzones in a zone",
                    capacity: MAX_SUBZONES_PER_ZONE,
                });
            }
            let [up_a] = eval_values([&ctx.p.up], f.n, f.k, ctx.x(x0, xi_a));
            let c = if f.theta > 0.0 {
                u_a - f.mu_k * sigma * up_a
            } else {
                0.0
            };
            let (hit, hint) = self.search(ctx, SearchFn::SlipLaw { x0, sigma }, xi_a, xi_x);
            let xi_b = hit.map_or(xi_x, |h| h.0);
            let [up_b] = eval_values([&ctx.p.up], f.n, f.k, ctx.x(x0, xi_b));
            let u_b = f.mu_k * sigma * up_b + c * ctx.decay(xi_b - xi_a);
            if hit.is_some()
                && xi_b < xi_x
                && xi_b - xi_a <= tangency
                && topo.subzones.len() > first
                && !merge
            {
                // V0 only touched zero: continue the previous subzone.
                xi_a = xi_b;
                u_a = u_b;
                sigma = -sigma;
                merge = true;
                continue;
            }
            self.integrate_slip(ctx, x0, xi_a, xi_b, sigma, f.mu_k, c);
            let kind = SubzoneKind::slip(sigma);
            push_or_merge(
                topo, merge, ctx, x0, xi_e, xi_a, xi_b, kind, u_a, u_b, c, hint,
            );
            merge = false;
            if hit.is_none() || xi_b >= xi_x {
                return Ok((u_b, 0.0));
            }
            xi_a = xi_b;
            u_a = u_b;
            sigma = -sigma;
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn push_sub(
    topo: &mut Topo,
    ctx: Ctx,
    x0: f64,
    xi_e: f64,
    xi_a: f64,
    xi_b: f64,
    kind: SubzoneKind,
    u_a: f64,
    u_b: f64,
    aux: f64,
    hint: Hint,
) {
    let l = ctx.f.length;
    topo.subzones.push(Subzone {
        kind,
        start_x_m: ctx.x(x0, xi_a).rem_euclid(l),
        end_x_m: ctx.x(x0, xi_b).rem_euclid(l),
        start_offset_m: xi_a - xi_e,
        length_m: xi_b - xi_a,
        start_shear_m: u_a,
        end_shear_m: u_b,
        aux,
        panel_count: 0,
        sigma: match kind {
            SubzoneKind::SlipPositive => 1.0,
            SubzoneKind::SlipNegative => -1.0,
            _ => 0.0,
        },
        hint,
    });
}

/// Pushes a subzone, or (after a skipped tangency sliver) extends the
/// previous one of the same kind, whose closed form continues unchanged.
#[allow(clippy::too_many_arguments)]
fn push_or_merge(
    topo: &mut Topo,
    merge: bool,
    ctx: Ctx,
    x0: f64,
    xi_e: f64,
    xi_a: f64,
    xi_b: f64,
    kind: SubzoneKind,
    u_a: f64,
    u_b: f64,
    aux: f64,
    hint: Hint,
) {
    if merge {
        if let Some(last) = topo.subzones.last_mut() {
            if last.kind == kind {
                last.length_m = (xi_b - xi_e) - last.start_offset_m;
                last.end_x_m = ctx.x(x0, xi_b).rem_euclid(ctx.f.length);
                last.end_shear_m = u_b;
                if hint.has_min && (!last.hint.has_min || hint.min_sample < last.hint.min_sample) {
                    last.hint = Hint {
                        max_sample: hint.max_sample.max(last.hint.max_sample),
                        ..hint
                    };
                } else {
                    last.hint.max_sample = last.hint.max_sample.max(hint.max_sample);
                }
                return;
            }
        }
    }
    push_sub(topo, ctx, x0, xi_e, xi_a, xi_b, kind, u_a, u_b, aux, hint);
}
