//! Preparation of one evaluation: the inputs checked, the frame, the field
//! polynomials on the common basis, and the bounds the searches use.

use super::ContactSolver;
use crate::contact::roots::SearchSettings;
use crate::contact::trig::{antiderivative, derivative, derivative_bound, effective_degree};
use crate::contact::{
    ContactError, ContactInputs, ContactParameters, ContactSolution, Frame, Law, Polys,
};
use crate::friction::FrictionLaw;

/// The checked sizes of one evaluation's inputs.
struct InputShape {
    /// Harmonics of the stator and rotor fields, and the larger of the two.
    ns: usize,
    nr: usize,
    nmax: usize,
    /// Period `L` (m).
    length_m: f64,
    /// `c_dot - v_w` (m/s), nonzero.
    relative_speed_m_s: f64,
}

impl ContactSolver {
    /// Frame, polynomials and bounds of `inp`, written into `sol`.
    pub(super) fn prepare(
        &mut self,
        inp: &ContactInputs,
        sol: &mut ContactSolution,
    ) -> Result<(), ContactError> {
        let shape = self.check_inputs(inp)?;
        let mut f = frame(&self.params, inp, &shape);
        let ne = pad_inputs(&mut self.pad, inp, shape.ns, shape.nr);
        let p = &mut sol.polys;
        clear_polys(p, 2 * shape.nmax + 1, 2 * ne + 1);
        layer_polys(p, &mut self.pad, &f, inp.precompression_m, ne);
        surface_speed_polys(p, &mut self.pad, &f, ne);
        stick_shear_poly(p, &mut f, ne);
        slip_polys(p, &f, ne);
        search_bounds(&mut f, p, ne);
        field_scales(&mut f, p, &self.params.friction);
        sol.frame = f;
        self.set_period(&f);
        Ok(())
    }

