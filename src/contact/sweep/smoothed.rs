//! The smoothed friction law: Gauss collocation along the zone, with a
//! defect-controlled panel size.

use super::{ContactSolver, Ctx};
use crate::contact::trig::{accumulate_moments2, eval_values, sin_cos};
use crate::contact::{ContactError, Hint, SmoothPanel, Subzone, SubzoneKind, Topo};
use crate::friction::{smoothed_coefficient, solve_smoothed_slip_speed};

impl ContactSolver {
    pub(super) fn smooth_zone(
        &mut self,
        ctx: Ctx,
        topo: &mut Topo,
        x0: f64,
        xi_e: f64,
        xi_x: f64,
        u_e: f64,
    ) -> Result<(f64, f64), ContactError> {
        let f = ctx.f;
        let s = self.colloc.stages();
        let kq = f.k * ((f.n + f.nb).max(2 * f.n).max(1) as f64);
        let h_quad = 2.0 * self.colloc_limit / kq;
        let tol = self.options.collocation_tolerance * f.u_scale;
        let first_panel = topo.panels.len();
        let (mut xi, mut u) = (xi_e, u_e);
        let total = xi_x - xi_e;
        let (mu0, a, alpha) = f.smooth;
        let visc_t = f.kt * f.theta;
        let [p_e, v_e] = eval_values([&ctx.p.pres, &ctx.p.v0], f.n, f.k, ctx.x(x0, xi_e));
        let (g_e, _, _) = solve_smoothed_slip_speed(
            mu0,
            a,
            alpha,
            p_e.max(0.0),
            visc_t,
            f.kt * (u_e + f.theta * v_e),
            0.0,
        );
        let mut guess = Quad {
            xi0: xi_e,
            g0: g_e,
            ..Quad::default()
        };
        // ODE right side at the panel start (exact: the previous panel's end).
        let mut slope_start = (v_e - g_e) / f.speed;
        // First step: two relaxation lengths (the stiffest case at the entry,
        // where p is small); then the defect controller.
        let mut h = h_quad.min(2.0 * f.ell);
        let h_min = 1e-9 * total.max(f.ell);
        let mut guard = 0;
        while xi < xi_x {
            guard += 1;
            if guard > 100_000 {
                return Err(ContactError::CapacityExceeded {
                    what: "collocation panels",
                    capacity: 100_000,
                });
            }
            let rem = xi_x - xi;
            h = h.min(h_quad);
            if h >= rem {
                h = rem;
            } else if rem - h < 0.25 * h {
                // Avoid a sliver: split the rest evenly.
                h = 0.5 * rem;
            }
            let Some((u1, g_end)) = self.colloc_solve(ctx, x0, xi, h, u, &guess) else {
                h *= 0.5;
                if h < h_min {
                    return Err(ContactError::NotConverged {
                        what: "collocation of the smoothed friction law",
                    });
                }
                continue;
            };
            // Defect of the collocation polynomial at the panel end: u_poly'(1)
            // against the ODE right side at u_poly(1) = u1.
            let x1 = ctx.x(x0, xi + h);
            let [p1, v1] = eval_values([&ctx.p.pres, &ctx.p.v0], f.n, f.k, x1);
            let (g1, _, _) = solve_smoothed_slip_speed(
                mu0,
                a,
                alpha,
                p1.max(0.0),
                visc_t,
                f.kt * (u1 + f.theta * v1),
                g_end,
            );
            // Defects at both panel ends (the collocation polynomial's slope
            // against the ODE); at the nodes it vanishes, so one end alone can
            // be small by accident.
            let (mut slope1, mut slope0) = (0.0, 0.0);
            for i in 0..s {
                slope1 += self.colloc.dl1[i] * self.cw.f[i];
                slope0 += self.colloc.dl0[i] * self.cw.f[i];
            }
            let slope_end = (v1 - g1) / f.speed;
            let defect = (slope1 - slope_end).abs().max((slope0 - slope_start).abs());
            let err = h * defect;
            let grow = if err > 0.0 {
                0.9 * (tol / err).powf(1.0 / (s + 1) as f64)
            } else {
                2.0
            };
            if err > tol && h > h_min {
                h *= grow.clamp(0.1, 0.7);
                continue;
            }

            self.colloc_commit(ctx, h);
            topo.panels.push(SmoothPanel {
                xi0: xi - xi_e,
                h,
                u0: u,
                values_at: topo.panel_values.len(),
            });
            topo.panel_values.extend_from_slice(&self.cw.u[..s]);
            // Quadratic predictor of g through the last two stages and the end.
            {
                let c = &self.colloc.c;
                let (xa, xb, xc) = (xi + c[s - 2] * h, xi + c[s - 1] * h, xi + h);
                let (ga, gb, gc) = (self.cw.g[s - 2], self.cw.g[s - 1], g1);
                let dab = (gb - ga) / (xb - xa);
                let dbc = (gc - gb) / (xc - xb);
                let curv = (dbc - dab) / (xc - xa);
                guess = Quad {
                    xi0: xc,
                    g0: gc,
                    slope: dbc + curv * (xc - xb),
                    curv,
                };
            }
            u = u1;
            slope_start = slope_end;
            xi = if h == rem { xi_x } else { xi + h };
            h *= grow.clamp(0.2, 2.0);
        }
        let mut sz = Subzone {
            kind: SubzoneKind::Smooth,
            start_x_m: ctx.x(x0, xi_e).rem_euclid(f.length),
            end_x_m: ctx.x(x0, xi_x).rem_euclid(f.length),
            start_offset_m: 0.0,
            length_m: total,
            start_shear_m: u_e,
            end_shear_m: u,
            aux: 0.0,
            panel_count: topo.panels.len() - first_panel,
            sigma: 0.0,
            hint: Hint::default(),
        };
        sz.aux = first_panel as f64;
        topo.subzones.push(sz);
        Ok((u, 0.0))
    }

