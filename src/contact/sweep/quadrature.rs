//! Integrals over the stick and slip subzones: Gauss-Legendre panels sized
//! for the harmonics, moments in closed form where the fields carry fewer
//! harmonics than the basis, and the slip transients in closed form.

use super::{ContactSolver, Ctx};
use crate::contact::trig::{accumulate_moments1, accumulate_moments2, eval_values_sc, sin_cos};
use crate::contact::Frame;

impl Ctx<'_> {
    /// `int_0^lam T(x_a + dir t) exp(-t/ell) dt` in closed form.
    pub(super) fn exp_moment(&self, poly: &[f64], x_a: f64, lam: f64) -> f64 {
        let f = self.f;
        let ell = f.ell;
        let q = lam / ell;
        let mut sum = poly[0] * (-ell * (-q).exp_m1());
        if f.n == 0 {
            return sum;
        }
        let decay = (-q).exp();
        let em1 = (-q).exp_m1();
        let (sx1, cx1) = sin_cos(f.k * x_a);
        let (sh1, ch1) = sin_cos(0.5 * f.k * lam);
        let (mut cx, mut sx) = (cx1, sx1);
        let (mut ch, mut sh) = (ch1, sh1);
        for j in 1..=f.n {
            let kappa = j as f64 * f.k;
            let omega = f.dir * kappa;
            // expm1(z lam), z = -1/ell + i omega, with cos(y) - 1 = -2 sin^2(y/2).
            let cy = 1.0 - 2.0 * sh * sh;
            let sy = f.dir * 2.0 * sh * ch;
            let nr = em1 * cy - 2.0 * sh * sh;
            let ni = decay * sy;
            let (zr, zi) = (-1.0 / ell, omega);
            let den = zr * zr + zi * zi;
            let jr = (nr * zr + ni * zi) / den;
            let ji = (ni * zr - nr * zi) / den;
            let (a, b) = (poly[2 * j - 1], poly[2 * j]);
            let big_a = a * cx + b * sx;
            let big_b = a * sx - b * cx;
            sum += big_a * jr - big_b * ji;
            let cn = cx * cx1 - sx * sx1;
            sx = sx * cx1 + cx * sx1;
            cx = cn;
            let hn = ch * ch1 - sh * sh1;
            sh = sh * ch1 + ch * sh1;
            ch = hn;
        }
        sum
    }
}

impl ContactSolver {
    /// Number of panels and Gauss nodes per panel for a subzone of length `len`.
    /// Moments in closed form when the fields carry fewer harmonics than the
    /// basis (then the scalar integrals need far fewer Gauss nodes than the
    /// moments would); otherwise at the Gauss nodes.
    fn closed_moments(f: &Frame) -> bool {
        f.n < f.nb
    }

    /// Gauss rule for a subzone: products of two field polynomials (harmonic
    /// `2n`), and field times basis (`n + nb`) when the moments use it too.
    pub(super) fn panel_plan(&self, f: &Frame, len: f64) -> (usize, usize) {
        let harm = if Self::closed_moments(f) {
            2 * f.n
        } else {
            (2 * f.n).max(f.n + f.nb)
        };
        let kq = f.k * (harm.max(1) as f64);
        let omega = 0.5 * kq * len;
        let nmax = self.gauss.len() - 1;
        let wmax = self.gauss_limit[nmax];
        let m = ((omega / wmax).ceil() as usize).max(1);
        let w = omega / m as f64;
        let n = (2..=nmax)
            .find(|&n| self.gauss_limit[n] >= w)
            .unwrap_or(nmax);
        (m, n)
    }