    /// Capacity, dimensions, periods, finiteness and a nonzero transport
    /// speed, in that order (the first failure is the error).
    fn check_inputs(&self, inp: &ContactInputs) -> Result<InputShape, ContactError> {
        let ns = inp.stator_basis.harmonics;
        let nr = inp.rotor_basis.harmonics;
        let nmax = ns.max(nr);
        if nmax > self.capacity {
            return Err(ContactError::TooManyHarmonics {
                harmonics: nmax,
                capacity: self.capacity,
            });
        }
        let dims = [
            ("stator_q_m", inp.stator_q_m.len(), 2 * ns + 1),
            ("stator_qdot_m_s", inp.stator_qdot_m_s.len(), 2 * ns + 1),
            ("rotor_q_m", inp.rotor_q_m.len(), 2 * nr + 1),
            ("rotor_qdot_m_s", inp.rotor_qdot_m_s.len(), 2 * nr + 1),
        ];
        for (what, got, expected) in dims {
            if got != expected {
                return Err(ContactError::DimensionMismatch {
                    what,
                    expected,
                    got,
                });
            }
        }
        let (ls, lr) = (inp.stator_basis.length_m, inp.rotor_basis.length_m);
        if ls.is_nan() || ls <= 0.0 || (ls - lr).abs() > 1e-12 * ls {
            return Err(ContactError::LengthMismatch {
                stator_m: ls,
                rotor_m: lr,
            });
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (what, ok) in [
            ("stator_q_m", finite(inp.stator_q_m)),
            ("stator_qdot_m_s", finite(inp.stator_qdot_m_s)),
            ("rotor_q_m", finite(inp.rotor_q_m)),
            ("rotor_qdot_m_s", finite(inp.rotor_qdot_m_s)),
            ("rotor_speed_m_s", inp.rotor_speed_m_s.is_finite()),
            ("wave_speed_m_s", inp.wave_speed_m_s.is_finite()),
            ("precompression_m", inp.precompression_m.is_finite()),
        ] {
            if !ok {
                return Err(ContactError::NonFinite { what });
            }
        }
        let rel = inp.rotor_speed_m_s - inp.wave_speed_m_s;
        let scale = inp.rotor_speed_m_s.abs().max(inp.wave_speed_m_s.abs());
        if rel == 0.0 || rel.abs() <= 1e-12 * scale {
            return Err(ContactError::NoRelativeTransport {
                relative_speed_m_s: rel,
            });
        }
        Ok(InputShape {
            ns,
            nr,
            nmax,
            length_m: ls,
            relative_speed_m_s: rel,
        })
    }

    /// The `1 / (m k)` table (only when the period changed) and the search
    /// steps, which scale with the shortest wavelength present.
    fn set_period(&mut self, f: &Frame) {
        let ls = f.length;
        if self.inv_kj_length != ls {
            for (m, v) in self.inv_kj.iter_mut().enumerate().skip(1) {
                *v = 1.0 / (m as f64 * f.k);
            }
            self.inv_kj_length = ls;
        }
        let lam = ls / (f.n.max(1) as f64);
        self.settings = SearchSettings {
            min_step: self.options.min_search_step_fraction * lam,
            max_step: 0.5 * lam,
            tangency_length: 10.0 * self.options.root_tolerance * ls,
            root_tol: self.options.root_tolerance * ls,
        };
    }
}

/// The frame of the parameters and the inputs; the degree, `V0`'s mean and
/// the bounds are filled in by the later stages.
fn frame(pr: &ContactParameters, inp: &ContactInputs, shape: &InputShape) -> Frame {
    let (ls, rel) = (shape.length_m, shape.relative_speed_m_s);
    let k = 2.0 * std::f64::consts::PI / ls;
    let theta = pr.relaxation_time_s;
    let speed = rel.abs();
    let (mu_s, mu_k, law, smooth) = match pr.friction {
        FrictionLaw::Coulomb {
            mu_static,
            mu_kinetic,
        } => (mu_static, mu_kinetic, Law::Coulomb, (0.0, 0.0, 0.0)),
        FrictionLaw::Slip { mu } => (mu, mu, Law::Slip, (0.0, 0.0, 0.0)),
        FrictionLaw::Smoothed { mu0, a, alpha } => (mu0, mu0, Law::Smoothed, (mu0, a, alpha)),
    };
    Frame {
        length: ls,
        k,
        dir: rel.signum(),
        speed,
        rel,
        theta,
        ell: theta * speed,
        kn: pr.normal_stiffness_n_m3,
        kt: pr.shear_stiffness_n_m3,
        width: pr.strip_width_m,
        a_off: pr.stator_surface_offset_m,
        b_off: pr.rotor_face_offset_m,
        mu_s,
        mu_k,
        law,
        n: 0,
        nb: shape.nmax,
        ns: shape.ns,
        nr: shape.nr,
        v00: 0.0,
        c_dot: inp.rotor_speed_m_s,
        smooth,
        ..Frame::default()
    }
}

/// Zero-padded copies of the inputs on the common basis (`q_s`, `qdot_s`,
/// `q_r`, `qdot_r`; the fifth buffer is scratch); returns the highest
/// harmonic present, `ne`: only harmonics up to it are processed.
fn pad_inputs(pad: &mut [Vec<f64>; 5], inp: &ContactInputs, ns: usize, nr: usize) -> usize {
    let [qs, qsd, qr, qrd, _] = pad;
    let ne = effective_degree(inp.stator_q_m, ns)
        .max(effective_degree(inp.stator_qdot_m_s, ns))
        .max(effective_degree(inp.rotor_q_m, nr))
        .max(effective_degree(inp.rotor_qdot_m_s, nr));
    let le = 2 * ne + 1;
    for (dst, src) in [
        (&mut *qs, inp.stator_q_m),
        (&mut *qsd, inp.stator_qdot_m_s),
        (&mut *qr, inp.rotor_q_m),
        (&mut *qrd, inp.rotor_qdot_m_s),
    ] {
        let m = le.min(src.len());
        dst[..m].copy_from_slice(&src[..m]);
        dst[m..le].iter_mut().for_each(|v| *v = 0.0);
    }
    ne
}

/// Every polynomial sized for the basis (`len`), zero from `le` on.
fn clear_polys(p: &mut Polys, len: usize, le: usize) {
    for v in [
        &mut p.eps,
        &mut p.rate,
        &mut p.pres,
        &mut p.v0,
        &mut p.v0_anti,
        &mut p.stick_var,
        &mut p.up,
        &mut p.rhat,
        &mut p.wdiff_d1,
        &mut p.wr_d2,
        &mut p.scratch,
    ] {
        v.resize(len, 0.0);
        v[le..].iter_mut().for_each(|x| *x = 0.0);
    }
}

/// The layer's compression `eps`, its rate `R_N` and the pressure.
fn layer_polys(
    p: &mut Polys,
    pad: &mut [Vec<f64>; 5],
    f: &Frame,
    precompression_m: f64,
    ne: usize,
) {
    let [qs, qsd, qr, qrd, d] = pad;
    let le = 2 * ne + 1;
    for i in 0..le {
        p.eps[i] = qs[i] - qr[i];
    }
    p.eps[0] += precompression_m;
    // R_N = qdot_s + c D q_s - qdot_r - c D q_r = qdot_s - qdot_r + c D(eps).
    derivative(&p.eps[..le], &mut d[..le], ne, f.k);
    for i in 0..le {
        p.rate[i] = qsd[i] - qrd[i] + f.c_dot * d[i];
        p.pres[i] = f.kn * (p.eps[i] + f.theta * p.rate[i]);
    }
}

/// The surface speed without the layer's shear rate, `V0`, with the slope
/// difference `w_r' - w_s'` and the rotor's curvature `w_r''` that the rigid
/// force needs.
fn surface_speed_polys(p: &mut Polys, pad: &mut [Vec<f64>; 5], f: &Frame, ne: usize) {
    let [qs, qsd, qr, qrd, d] = pad;
    let le = 2 * ne + 1;
    let (k, c_dot) = (f.k, f.c_dot);
    // V0 = -a D qdot_s - c_dot - b (D qdot_r + c_dot D^2 q_r).
    derivative(&qsd[..le], &mut d[..le], ne, k);
    for (v, dv) in p.v0[..le].iter_mut().zip(d.iter()) {
        *v = -f.a_off * dv;
    }
    derivative(&qrd[..le], &mut d[..le], ne, k);
    for (v, dv) in p.v0[..le].iter_mut().zip(d.iter()) {
        *v -= f.b_off * dv;
    }
    derivative(&qr[..le], &mut p.wdiff_d1[..le], ne, k);
    derivative(&p.wdiff_d1[..le], &mut p.wr_d2[..le], ne, k);
    for i in 0..le {
        p.v0[i] -= f.b_off * c_dot * p.wr_d2[i];
    }
    p.v0[0] -= c_dot;
    derivative(&qs[..le], &mut d[..le], ne, k);
    for (w, dv) in p.wdiff_d1[..le].iter_mut().zip(d.iter()) {
        *w -= dv;
    }
}

/// `V0`'s mean, its antiderivative and the varying part of the stick shear
/// stress, `k_T (Ia/U + theta V0)`.
fn stick_shear_poly(p: &mut Polys, f: &mut Frame, ne: usize) {
    let le = 2 * ne + 1;
    let inv_rel = 1.0 / f.rel;
    f.v00 = p.v0[0];
    antiderivative(&p.v0[..le], &mut p.v0_anti[..le], ne, f.k);
    for i in 0..le {
        p.stick_var[i] = f.kt * (p.v0_anti[i] * inv_rel + f.theta * p.v0[i]);
    }
}

/// The particular slip shear for `mu sigma = 1` and its rate `rhat`.
fn slip_polys(p: &mut Polys, f: &Frame, ne: usize) {
    let le = 2 * ne + 1;
    let (k, theta, rel) = (f.k, f.theta, f.rel);
    let inv_rel = 1.0 / rel;
    let inv_kt = 1.0 / f.kt;
    // Particular slip solution (mu sigma = 1): u' + beta u = beta p / k_T.
    if theta > 0.0 {
        let beta = inv_rel / theta;
        p.up[0] = p.pres[0] * inv_kt;
        for j in 1..=ne {
            let kappa = j as f64 * k;
            let fc = beta * p.pres[2 * j - 1] * inv_kt;
            let fs = beta * p.pres[2 * j] * inv_kt;
            let inv_det = 1.0 / (beta * beta + kappa * kappa);
            p.up[2 * j - 1] = (beta * fc - kappa * fs) * inv_det;
            p.up[2 * j] = (kappa * fc + beta * fs) * inv_det;
        }
    } else {
        for i in 0..le {
            p.up[i] = p.pres[i] * inv_kt;
        }
    }
    derivative(&p.up[..le], &mut p.rhat[..le], ne, k);
    for v in p.rhat[..le].iter_mut() {
        *v *= rel;
    }
}

/// The fields' degree and the curvature bounds `|G''|` of the search
/// functions.
fn search_bounds(f: &mut Frame, p: &mut Polys, ne: usize) {
    f.n = effective_degree(&p.eps, ne)
        .max(effective_degree(&p.rate, ne))
        .max(effective_degree(&p.v0, ne));
    let (n, k) = (f.n, f.k);
    f.m2_eps = derivative_bound(&p.eps, n, k, 2);
    f.m2_pres = derivative_bound(&p.pres, n, k, 2);
    f.m2_v0 = derivative_bound(&p.v0, n, k, 2);
    let bound_combo = |p: &mut Polys, a: f64, b: f64, which: u8| {
        for i in 0..2 * n + 1 {
            let (x, y) = match which {
                0 => (p.pres[i], p.stick_var[i]),
                _ => (p.v0[i], p.rhat[i]),
            };
            p.scratch[i] = a * x + b * y;
        }
        derivative_bound(&p.scratch, n, k, 2)
    };
    let (mu_s, mu_k) = (f.mu_s, f.mu_k);
    f.m2_stick = bound_combo(p, mu_s, -1.0, 0).max(bound_combo(p, mu_s, 1.0, 0));
    f.m2_slip_pos = bound_combo(p, 1.0, -mu_k, 1);
    f.m2_slip_neg = bound_combo(p, -1.0, -mu_k, 1);
}

/// The scales of the pressure, the compression and the shear, against
/// which the tolerances are relative.
fn field_scales(f: &mut Frame, p: &Polys, friction: &FrictionLaw) {
    let (n, k) = (f.n, f.k);
    f.p_scale = derivative_bound(&p.pres, n, k, 0).max(f64::MIN_POSITIVE);
    f.eps_scale = derivative_bound(&p.eps, n, k, 0).max(f64::MIN_POSITIVE);
    let v0_scale = derivative_bound(&p.v0, n, k, 0);
    let mu_max = friction.max_coefficient(v0_scale);
    f.u_scale = (mu_max * f.p_scale / f.kt + f.theta * v0_scale).max(f64::MIN_POSITIVE);
}