    /// One collocation panel `[xi, xi + h]` from shear `u0`. The unknowns
    /// are the slip speeds `g_i` at the stages: the layer law gives the
    /// shear explicitly, `u_i = (p_i mu(g_i) + k_T theta g_i)/k_T - theta V0_i`,
    /// so Newton needs one `atan` per stage and iteration and no inner
    /// solve. On success, accumulates the panel's integrals, leaves the stage
    /// shears in `self.cw.u`, and returns the end shear, the shortest local
    /// relaxation length seen and the last stage's slip speed.
    fn colloc_solve(
        &mut self,
        ctx: Ctx,
        x0: f64,
        xi0: f64,
        h: f64,
        u0: f64,
        guess: &Quad,
    ) -> Option<(f64, f64)> {
        let f = ctx.f;
        let (mu0, a, alpha) = f.smooth;
        let s = self.colloc.stages();
        let cw = &mut self.cw;
        let visc_t = f.kt * f.theta;
        for i in 0..s {
            let xi = xi0 + self.colloc.c[i] * h;
            let x = ctx.x(x0, xi);
            let [pv, rn, v] = eval_values([&ctx.p.pres, &ctx.p.rate, &ctx.p.v0], f.n, f.k, x);
            cw.x[i] = x;
            cw.p[i] = pv.max(0.0);
            cw.rn[i] = rn;
            cw.v0[i] = v;
            cw.g[i] = guess.at(xi);
        }
        let tol = 1e-14 * f.u_scale.max(u0.abs());
        let hs = h / f.speed;
        let mut converged = false;
        let mut last_rmax = f64::INFINITY;
        for _ in 0..50 {
            for i in 0..s {
                let (mu, dmu) = smoothed_coefficient(mu0, a, alpha, cw.g[i]);
                cw.u[i] = (cw.p[i] * mu + visc_t * cw.g[i]) / f.kt - f.theta * cw.v0[i];
                cw.jac[i] = (cw.p[i] * dmu + visc_t) / f.kt;
                cw.f[i] = (cw.v0[i] - cw.g[i]) / f.speed;
            }
            let mut rmax: f64 = 0.0;
            for i in 0..s {
                let mut acc = 0.0;
                for j in 0..s {
                    acc += self.colloc.a[i * s + j] * cw.f[j];
                }
                cw.res[i] = -(cw.u[i] - u0 - h * acc);
                rmax = rmax.max(cw.res[i].abs());
            }
            if !rmax.is_finite() {
                return None;
            }
            self.acc.newton += 1;
            if rmax <= tol || (rmax <= 1e3 * tol && rmax >= 0.5 * last_rmax) {
                converged = true;
                break;
            }
            last_rmax = rmax;
            for i in 0..s {
                for j in 0..s {
                    cw.mat[i * s + j] =
                        hs * self.colloc.a[i * s + j] + if i == j { cw.jac[i] } else { 0.0 };
                }
            }
            if !solve_dense(&mut cw.mat, &mut cw.res, s) {
                return None;
            }
            for i in 0..s {
                cw.g[i] += cw.res[i];
            }
        }
        if !converged {
            return None;
        }
        let mut u1 = u0;
        for i in 0..s {
            u1 += h * self.colloc.b[i] * cw.f[i];
        }
        Some((u1, cw.g[s - 1]))
    }