    pub(super) fn integrate_stick(
        &mut self,
        ctx: Ctx,
        x0: f64,
        xi_a: f64,
        xi_b: f64,
        u_a: f64,
        ia_a: f64,
    ) {
        let len = xi_b - xi_a;
        if len <= 0.0 {
            return;
        }
        let f = ctx.f;
        let p = ctx.p;
        // Moments in closed form: p and the stick stress
        // tau = c0 + c1 (x - xm) + k_T (Ia/U + theta V0)(x).
        let closed = Self::closed_moments(f);
        if closed {
            let h = 0.5 * len;
            let xm = ctx.x(x0, xi_a + h);
            self.tables.fill(f.k, &self.inv_kj, xm, h, f.n + f.nb, true);
            self.tables
                .add_moments(&p.pres, f.n, f.nb, 1.0, &mut self.mp);
            let c1 = f.kt * f.v00 / f.rel;
            let c0 = f.kt * (u_a - ia_a / f.rel) + c1 * f.dir * h;
            self.tables.add_affine_moments(c0, c1, f.nb, &mut self.mt);
            self.tables
                .add_moments(&p.stick_var, f.n, f.nb, 1.0, &mut self.mt);
        }
        // Scalar integral (viscous loss) by Gauss-Legendre; with closed-form
        // moments and an elastic layer there is nothing left to integrate.
        if closed && f.theta == 0.0 {
            return;
        }
        let (m, n) = self.panel_plan(f, len);
        let hp = len / m as f64;
        let (nodes, weights) = &self.gauss[n];
        let mut visc = 0.0;
        let base0 = u_a - ia_a / f.rel;
        for panel in 0..m {
            let xs = xi_a + panel as f64 * hp;
            for (t, w) in nodes.iter().zip(weights.iter()) {
                let xi = xs + t * hp;
                let wt = w * hp;
                let sc = sin_cos(f.k * ctx.x(x0, xi));
                if closed {
                    let [rn, v] = eval_values_sc([&p.rate, &p.v0], f.n, sc);
                    visc += wt * f.theta * (f.kn * rn * rn + f.kt * v * v);
                } else {
                    let [pv, rn, v, ia] =
                        eval_values_sc([&p.pres, &p.rate, &p.v0, &p.v0_anti], f.n, sc);
                    let u = base0 + f.v00 * (xi - xi_a) / f.speed + ia / f.rel;
                    let tau = f.kt * (u + f.theta * v);
                    accumulate_moments2(&mut self.mp, &mut self.mt, f.nb, sc, wt * pv, wt * tau);
                    visc += wt * f.theta * (f.kn * rn * rn + f.kt * v * v);
                }
            }
        }
        self.acc.visc_zone += visc;
        self.acc.nodes += m * n;
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn integrate_slip(
        &mut self,
        ctx: Ctx,
        x0: f64,
        xi_a: f64,
        xi_b: f64,
        sigma: f64,
        mu: f64,
        c: f64,
    ) {
        let len = xi_b - xi_a;
        if len <= 0.0 {
            return;
        }
        let f = ctx.f;
        let p = ctx.p;
        // Moments of p in closed form; tau = mu sigma p.
        let closed = Self::closed_moments(f);
        let nbl = 2 * f.nb + 1;
        self.tmp[..nbl].iter_mut().for_each(|v| *v = 0.0);
        if closed {
            let h = 0.5 * len;
            let xm = ctx.x(x0, xi_a + h);
            self.tables
                .fill(f.k, &self.inv_kj, xm, h, f.n + f.nb, false);
            self.tables
                .add_moments(&p.pres, f.n, f.nb, 1.0, &mut self.tmp);
        }
        let (m, n) = self.panel_plan(f, len);
        let hp = len / m as f64;
        let (nodes, weights) = &self.gauss[n];
        let (mut slip, mut visc) = (0.0, 0.0);
        for panel in 0..m {
            let xs = xi_a + panel as f64 * hp;
            for (t, w) in nodes.iter().zip(weights.iter()) {
                let wt = w * hp;
                let sc = sin_cos(f.k * ctx.x(x0, xs + t * hp));
                let [pv, rn, v, rh] = eval_values_sc([&p.pres, &p.rate, &p.v0, &p.rhat], f.n, sc);
                if !closed {
                    accumulate_moments1(&mut self.tmp, f.nb, sc, wt * pv);
                }
                slip += wt * mu * pv * (sigma * v - mu * rh);
                visc += wt * f.theta * (f.kn * rn * rn + f.kt * mu * mu * rh * rh);
            }
        }
        for i in 0..nbl {
            self.mp[i] += self.tmp[i];
            self.mt[i] += mu * sigma * self.tmp[i];
        }
        if f.theta > 0.0 && c != 0.0 {
            // Transient `c exp(-t/ell)` of the shear, in closed form.
            let x_a = ctx.x(x0, xi_a);
            let ip = ctx.exp_moment(&p.pres, x_a, len);
            let ir = ctx.exp_moment(&p.rhat, x_a, len);
            let iee = -0.5 * f.ell * (-2.0 * len / f.ell).exp_m1();
            slip += mu * sigma * c / f.theta * ip;
            visc += -2.0 * f.kt * mu * sigma * c * ir + f.kt * c * c / f.theta * iee;
        }
        self.acc.slip += slip;
        self.acc.visc_zone += visc;
        self.acc.nodes += m * n;
    }
}
