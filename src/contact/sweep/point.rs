//! Point evaluation of a stored solution: the stresses and the layer state
//! at any position.

use super::Ctx;
use crate::contact::trig::eval_values;
use crate::contact::{ContactSolution, LayerState, PointStresses, SubzoneKind};
use crate::friction::solve_smoothed_slip_speed;

/// Point evaluation of a stored solution.
pub(crate) fn stresses_at(sol: &ContactSolution, x_m: f64) -> PointStresses {
    let f = &sol.frame;
    let ctx = Ctx { f, p: &sol.polys };
    let zero = PointStresses {
        pressure_pa: 0.0,
        shear_stress_pa: 0.0,
        shear_displacement_m: 0.0,
        slip_speed_m_s: 0.0,
        compression_m: 0.0,
        state: LayerState::Free,
    };
    if !sol.valid {
        return zero;
    }
    let l = f.length;
    let x = x_m.rem_euclid(l);
    let topo = &sol.topo;
    for z in &topo.zones {
        let xi = if sol.summary.full_contact {
            (f.dir * (x - z.entry_x_m)).rem_euclid(l)
        } else {
            let d = (f.dir * (x - z.entry_x_m)).rem_euclid(l);
            if d > z.length_m {
                continue;
            }
            d
        };
        let subs = &topo.subzones[z.first_subzone..z.first_subzone + z.subzone_count];
        let sz = subs
            .iter()
            .find(|s| xi >= s.start_offset_m && xi <= s.start_offset_m + s.length_m)
            .or_else(|| subs.last())
            .copied()
            .unwrap_or_default();
        let xx = z.entry_x_m + f.dir * xi;
        let [pv, v, ia, up, rh, ev] = eval_values(
            [
                &ctx.p.pres,
                &ctx.p.v0,
                &ctx.p.v0_anti,
                &ctx.p.up,
                &ctx.p.rhat,
                &ctx.p.eps,
            ],
            f.n,
            f.k,
            xx,
        );
        let (tau, u, r) = match sz.kind {
            SubzoneKind::Stick => {
                let u = sz.start_shear_m
                    + f.v00 * (xi - sz.start_offset_m) / f.speed
                    + (ia - sz.aux) / f.rel;
                (f.kt * (u + f.theta * v), u, v)
            }
            SubzoneKind::SlipPositive | SubzoneKind::SlipNegative => {
                let sigma = sz.sigma;
                let mu = f.mu_k;
                let dec = ctx.decay(xi - sz.start_offset_m);
                let u = mu * sigma * up + sz.aux * dec;
                let r = if f.theta > 0.0 {
                    mu * sigma * rh - sz.aux / f.theta * dec
                } else {
                    mu * sigma * rh
                };
                (mu * sigma * pv, u, r)
            }
            SubzoneKind::Smooth => {
                let first = sz.aux as usize;
                let panels = &topo.panels[first..first + sz.panel_count];
                let pn = panels
                    .iter()
                    .find(|pn| xi >= pn.xi0 && xi <= pn.xi0 + pn.h)
                    .or_else(|| panels.last())
                    .copied()
                    .unwrap_or_default();
                let s = sol.colloc_c.len();
                let vals = &topo.panel_values[pn.values_at..pn.values_at + s];
                let t = if pn.h > 0.0 {
                    (xi - pn.xi0) / pn.h
                } else {
                    0.0
                };
                let u = interpolate(&sol.colloc_c, &sol.colloc_bary, pn.u0, vals, t);
                let (mu0, a, alpha) = f.smooth;
                let (g, mu, _) = solve_smoothed_slip_speed(
                    mu0,
                    a,
                    alpha,
                    pv,
                    f.kt * f.theta,
                    f.kt * (u + f.theta * v),
                    0.0,
                );
                (pv.max(0.0) * mu, u, v - g)
            }
        };
        return PointStresses {
            pressure_pa: pv,
            shear_stress_pa: tau,
            shear_displacement_m: u,
            slip_speed_m_s: v - r,
            compression_m: ev,
            state: sz.kind.into(),
        };
    }
    let [v] = eval_values([&ctx.p.v0], f.n, f.k, x);
    for r in &topo.free {
        let d = (f.dir * (x - r.start_x_m)).rem_euclid(l);
        if topo.zones.is_empty() || d <= r.length_m {
            let dec = ctx.decay(if topo.zones.is_empty() { 0.0 } else { d });
            let (ec, u) = (r.start_compression_m * dec, r.start_shear_m * dec);
            let rate = if f.theta > 0.0 { -u / f.theta } else { 0.0 };
            return PointStresses {
                compression_m: ec,
                shear_displacement_m: u,
                slip_speed_m_s: v - rate,
                ..zero
            };
        }
    }
    PointStresses {
        slip_speed_m_s: v,
        ..zero
    }
}

fn interpolate(c: &[f64], bary: &[f64], u0: f64, values: &[f64], t: f64) -> f64 {
    let mut num = 0.0;
    let mut den = 0.0;
    for i in 0..=values.len() {
        let ti = if i == 0 { 0.0 } else { c[i - 1] };
        let vi = if i == 0 { u0 } else { values[i - 1] };
        let d = t - ti;
        if d == 0.0 {
            return vi;
        }
        let w = bary[i] / d;
        num += w * vi;
        den += w;
    }
    num / den
}