    /// Accumulates the integrals of the panel last solved by `colloc_solve`.
    fn colloc_commit(&mut self, ctx: Ctx, h: f64) {
        let f = ctx.f;
        let s = self.colloc.stages();
        let cw = &self.cw;
        let (mut slip, mut visc) = (0.0, 0.0);
        for i in 0..s {
            let wt = h * self.colloc.b[i];
            let r = cw.v0[i] - cw.g[i];
            // tau from the layer law keeps tau V0 = tau g + tau Du/Dt exact.
            let tau = f.kt * (cw.u[i] + f.theta * r);
            let g = cw.g[i];
            let sc = sin_cos(f.k * cw.x[i]);
            accumulate_moments2(&mut self.mp, &mut self.mt, f.nb, sc, wt * cw.p[i], wt * tau);
            slip += wt * tau * g;
            visc += wt * f.theta * (f.kn * cw.rn[i] * cw.rn[i] + f.kt * r * r);
        }
        self.acc.slip += slip;
        self.acc.visc_zone += visc;
        self.acc.nodes += s;
    }
}

/// Quadratic predictor `g0 + slope (xi - xi0) + curv (xi - xi0)^2`.
#[derive(Debug, Clone, Copy, Default)]
struct Quad {
    xi0: f64,
    g0: f64,
    slope: f64,
    curv: f64,
}

impl Quad {
    #[inline]
    fn at(&self, xi: f64) -> f64 {
        let d = xi - self.xi0;
        self.g0 + d * (self.slope + d * self.curv)
    }
}

/// Solves `m x = b` in place (`b` becomes `x`), partial pivoting; one
/// division per pivot.
fn solve_dense(m: &mut [f64], b: &mut [f64], n: usize) -> bool {
    let m = &mut m[..n * n];
    let b = &mut b[..n];
    for p in 0..n {
        let mut piv = p;
        let mut best = m[p * n + p].abs();
        for r in p + 1..n {
            let v = m[r * n + p].abs();
            if v > best {
                best = v;
                piv = r;
            }
        }
        if best == 0.0 || !best.is_finite() {
            return false;
        }
        if piv != p {
            for c in 0..n {
                m.swap(p * n + c, piv * n + c);
            }
            b.swap(p, piv);
        }
        let inv = 1.0 / m[p * n + p];
        m[p * n + p] = inv;
        let (top, rest) = m.split_at_mut((p + 1) * n);
        let prow = &top[p * n..];
        for (ri, row) in rest.chunks_exact_mut(n).enumerate() {
            let fct = row[p] * inv;
            if fct != 0.0 {
                for (x, y) in row[p + 1..].iter_mut().zip(&prow[p + 1..]) {
                    *x -= fct * y;
                }
                b[p + 1 + ri] -= fct * b[p];
            }
        }
    }
    for p in (0..n).rev() {
        let row = &m[p * n..(p + 1) * n];
        let mut v = b[p];
        for c in p + 1..n {
            v -= row[c] * b[c];
        }
        // The diagonal holds the reciprocal pivot.
        b[p] = v * row[p];
    }
    true
}
