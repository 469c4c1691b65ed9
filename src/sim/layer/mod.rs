//! The contact layer in time, tracked at material points of the rotor.
//!
//! Normal direction: memoryless Kelvin-Voigt. A rotor point at lab position
//! `x` is in contact where the compression `eps = delta0 + w_s - w_r > 0` and
//! the pressure `p = k_N (eps + theta R_N) > 0`, `R_N` the compression's
//! material rate. Zone edges are roots of these trigonometric polynomials,
//! found by bracketing on a grid and Brent refinement; the normal resultants
//! are integrated over the exact zones in closed form (the zones' Gram matrix
//! of the basis rows), so they are continuous in time as the edges move.
//!
//! Tangential direction: each material point `i` (spacing `Delta`) carries its
//! shear `u_i`. Its friction sees the pressure averaged over its cell,
//! `p_i = (1/Delta) integral over cell and zones of p` (exact, from the
//! antiderivative), which is continuous in time as zone edges sweep over the
//! cell; so every point's stress, and the resultants, are continuous. With
//! `simulation.layer_pressure = "point"` a point sees the pressure at its
//! own centre instead: it meets a zone's entry jump at its own crossing,
//! which removes the cell average's first-order error; with the laws that
//! have no point modes of their own, each point then carries a contact mode
//! and its entry is a located event, so no step straddles the jump. The
//! tangential resultants use the points as quadrature nodes, which makes the
//! power identity exact in the discrete model:
//! `sum Q q_dot + F_c c_dot = -(normal and tangential contact powers)`.

use crate::model::basis::FourierBasis;
use crate::model::quadrature;
use crate::scenario::LayerPressure;
use crate::sim::profile::{Lap, RhsProfile, RhsStage};

/// Width of the linear ramp that replaces `sign(V0)` in the transient `slip`
/// law (m/s); rotor and surface speeds are of order 0.1-1 m/s.
pub const SLIP_SIGN_WIDTH_M_S: f64 = 1e-4;

/// Friction law of the transient layer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TransientFriction {
    /// Coulomb with equal static and kinetic coefficient: `tau = clamp(tau_stick, -mu p, mu p)`
    /// (continuous in the state; stick where the clamp is inactive).
    Coulomb { mu: f64 },
    /// `(2/pi)(mu0 + a v^2) atan(alpha v)` of the slip speed `v`.
    Smoothed { mu0: f64, a: f64, alpha: f64 },
    /// `mu sign(V0)`, V0 the surfaces' relative speed without the layer's shear rate.
    Slip { mu: f64 },
    /// Coulomb with a static coefficient above the kinetic one: each point
    /// carries its mode (stick, or slip in a direction) in the state, and its
    /// switches are located events (see [`LayerModel::evaluate_with_modes`]).
    CoulombSwitched { mu_static: f64, mu_kinetic: f64 },
}

/// Point mode values of [`TransientFriction::CoulombSwitched`] as stored in the state.
pub const MODE_STICK: f64 = 0.0;

/// Contact modes of the points with point pressures and a law without
/// modes of its own ([`LayerModel::carries_contact_modes`]): a free point
/// ignores the pressure until its located entry sets it in contact.
pub const CONTACT_FREE: f64 = 0.0;
pub const CONTACT_IN: f64 = 1.0;

/// Immutable description of the layer.
#[derive(Debug, Clone)]
pub struct LayerModel {
    pub width_m: f64,
    pub normal_stiffness_n_m3: f64,
    pub shear_stiffness_n_m3: f64,
    pub relaxation_time_s: f64,
    /// Stator surface above the stator neutral axis.
    pub stator_offset_m: f64,
    /// Layer face below the rotor neutral axis.
    pub rotor_offset_m: f64,
    /// Static precompression `p0 / k_N`.
    pub precompression_m: f64,
    pub length_m: f64,
    pub points: usize,
    pub friction: TransientFriction,
    /// Grid cells for bracketing zone edges: `3N` (at least 32), a third of
    /// the highest harmonic's period each. Any grid is exact (the certified
    /// cell search halves where the curvature bounds allow a crossing); this
    /// one costs a quarter less per search than `6N` (measured by
    /// instruction count on the dragging benchmark, `2N` a further 8 %).
    pub grid: usize,
    /// Basis with the larger of the stator's and rotor's harmonic counts: the
    /// layout is shared, so the smaller basis' coefficients are a prefix.
    pub basis: FourierBasis,
    gauss: (Vec<f64>, Vec<f64>),
    /// Rows `[cos(kx), sin(kx), cos(2kx), ...]` (the layout of `q[1..]`) at
    /// the grid points, so a field value is `q0 + q[1..] . row`.
    grid_rows: TrigRows,
    /// The same at the material points' cell centres, in rotor coordinates.
    point_rows: TrigRows,
    /// The rotor lifted off (`model.free_stator`): no zone is ever found,
    /// so every point is free and the layer carries no force.
    pub lifted: bool,
    /// The pressure a point's friction sees: its cell's hat average, or
    /// the value at the point (`simulation.layer_pressure`).
    pub pressure_sampling: LayerPressure,
}

/// Value rows of the basis (without the constant) at a fixed set of
/// points: every field a stage reads at a table point is a coefficient
/// vector against this row (derivatives and antiderivatives folded into
/// the coefficients once per evaluation).
#[derive(Debug, Clone, Default)]
struct TrigRows {
    width: usize,
    value: Vec<f64>,
}

impl TrigRows {
    fn new(basis: &FourierBasis, xs: impl Iterator<Item = f64>) -> Self {
        let k = basis.wave_number();
        let width = 2 * basis.harmonics;
        let mut t = TrigRows {
            width,
            ..Default::default()
        };
        for x in xs {
            for j in 1..=basis.harmonics {
                let (sn, cs) = (j as f64 * k * x).sin_cos();
                t.value.extend([cs, sn]);
            }
        }
        t
    }

    #[inline]
    fn row(v: &[f64], width: usize, i: usize) -> &[f64] {
        &v[i * width..(i + 1) * width]
    }
}

/// `(a . row, b . row)` with the constants `a[0]`, `b[0]` added: two
/// fields at a table point, in one pass over the row (two lanes each).
#[inline]
fn row_pair(a: &[f64], b: &[f64], row: &[f64]) -> (f64, f64) {
    let n = a.len().saturating_sub(1).min(row.len());
    let (a0, b0) = (a[0], b[0]);
    let (a, b, row) = (&a[1..1 + n], &b[1..1 + n], &row[..n]);
    let (mut sa, mut sb) = ([0.0; 2], [0.0; 2]);
    for ((x, y), r) in a
        .chunks_exact(2)
        .zip(b.chunks_exact(2))
        .zip(row.chunks_exact(2))
    {
        for l in 0..2 {
            sa[l] += x[l] * r[l];
            sb[l] += y[l] * r[l];
        }
    }
    let (mut sa, mut sb) = (sa[0] + sa[1], sb[0] + sb[1]);
    for m in 2 * (n / 2)..n {
        sa += a[m] * row[m];
        sb += b[m] * row[m];
    }
    (a0 + sa, b0 + sb)
}

/// `q[1..] . row` over the common length (`q` may be shorter than the row).
#[inline(always)]
fn dot_tail(q: &[f64], row: &[f64]) -> f64 {
    let n = q.len().saturating_sub(1).min(row.len());
    dot4(&q[1..1 + n], &row[..n])
}

/// `a . b` in four lanes (element `4c + l` on lane `l`), then the tail:
/// chunks without bounds checks, in the order of the indexed loop.
#[inline(always)]
fn dot4(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ac, bc) = (a.chunks_exact(4), b.chunks_exact(4));
    let (at, bt) = (ac.remainder(), bc.remainder());
    for (x, y) in ac.zip(bc) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut sum = acc[0] + acc[1] + acc[2] + acc[3];
    for (x, y) in at.iter().zip(bt) {
        sum += x * y;
    }
    sum
}

/// `out = G v` for the row-major `dim x dim` matrix `G`, four lanes per row.
#[inline]
fn gram_times(g: &[f64], dim: usize, v: &[f64], out: &mut [f64]) {
    for (o, row) in out.iter_mut().zip(g.chunks_exact(dim)) {
        *o = dot4(row, v);
    }
}

/// Rotates coefficients so that the field at `X + c` reads as the field at `X`.
#[inline]
fn rotate(q: &[f64], rot: &[(f64, f64)], out: &mut [f64]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    if q.is_empty() {
        return;
    }
    out[0] = q[0];
    let n = (q.len() - 1) / 2;
    for j in 1..=n {
        let (c, s) = rot[j - 1];
        let (a, b) = (q[2 * j - 1], q[2 * j]);
        out[2 * j - 1] = a * c + b * s;
        out[2 * j] = b * c - a * s;
    }
}

/// Kind of a zone edge: which function vanishes there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeKind {
    /// The compression vanishes (the gap closes or opens).
    Compression,
    /// The pressure vanishes with positive compression (viscous exit).
    Pressure,
}

/// One contact zone `[start, end]` in lab coordinates, `end` may exceed `L`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zone {
    pub start_m: f64,
    pub end_m: f64,
    pub start_kind: EdgeKind,
    pub end_kind: EdgeKind,
}

/// Fields of one evaluation (deviation coordinates).
#[derive(Debug, Clone, Copy)]
pub struct Fields<'a> {
    pub stator_q: &'a [f64],
    pub stator_v: &'a [f64],
    pub rotor_q: &'a [f64],
    pub rotor_v: &'a [f64],
    pub rotor_position_m: f64,
    pub rotor_speed_m_s: f64,
}

/// The layer points' part of an evaluation's state: shear (or its explicit
/// part at an implicit stage), switched-law modes, and the stage's `gamma h`.
#[derive(Debug, Clone, Copy)]
struct PointInputs<'a> {
    shear: &'a [f64],
    modes: &'a [f64],
    gamma_h: f64,
}

/// Results and buffers of one evaluation, preallocated and reused.
#[derive(Debug, Clone)]
pub struct LayerWorkspace {
    pub zones: Vec<Zone>,
    pub full_contact: bool,
    /// Generalized contact forces on the stator and rotor coordinates (N).
    pub stator_force: Vec<f64>,
    pub rotor_force: Vec<f64>,
    /// Tangential force on the rotor's rigid motion (N, x-convention).
    pub rigid_force_n: f64,
    pub normal_resultant_n: f64,
    pub tangential_resultant_n: f64,
    pub slip_power_w: f64,
    pub normal_viscous_power_w: f64,
    pub shear_viscous_power_w: f64,
    /// Power into the normal layer's elastic part over the zones,
    /// `integral s k_N eps R_N` (W): bounded, unlike the exit-edge flux (see
    /// [`LayerModel::normal_stored_energy`]).
    pub normal_elastic_power_w: f64,
    /// With `split_forces` (set for samples, off in the right-hand side):
    /// the normal part of the generalized forces (elastic + viscous
    /// pressure) and its viscous part; the tangential part is the rest.
    pub split_forces: bool,
    pub stator_force_normal: Vec<f64>,
    pub stator_force_viscous: Vec<f64>,
    pub rotor_force_normal: Vec<f64>,
    pub rotor_force_viscous: Vec<f64>,
    /// Cell-averaged pressure, stress and shear rate of every point.
    pub point_pressure_pa: Vec<f64>,
    pub point_stress_pa: Vec<f64>,
    pub point_rate_m_s: Vec<f64>,
    pub point_slip_m_s: Vec<f64>,
    /// Stick stress `k_T (u + theta V0)` of every point (switched Coulomb only).
    pub point_stick_stress_pa: Vec<f64>,
    /// Per point: 0 free, 1 stick, 2 slip (Coulomb) or contact (other laws).
    pub point_state: Vec<u8>,
    pub contact_points: usize,
    pub stick_points: usize,
    /// Wall time of the rhs stages (off unless enabled).
    pub profile: RhsProfile,
    /// `k_N eps` and `p` on the grid; crossings found by the cell search.
    grid_e: Vec<f64>,
    grid_p: Vec<f64>,
    crossings: Vec<(f64, bool)>,
    /// `q_s - q_r` and `v_s - v_r` on the larger basis.
    diff_q: Vec<f64>,
    diff_v: Vec<f64>,
    /// `(cos, sin)(j k c)` and fields rotated by the rotor position.
    rot: Vec<(f64, f64)>,
    rot_vs: Vec<f64>,
    rot_vr: Vec<f64>,
    rot_qr: Vec<f64>,
    /// Per-harmonic sums of point weights against the point table.
    acc_stator: Vec<(f64, f64)>,
    rot_dq: Vec<f64>,
    rot_dv: Vec<f64>,
    /// The pressure's antiderivatives in rotor coordinates: their mean
    /// slope and harmonic coefficients (`moment_coefficients`).
    mom_p0: f64,
    /// A point's surface speed `V0 + c_dot` against the value row.
    surface_v: Vec<f64>,
    mom1: Vec<f64>,
    mom2: Vec<f64>,
    /// `s integral p row` over the zones (normal stage).
    pressure_sum: Vec<f64>,
    /// The zones' integrals of `cos(m k x)` and `sin(m k x)`, `m = 0..=2N`.
    zone_cos: Vec<f64>,
    zone_sin: Vec<f64>,
    /// The zones' Gram matrix of the basis rows (row-major, `dim x dim`).
    gram: Vec<f64>,
    /// Coefficients of `eps`, of the normal rate `R_N` and of `p`, and the
    /// Gram matrix times the last two.
    coef_eps: Vec<f64>,
    coef_rate: Vec<f64>,
    coef_p: Vec<f64>,
    /// `coef_p` and `coef_eps` rotated to rotor coordinates (point values only).
    rot_p: Vec<f64>,
    rot_eps: Vec<f64>,
    /// `k_N eps` and `p` at every point's centre, whether a zone covers it
    /// or not ([`LayerModel::point_normal_values`]): the contact modes' event
    /// functions.
    pub point_compression_pa: Vec<f64>,
    pub point_field_pressure_pa: Vec<f64>,
    gram_p: Vec<f64>,
    gram_rate: Vec<f64>,
}

impl LayerModel {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        width_m: f64,
        normal_stiffness_n_m3: f64,
        shear_stiffness_n_m3: f64,
        relaxation_time_s: f64,
        stator_offset_m: f64,
        rotor_offset_m: f64,
        precompression_m: f64,
        length_m: f64,
        points: usize,
        friction: TransientFriction,
        max_harmonic: usize,
    ) -> Self {
        Self {
            width_m,
            normal_stiffness_n_m3,
            shear_stiffness_n_m3,
            relaxation_time_s,
            stator_offset_m,
            rotor_offset_m,
            precompression_m,
            length_m,
            points,
            friction,
            grid: (3 * max_harmonic).max(32),
            basis: FourierBasis::new(length_m, max_harmonic),
            gauss: quadrature::gauss_legendre(16),
            grid_rows: TrigRows::default(),
            point_rows: TrigRows::default(),
            lifted: false,
            pressure_sampling: LayerPressure::Cell,
        }
        .with_tables()
    }

    fn with_tables(mut self) -> Self {
        let h = self.length_m / self.grid as f64;
        self.grid_rows = TrigRows::new(&self.basis, (0..=self.grid).map(|g| g as f64 * h));
        let d = self.length_m / self.points as f64;
        self.point_rows =
            TrigRows::new(&self.basis, (0..self.points).map(|i| (i as f64 + 0.5) * d));
        self
    }

    pub fn workspace(&self, stator_dim: usize, rotor_dim: usize) -> LayerWorkspace {
        LayerWorkspace {
            zones: Vec::with_capacity(64),
            full_contact: false,
            stator_force: vec![0.0; stator_dim],
            rotor_force: vec![0.0; rotor_dim],
            rigid_force_n: 0.0,
            normal_resultant_n: 0.0,
            tangential_resultant_n: 0.0,
            slip_power_w: 0.0,
            normal_viscous_power_w: 0.0,
            normal_elastic_power_w: 0.0,
            shear_viscous_power_w: 0.0,
            split_forces: false,
            stator_force_normal: vec![0.0; stator_dim],
            stator_force_viscous: vec![0.0; stator_dim],
            rotor_force_normal: vec![0.0; rotor_dim],
            rotor_force_viscous: vec![0.0; rotor_dim],
            point_pressure_pa: vec![0.0; self.points],
            point_stress_pa: vec![0.0; self.points],
            point_rate_m_s: vec![0.0; self.points],
            point_slip_m_s: vec![0.0; self.points],
            point_stick_stress_pa: vec![0.0; self.points],
            point_state: vec![0; self.points],
            contact_points: 0,
            stick_points: 0,
            profile: RhsProfile::default(),
            grid_e: vec![0.0; self.grid + 1],
            grid_p: vec![0.0; self.grid + 1],
            crossings: Vec::with_capacity(256),
            diff_q: vec![0.0; self.basis.dim()],
            diff_v: vec![0.0; self.basis.dim()],
            rot: vec![(1.0, 0.0); self.basis.harmonics],
            rot_vs: vec![0.0; self.basis.dim()],
            rot_vr: vec![0.0; self.basis.dim()],
            rot_qr: vec![0.0; self.basis.dim()],
            acc_stator: vec![(0.0, 0.0); self.basis.harmonics],
            rot_dq: vec![0.0; self.basis.dim()],
            rot_dv: vec![0.0; self.basis.dim()],
            mom_p0: 0.0,
            surface_v: vec![0.0; self.basis.dim()],
            mom1: vec![0.0; self.basis.dim()],
            mom2: vec![0.0; self.basis.dim()],
            pressure_sum: vec![0.0; self.basis.dim()],
            zone_cos: vec![0.0; 2 * self.basis.harmonics + 1],
            zone_sin: vec![0.0; 2 * self.basis.harmonics + 1],
            gram: vec![0.0; self.basis.dim() * self.basis.dim()],
            coef_eps: vec![0.0; self.basis.dim()],
            coef_rate: vec![0.0; self.basis.dim()],
            coef_p: vec![0.0; self.basis.dim()],
            rot_p: vec![0.0; self.basis.dim()],
            rot_eps: vec![0.0; self.basis.dim()],
            point_compression_pa: vec![0.0; self.points],
            point_field_pressure_pa: vec![0.0; self.points],
            gram_p: vec![0.0; self.basis.dim()],
            gram_rate: vec![0.0; self.basis.dim()],
        }
    }

    /// Spacing of the material points.
    pub fn spacing_m(&self) -> f64 {
        self.length_m / self.points as f64
    }

    /// Lab position of material point `i` (cell centre), wrapped to [0, L).
    pub fn point_position(&self, i: usize, rotor_position_m: f64) -> f64 {
        ((i as f64 + 0.5) * self.spacing_m() + rotor_position_m).rem_euclid(self.length_m)
    }

    /// Fills the difference coefficients `q_s - q_r`, `v_s - v_r`.
    pub fn prepare(&self, f: &Fields, ws: &mut LayerWorkspace) {
        ws.diff_q.iter_mut().for_each(|v| *v = 0.0);
        ws.diff_v.iter_mut().for_each(|v| *v = 0.0);
        for (d, q) in ws.diff_q.iter_mut().zip(f.stator_q) {
            *d += q;
        }
        for (d, q) in ws.diff_q.iter_mut().zip(f.rotor_q) {
            *d -= q;
        }
        for (d, v) in ws.diff_v.iter_mut().zip(f.stator_v) {
            *d += v;
        }
        for (d, v) in ws.diff_v.iter_mut().zip(f.rotor_v) {
            *d -= v;
        }
        self.normal_coefficients(f.rotor_speed_m_s, ws);
    }

    /// The coefficients of `eps`, of the normal rate `R_N = (v_s - v_r) +
    /// c_dot eps'` and of `p = k_N (eps + theta R_N)` from the differences:
    /// every normal field the stages read is one of these against a basis row.
    fn normal_coefficients(&self, cd: f64, ws: &mut LayerWorkspace) {
        let (kn, theta) = (self.normal_stiffness_n_m3, self.relaxation_time_s);
        let k = self.basis.wave_number();
        ws.coef_eps.copy_from_slice(&ws.diff_q);
        ws.coef_eps[0] += self.precompression_m;
        ws.coef_rate[0] = ws.diff_v[0];
        for j in 1..=self.basis.harmonics {
            let kj = j as f64 * k;
            let (a, b) = (ws.diff_q[2 * j - 1], ws.diff_q[2 * j]);
            ws.coef_rate[2 * j - 1] = ws.diff_v[2 * j - 1] + cd * kj * b;
            ws.coef_rate[2 * j] = ws.diff_v[2 * j] - cd * kj * a;
        }
        for ((p, e), r) in ws.coef_p.iter_mut().zip(&ws.coef_eps).zip(&ws.coef_rate) {
            *p = kn * (e + theta * r);
        }
    }

    /// Compression, its rate and the pressure at `x` (after `prepare`).
    #[inline]
    pub fn normal_at(&self, ws: &LayerWorkspace, cd: f64, x: f64) -> NormalPoint {
        let (d, dv) = self.basis.eval_pair(&ws.diff_q, &ws.diff_v, x);
        let eps = self.precompression_m + d[0];
        let rate = dv[0] + cd * d[1];
        let p = self.normal_stiffness_n_m3 * (eps + self.relaxation_time_s * rate);
        NormalPoint {
            eps,
            rate,
            pressure: p,
            eps_d1: d[1],
            eps_d2: d[2],
            diff_v: dv[0],
            diff_v_d1: dv[1],
        }
    }

    /// Zone indicator `min(k_N eps, p)`.
    #[inline]
    fn indicator(&self, ws: &LayerWorkspace, x: f64) -> f64 {
        let (e, p) = self.normal_pair(ws, x);
        e.min(p)
    }

    /// Bounds on `|(k_N eps)''|` and `|p''|` over the ring (Pa/m^2), from
    /// their coefficients: `|f''| <= sum (jk)^2 |c_j|`.
    fn curvature_bounds(&self, ws: &LayerWorkspace) -> (f64, f64) {
        let k = self.basis.wave_number();
        let (mut me, mut mp) = (0.0, 0.0);
        for j in 1..=self.basis.harmonics {
            let kj2 = (j as f64 * k).powi(2);
            let (e, p) = (
                &ws.coef_eps[2 * j - 1..=2 * j],
                &ws.coef_p[2 * j - 1..=2 * j],
            );
            me += kj2 * (e[0] * e[0] + e[1] * e[1]).sqrt();
            mp += kj2 * (p[0] * p[0] + p[1] * p[1]).sqrt();
        }
        (self.normal_stiffness_n_m3 * me, mp)
    }

    /// `(k_N eps, p)` at `x` from their coefficients by the recurrence
    /// (the zone search's Brent spends half its stage evaluating this).
    #[inline]
    fn normal_pair(&self, ws: &LayerWorkspace, x: f64) -> (f64, f64) {
        let (e, p) = self.basis.eval_two(&ws.coef_eps, &ws.coef_p, x);
        (self.normal_stiffness_n_m3 * e, p)
    }

    /// Certified search of the cell `[a, b]` for crossings of the indicator
    /// `min(k_N eps, p)`: a sign change is refined by Brent; without one, the
    /// curvature bounds say whether the indicator can cross inside (a narrow
    /// zone or a narrow gap), and if so the cell is halved.
    #[allow(clippy::too_many_arguments)]
    fn scan_cell(
        &self,
        ws: &LayerWorkspace,
        (a, ea, pa): (f64, f64, f64),
        (b, eb, pb): (f64, f64, f64),
        bounds: (f64, f64),
        depth: u32,
        budget: &mut u32,
        refine: bool,
        out: &mut Vec<(f64, bool)>,
    ) {
        let (fa, fb) = (ea.min(pa), eb.min(pb));
        if (fa > 0.0) != (fb > 0.0) {
            let x = if refine {
                self.brent(ws, a, b, fa, fb)
            } else {
                a
            };
            out.push((x, fb > 0.0));
            return;
        }
        let w2 = 0.125 * (b - a) * (b - a);
        let possible = if fa > 0.0 {
            // In contact at both ends: can it dip to <= 0 inside?
            (ea.min(eb) - bounds.0 * w2).min(pa.min(pb) - bounds.1 * w2) <= 0.0
        } else {
            // Out at both ends: can it rise above 0 inside?
            (ea.max(eb) + bounds.0 * w2).min(pa.max(pb) + bounds.1 * w2) > 0.0
        };
        // Near a tangency the halving goes deep along one path; the budget
        // only stops a pathological (non-finite) state from exploring a tree.
        if possible && *budget == 0 {
            eprintln!("DEBUG budget exhausted at depth {depth} cell [{a}, {b}]");
        }
        if !possible || depth >= 48 || *budget == 0 || b - a <= 1e-13 * self.length_m {
            return;
        }
        *budget -= 1;
        let m = 0.5 * (a + b);
        let (em, pm) = self.normal_pair(ws, m);
        self.scan_cell(
            ws,
            (a, ea, pa),
            (m, em, pm),
            bounds,
            depth + 1,
            budget,
            refine,
            out,
        );
        self.scan_cell(
            ws,
            (m, em, pm),
            (b, eb, pb),
            bounds,
            depth + 1,
            budget,
            refine,
            out,
        );
    }

    /// The indicator's crossings over the ring into `ws.crossings` (lab
    /// position, entering), in order: the grid brackets sign changes, and the
    /// certified cell search finds the narrow zones and gaps between grid
    /// points. With `refine` each crossing is Brent's root; without, the left
    /// end of its bracket (the same crossings, for counting). Returns whether
    /// `x = 0` lies inside a zone.
    fn crossings(&self, f: &Fields, ws: &mut LayerWorkspace, refine: bool) -> bool {
        self.prepare(f, ws);
        ws.crossings.clear();
        let g = self.grid;
        let h = self.length_m / g as f64;
        let t = &self.grid_rows;
        let kn = self.normal_stiffness_n_m3;
        for k in 0..=g {
            let (e, p) = row_pair(
                &ws.coef_eps,
                &ws.coef_p,
                TrigRows::row(&t.value, t.width, k),
            );
            ws.grid_e[k] = kn * e;
            ws.grid_p[k] = p;
        }
        let bounds = self.curvature_bounds(ws);
        let mut crossings = std::mem::take(&mut ws.crossings);
        let mut budget = 128 * g as u32;
        for k in 0..g {
            let lo = (k as f64 * h, ws.grid_e[k], ws.grid_p[k]);
            let hi = ((k + 1) as f64 * h, ws.grid_e[k + 1], ws.grid_p[k + 1]);
            self.scan_cell(ws, lo, hi, bounds, 0, &mut budget, refine, &mut crossings);
        }
        ws.crossings = crossings;
        ws.grid_e[0].min(ws.grid_p[0]) > 0.0
    }

    /// The zone count and full contact that [`LayerModel::find_zones`] finds,
    /// from the same crossings without refining them (the topology signature).
    pub fn zone_topology(&self, f: &Fields, ws: &mut LayerWorkspace) -> (usize, bool) {
        if self.lifted {
            return (0, false);
        }
        let inside_at_zero = self.crossings(f, ws, false);
        let (mut zones, mut open, mut first_end) = (0, false, false);
        for &(_, entering) in &ws.crossings {
            if entering {
                open = true;
            } else if open {
                open = false;
                zones += 1;
            } else {
                first_end = true;
            }
        }
        match (open, first_end) {
            (true, true) => (zones + 1, false),
            (false, false) if inside_at_zero => (1, true),
            _ => (zones, false),
        }
    }

    /// Finds the contact zones (exact edges) into `ws.zones` from the
    /// refined crossings.
    pub fn find_zones(&self, f: &Fields, ws: &mut LayerWorkspace) {
        ws.zones.clear();
        ws.full_contact = false;
        if self.lifted {
            self.prepare(f, ws);
            return;
        }
        let inside_at_zero = self.crossings(f, ws, true);
        let crossings = std::mem::take(&mut ws.crossings);
        let mut current_start: Option<(f64, EdgeKind)> = None;
        let mut first_end: Option<(f64, EdgeKind)> = None;
        for &(x, entering) in &crossings {
            let kind = self.edge_kind(ws, x);
            if entering {
                current_start = Some((x, kind));
            } else {
                match current_start.take() {
                    Some((s, sk)) => ws.zones.push(Zone {
                        start_m: s,
                        end_m: x,
                        start_kind: sk,
                        end_kind: kind,
                    }),
                    None => first_end = Some((x, kind)),
                }
            }
        }
        ws.crossings = crossings;
        match (current_start, first_end) {
            (Some((s, sk)), Some((e, ek))) => ws.zones.push(Zone {
                start_m: s,
                end_m: e + self.length_m,
                start_kind: sk,
                end_kind: ek,
            }),
            (None, None) if inside_at_zero => {
                ws.full_contact = true;
                ws.zones.push(Zone {
                    start_m: 0.0,
                    end_m: self.length_m,
                    start_kind: EdgeKind::Compression,
                    end_kind: EdgeKind::Compression,
                });
            }
            _ => {}
        }
    }

    fn edge_kind(&self, ws: &LayerWorkspace, x: f64) -> EdgeKind {
        let (e, p) = self.normal_pair(ws, x);
        if e.abs() <= p.abs() {
            EdgeKind::Compression
        } else {
            EdgeKind::Pressure
        }
    }

    /// Brent's root finder on the indicator over `[a, b]` with values `fa`, `fb` of opposite sign.
    fn brent(&self, ws: &LayerWorkspace, a: f64, b: f64, fa: f64, fb: f64) -> f64 {
        brent_root(
            |x| self.indicator(ws, x),
            a,
            b,
            fa,
            fb,
            1e-15 * self.length_m,
        )
    }

    /// Adds the hat-weighted pressure of the interval `[lo, hi]`, lying
    /// between the centres `x_k` and `x_k + Delta` of points `k` and `k + 1`,
    /// to those two points: `p_i = (1/Delta) integral p phi_i`, `phi_i` the
    /// hat of half-width `Delta` (so `p_i` is C1 in time as edges sweep).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn add_hat_interval(
        ws: &mut LayerWorkspace,
        points: usize,
        delta: f64,
        k: i64,
        xk: f64,
        lo: (f64, f64, f64),
        hi: (f64, f64, f64),
    ) {
        // lo/hi = (x, P1, P2); integral p = dP1, integral x p = [x P1 - P2].
        let m0 = hi.1 - lo.1;
        let m1 = (hi.0 - xk) * hi.1 - hi.2 - ((lo.0 - xk) * lo.1 - lo.2);
        let right = (delta * m0 - m1) / (delta * delta); // weight (x_{k+1} - x)/Delta on point k
        let left = m1 / (delta * delta); // weight (x - x_k)/Delta on point k + 1
        let n = points as i64;
        ws.point_pressure_pa[k.rem_euclid(n) as usize] += right;
        ws.point_pressure_pa[(k + 1).rem_euclid(n) as usize] += left;
    }

    /// Calls `visit(x, weight_m)` for quadrature nodes over every zone.
    /// The integrands are trigonometric polynomials of degree <= 2N (products
    /// of two fields). Partial contact: 16-point Gauss-Legendre on pieces of
    /// at most L/N, over which the highest product harmonic completes two
    /// periods; the rule's error bound there, `(16!)^4 / (33 (32!)^3) (4 pi)^32`,
    /// is 5e-20 of the piece length times the integrand's amplitude. Full contact: the uniform rule with
    /// 2N + 2 nodes, exact for every harmonic up to 2N + 1.
    #[inline]
    fn for_each_node(&self, ws: &LayerWorkspace, mut visit: impl FnMut(f64, f64)) {
        let nmax = self.basis.harmonics as f64;
        for z in &ws.zones {
            let len = z.end_m - z.start_m;
            if ws.full_contact {
                let m = (2.0 * nmax) as usize + 2;
                let w = len / m as f64;
                for k in 0..m {
                    visit(z.start_m + k as f64 * w, w);
                }
            } else {
                let pieces = ((nmax * len / self.length_m).ceil() as usize).max(1);
                let hp = len / pieces as f64;
                for piece in 0..pieces {
                    let mid = z.start_m + (piece as f64 + 0.5) * hp;
                    for (xg, wg) in self.gauss.0.iter().zip(&self.gauss.1) {
                        visit(mid + 0.5 * hp * xg, 0.5 * hp * wg);
                    }
                }
            }
        }
    }

    /// Full evaluation: zones, normal integrals, point pressures, point
    /// friction (each point's shear rate in `ws.point_rate_m_s`), forces and powers.
    pub fn evaluate(&self, f: &Fields, shear: &[f64], ws: &mut LayerWorkspace) {
        self.evaluate_with_modes(f, shear, &[], ws);
    }

    /// [`LayerModel::evaluate`] with the point modes of the switched Coulomb
    /// law (`MODE_STICK`, or the slip direction `+1.0` / `-1.0`; ignored by
    /// the other laws). Free points (`p <= 0`) carry no stress whatever
    /// their mode; their slip speed `V0 + u/theta` is still computed, so a
    /// slip direction can follow it while the point is free.
    pub fn evaluate_with_modes(
        &self,
        f: &Fields,
        shear: &[f64],
        modes: &[f64],
        ws: &mut LayerWorkspace,
    ) {
        self.evaluate_stage(f, shear, modes, 0.0, ws);
    }

    /// [`LayerModel::evaluate_with_modes`] at a diagonally implicit stage of
    /// an IMEX method: `shear` holds the explicit part `K_i` of each point's
    /// stage value, and the point's stage value `u_i = K_i + gamma_h r_i`
    /// is solved with its rate `r_i`. Every law's relation in `u` and `r`
    /// keeps its form with `(u, theta)` replaced by `(K, theta + gamma_h)`,
    /// since `k_T (u + theta r) = k_T (K + (theta + gamma_h) r)`: the stage
    /// solve costs what an explicit evaluation does. `gamma_h = 0` is the
    /// explicit evaluation.
    ///
    /// Returns the evaluation's profile clock (see [`RhsProfile`]) after
    /// the layer's stages, for the caller's own stages.
    pub fn evaluate_stage(
        &self,
        f: &Fields,
        shear: &[f64],
        modes: &[f64],
        gamma_h: f64,
        ws: &mut LayerWorkspace,
    ) -> Lap {
        let points = PointInputs {
            shear,
            modes,
            gamma_h,
        };
        self.run_stages(f, &points, true, ws)
    }

    /// The points' states only: zones, point pressures and point friction,
    /// without the normal forces and the projection. The switched law's event
    /// functions need no more (its stick stresses and slip speeds, the same
    /// bits as [`LayerModel::evaluate_with_modes`]); the generalized forces
    /// and powers in `ws` are then not those of this state.
    pub fn evaluate_point_states(
        &self,
        f: &Fields,
        shear: &[f64],
        modes: &[f64],
        ws: &mut LayerWorkspace,
    ) {
        let points = PointInputs {
            shear,
            modes,
            gamma_h: 0.0,
        };
        self.run_stages(f, &points, false, ws);
    }

    /// The layer's stages in order, each timed; `forces` adds the normal
    /// forces and the projection onto the modal coordinates.
    fn run_stages(
        &self,
        f: &Fields,
        points: &PointInputs,
        forces: bool,
        ws: &mut LayerWorkspace,
    ) -> Lap {
        let mut lap = ws.profile.lap();
        self.find_zones(f, ws);
        lap.mark(&mut ws.profile, RhsStage::ZoneSearch);
        if forces {
            self.normal_forces(f, ws);
            lap.mark(&mut ws.profile, RhsStage::NormalForces);
        }
        self.point_pressures(f, points.modes, ws);
        lap.mark(&mut ws.profile, RhsStage::PointPressures);
        self.point_friction_all(f, points, ws);
        lap.mark(&mut ws.profile, RhsStage::PointFriction);
        if forces {
            self.project_tangential(f, ws);
            lap.mark(&mut ws.profile, RhsStage::Projection);
        }
        lap
    }

    /// Normal stage: the pressure integrated over the exact zones gives
    /// `-p chi_j` on the stator, `+p chi_j` on the rotor, `-p eps'` on the
    /// rigid motion, the normal resultant and the normal powers. Sets the
    /// generalized forces (every coordinate) that the tangential stages add to.
    ///
    /// Every integrand is a product of two fields, so each integral is a
    /// bilinear form in their coefficients with the zones' Gram matrix of
    /// the basis rows ([`LayerModel::zone_gram`]): `integral p row = G P`,
    /// `integral p eps' = D1 . G P`, `integral R_N^2 = R . G R`,
    /// `integral eps R_N = E . G R`. Exact, with no quadrature node.
    fn normal_forces(&self, f: &Fields, ws: &mut LayerWorkspace) {
        let ns = f.stator_q.len();
        let nr = f.rotor_q.len();
        ws.tangential_resultant_n = 0.0;
        ws.slip_power_w = 0.0;
        ws.shear_viscous_power_w = 0.0;
        let s = self.width_m;
        let (kn, theta) = (self.normal_stiffness_n_m3, self.relaxation_time_s);
        let dim = self.basis.dim();
        let k = self.basis.wave_number();
        // eps, R_N and p: the coefficients `prepare` set.
        self.zone_gram(ws);
        gram_times(&ws.gram, dim, &ws.coef_p, &mut ws.gram_p);
        gram_times(&ws.gram, dim, &ws.coef_rate, &mut ws.gram_rate);
        // eps' = sum_j jk (b_j cos - a_j sin).
        let mut rigid = 0.0;
        for j in 1..=self.basis.harmonics {
            let kj = j as f64 * k;
            let (a, b) = (ws.diff_q[2 * j - 1], ws.diff_q[2 * j]);
            rigid += kj * (b * ws.gram_p[2 * j - 1] - a * ws.gram_p[2 * j]);
        }
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        ws.rigid_force_n = -s * rigid;
        ws.normal_resultant_n = s * ws.gram_p[0];
        ws.normal_viscous_power_w = s * kn * theta * dot(&ws.coef_rate, &ws.gram_rate);
        ws.normal_elastic_power_w = s * kn * dot(&ws.coef_eps, &ws.gram_rate);
        // The rotor's generalized normal force is the stator's with the
        // sign flipped on their common harmonics.
        for (q, g) in ws.stator_force.iter_mut().zip(&ws.gram_p[..ns]) {
            *q = -(s * g);
        }
        for (q, g) in ws.rotor_force.iter_mut().zip(&ws.gram_p[..nr]) {
            *q = s * g;
        }
        for (q, g) in ws.pressure_sum.iter_mut().zip(&ws.gram_p) {
            *q = s * g;
        }
        if ws.split_forces {
            ws.stator_force_normal.copy_from_slice(&ws.stator_force);
            ws.rotor_force_normal.copy_from_slice(&ws.rotor_force);
            let wv = s * kn * theta;
            for (q, g) in ws.stator_force_viscous.iter_mut().zip(&ws.gram_rate[..ns]) {
                *q = -(wv * g);
            }
            for (q, g) in ws.rotor_force_viscous.iter_mut().zip(&ws.gram_rate[..nr]) {
                *q = wv * g;
            }
        }
    }

    /// The zones' Gram matrix of the basis rows `[1, cos kx, sin kx, ...]`
    /// into `ws.gram`, from the zones' integrals of `cos(m k x)`, `sin(m k x)`
    /// for `m <= 2N` (product to sum). Each zone's integrals are taken from
    /// its midpoint `x_m` and half-width `h`,
    /// `integral cos(m k x) = 2 cos(m k x_m) sin(m k h) / (m k)` (and `sin`
    /// likewise), which keeps a narrow zone's integrals to full relative
    /// precision. Full contact is the whole period: the orthogonality
    /// relations, exactly.
    fn zone_gram(&self, ws: &mut LayerWorkspace) {
        let n = self.basis.harmonics;
        let k = self.basis.wave_number();
        let (zc, zs) = (&mut ws.zone_cos, &mut ws.zone_sin);
        zc.iter_mut().for_each(|v| *v = 0.0);
        zs.iter_mut().for_each(|v| *v = 0.0);
        if ws.full_contact {
            zc[0] = self.length_m;
        } else {
            for z in &ws.zones {
                let (mid, half) = (0.5 * (z.start_m + z.end_m), 0.5 * (z.end_m - z.start_m));
                zc[0] += 2.0 * half;
                let (s1, c1) = (k * mid).sin_cos();
                let (t1, u1) = (k * half).sin_cos();
                let (mut c, mut sn, mut t, mut u) = (c1, s1, t1, u1);
                for m in 1..=2 * n {
                    let w = 2.0 * t / (m as f64 * k);
                    zc[m] += c * w;
                    zs[m] += sn * w;
                    let cn = c * c1 - sn * s1;
                    sn = sn * c1 + c * s1;
                    c = cn;
                    let un = u * u1 - t * t1;
                    t = t * u1 + u * t1;
                    u = un;
                }
            }
        }
        let dim = self.basis.dim();
        let g = &mut ws.gram;
        let (zc, zs) = (&ws.zone_cos, &ws.zone_sin);
        // sin((j - i) k x) integrated: odd in j - i.
        let sin_diff = |i: usize, j: usize| if j >= i { zs[j - i] } else { -zs[i - j] };
        g[0] = zc[0];
        for j in 1..=n {
            g[2 * j - 1] = zc[j];
            g[2 * j] = zs[j];
            g[(2 * j - 1) * dim] = zc[j];
            g[2 * j * dim] = zs[j];
        }
        for i in 1..=n {
            for j in i..=n {
                let (sum_c, diff_c) = (zc[i + j], zc[j - i]);
                let cc = 0.5 * (sum_c + diff_c);
                let ss = 0.5 * (diff_c - sum_c);
                // cos(i) sin(j) and sin(i) cos(j).
                let cs = 0.5 * (zs[i + j] + sin_diff(i, j));
                let sc = 0.5 * (zs[i + j] + sin_diff(j, i));
                let (ci, si, cj, sj) = (2 * i - 1, 2 * i, 2 * j - 1, 2 * j);
                g[ci * dim + cj] = cc;
                g[cj * dim + ci] = cc;
                g[si * dim + sj] = ss;
                g[sj * dim + si] = ss;
                g[ci * dim + sj] = cs;
                g[sj * dim + ci] = cs;
                g[si * dim + cj] = sc;
                g[cj * dim + si] = sc;
            }
        }
    }

    /// Point-pressure stage: the rotation by the rotor position (point and
    /// centre tables are in rotor coordinates), then every point's
    /// hat-weighted pressure from the exact zones. Everything is in rotor
    /// coordinates `X = x - c`, unwrapped across the period: the knots at
    /// the point centres take their antiderivatives from the centres' value
    /// rows against the folded coefficients (`moment_coefficients`), only
    /// the zone ends from the recurrence.
    fn point_pressures(&self, f: &Fields, modes: &[f64], ws: &mut LayerWorkspace) {
        let cd = f.rotor_speed_m_s;
        self.set_rotation(f.rotor_position_m, ws);
        let delta = self.spacing_m();
        ws.point_pressure_pa.iter_mut().for_each(|v| *v = 0.0);
        if self.carries_contact_modes() {
            self.point_values_by_mode(modes, ws);
            return;
        }
        if self.pressure_sampling == LayerPressure::Point {
            self.point_values(f, ws);
            return;
        }
        rotate(&ws.diff_q, &ws.rot, &mut ws.rot_dq);
        rotate(&ws.diff_v, &ws.rot, &mut ws.rot_dv);
        self.moment_coefficients(cd, ws);
        if ws.full_contact {
            let mut lo = self.centre_moments(ws, 0);
            for k in 0..self.points as i64 {
                let hi = self.centre_moments(ws, k + 1);
                Self::add_hat_interval(ws, self.points, delta, k, lo.0, lo, hi);
                lo = hi;
            }
            return;
        }
        for zi in 0..ws.zones.len() {
            let Some((start, end)) = self.rotor_interval(ws.zones[zi], f.rotor_position_m) else {
                continue;
            };
            // Centres at (k + 1/2) Delta.
            let mut k = ((start / delta) - 0.5).floor() as i64;
            let mut lo = self.rotor_moments(ws, start);
            let k_end = k + self.points as i64 + 2;
            while k < k_end {
                let xk = (k as f64 + 0.5) * delta;
                let hi = if xk + delta < end {
                    self.centre_moments(ws, k + 1)
                } else {
                    self.rotor_moments(ws, end)
                };
                if hi.0 > lo.0 {
                    Self::add_hat_interval(ws, self.points, delta, k, xk, lo, hi);
                    lo = hi;
                }
                if xk + delta >= end {
                    break;
                }
                k += 1;
            }
        }
    }

    /// `ws.rot`: each harmonic's `(cos, sin)` of the rotor position, which
    /// `rotate` turns lab coefficients into rotor coordinates with.
    #[inline]
    fn set_rotation(&self, rotor_position_m: f64, ws: &mut LayerWorkspace) {
        let kw = self.basis.wave_number();
        for (j, r) in ws.rot.iter_mut().enumerate() {
            let (sn, cs) = ((j + 1) as f64 * kw * rotor_position_m).sin_cos();
            *r = (cs, sn);
        }
    }

    /// Whether the points carry contact modes in the state: point pressures
    /// with a law that has no point modes of its own. A point's entry (its
    /// pressure jumps by the Kelvin-Voigt term `k_N theta eps_dot`) is then a
    /// located event, and the right-hand side is smooth inside every step.
    pub fn carries_contact_modes(&self) -> bool {
        self.pressure_sampling == LayerPressure::Point
            && !matches!(self.friction, TransientFriction::CoulombSwitched { .. })
    }

    /// The contact modes' point pressures: a point in contact sees `max(p, 0)`
    /// at its centre while its compression is positive; a free point sees
    /// none, whatever covers it. Inside a step the modes are fixed, so each
    /// point's pressure is continuous there: its entries and the openings
    /// where the compression vanishes under pressure are the located events
    /// ([`LayerModel::contact_mode_events`]), and a pressure exit reaches
    /// zero continuously.
    fn point_values_by_mode(&self, modes: &[f64], ws: &mut LayerWorkspace) {
        rotate(&ws.coef_p, &ws.rot, &mut ws.rot_p);
        rotate(&ws.coef_eps, &ws.rot, &mut ws.rot_eps);
        let t = &self.point_rows;
        for (i, &mode) in modes.iter().enumerate().take(self.points) {
            if mode != CONTACT_IN {
                continue;
            }
            let row = TrigRows::row(&t.value, t.width, i);
            let (eps, p) = row_pair(&ws.rot_eps, &ws.rot_p, row);
            ws.point_pressure_pa[i] = if eps > 0.0 { p.max(0.0) } else { 0.0 };
        }
    }

    /// `k_N eps` and `p` at every point's centre into
    /// `ws.point_compression_pa` and `ws.point_field_pressure_pa`, for the
    /// contact modes' events (prepares the fields itself).
    pub fn point_normal_values(&self, f: &Fields, ws: &mut LayerWorkspace) {
        self.prepare(f, ws);
        self.set_rotation(f.rotor_position_m, ws);
        rotate(&ws.coef_p, &ws.rot, &mut ws.rot_p);
        rotate(&ws.coef_eps, &ws.rot, &mut ws.rot_eps);
        let t = &self.point_rows;
        for i in 0..self.points {
            let row = TrigRows::row(&t.value, t.width, i);
            let (eps, p) = row_pair(&ws.rot_eps, &ws.rot_p, row);
            ws.point_compression_pa[i] = self.normal_stiffness_n_m3 * eps;
            ws.point_field_pressure_pa[i] = p;
        }
    }

    /// The contact modes' event functions after
    /// [`LayerModel::point_normal_values`], each falling through zero at its
    /// switch: a free point's `-min(k_N eps, p)` (it enters a zone), a point
    /// in contact's `max(k_N eps, -p)` (its compression vanishes while the
    /// pressure is positive, where its pressure would jump to zero; at a
    /// pressure exit it stays positive).
    pub fn contact_mode_events(&self, modes: &[f64], ws: &LayerWorkspace, g: &mut [f64]) {
        for (i, (gi, &mode)) in g.iter_mut().zip(modes).enumerate() {
            let (e, p) = (ws.point_compression_pa[i], ws.point_field_pressure_pa[i]);
            *gi = if mode == CONTACT_IN {
                e.max(-p)
            } else {
                -e.min(p)
            };
        }
    }

    /// A zone in rotor coordinates, `(start, end)` with `start` in `[0, L)`;
    /// `None` for a non-finite state (the integrator reports it), so that the
    /// point loops cannot misbehave.
    #[inline]
    fn rotor_interval(&self, z: Zone, rotor_position_m: f64) -> Option<(f64, f64)> {
        if !(z.start_m.is_finite() && z.end_m.is_finite() && rotor_position_m.is_finite()) {
            return None;
        }
        let start = (z.start_m - rotor_position_m).rem_euclid(self.length_m);
        Some((start, start + (z.end_m - z.start_m)))
    }

    /// Point values (`LayerPressure::Point`): the pressure at each point's
    /// centre where a zone covers it, zero elsewhere, after `ws.rot` is set.
    /// A point then meets a zone's entry jump (the Kelvin-Voigt term
    /// `k_N theta eps_dot`) at its own crossing, not over its cell's.
    fn point_values(&self, f: &Fields, ws: &mut LayerWorkspace) {
        rotate(&ws.coef_p, &ws.rot, &mut ws.rot_p);
        let delta = self.spacing_m();
        let n = self.points as i64;
        let t = &self.point_rows;
        for zi in 0..ws.zones.len() {
            let Some((start, end)) = self.rotor_interval(ws.zones[zi], f.rotor_position_m) else {
                continue;
            };
            // The centres (k + 1/2) Delta in [start, end).
            let first = (start / delta - 0.5).ceil() as i64;
            for k in first..first + n {
                if (k as f64 + 0.5) * delta >= end {
                    break;
                }
                let i = k.rem_euclid(n) as usize;
                let row = TrigRows::row(&t.value, t.width, i);
                ws.point_pressure_pa[i] = (ws.rot_p[0] + dot_tail(&ws.rot_p, row)).max(0.0);
            }
        }
    }

    /// The coefficients of the pressure's antiderivatives in rotor
    /// coordinates, after `rot_dq`, `rot_dv` are set. With `u = q + theta w`
    /// (`q`, `w` the rotated compression and rate differences),
    /// `P1 = k_N (e0 X + D1 + theta (V1 + c_dot D0))` and
    /// `P2 = k_N (e0 X^2/2 + D2 + theta (V2 + c_dot D1))` read, per harmonic,
    /// `k_N [(-u_s/kj + theta c_dot q_c) cos + (u_c/kj + theta c_dot q_s) sin]`
    /// and `k_N [-(u_c/kj^2 + theta c_dot q_s/kj) cos + (-u_s/kj^2 + theta
    /// c_dot q_c/kj) sin]`: each is one row against the value row. The
    /// polynomial parts are `p0 X + m0` and `p0 X^2/2 + m0 X` with `p0` the
    /// pressure's mean and `m0 = k_N theta c_dot q_0` (in `mom1[0]`).
    fn moment_coefficients(&self, cd: f64, ws: &mut LayerWorkspace) {
        let (kn, th) = (self.normal_stiffness_n_m3, self.relaxation_time_s);
        let k = self.basis.wave_number();
        let (q, w) = (&ws.rot_dq, &ws.rot_dv);
        ws.mom_p0 = kn * (self.precompression_m + q[0] + th * w[0]);
        ws.mom1[0] = kn * th * cd * q[0];
        ws.mom2[0] = 0.0;
        let tc = th * cd;
        for j in 1..=self.basis.harmonics {
            let kj = j as f64 * k;
            let (qc, qs) = (q[2 * j - 1], q[2 * j]);
            let (uc, us) = (qc + th * w[2 * j - 1], qs + th * w[2 * j]);
            ws.mom1[2 * j - 1] = kn * (-us / kj + tc * qc);
            ws.mom1[2 * j] = kn * (uc / kj + tc * qs);
            ws.mom2[2 * j - 1] = -kn * (uc / kj + tc * qs) / kj;
            ws.mom2[2 * j] = kn * (-us / kj + tc * qc) / kj;
        }
    }

    /// `(X, P1, P2)` at the centre `X_k = (k + 1/2) Delta` of point `k`
    /// (any integer `k`: the table row is `k mod points`, the polynomial
    /// terms take the unwrapped `X_k`), after `moment_coefficients`.
    #[inline]
    fn centre_moments(&self, ws: &LayerWorkspace, k: i64) -> (f64, f64, f64) {
        let t = &self.point_rows;
        let row = k.rem_euclid(self.points as i64) as usize;
        let x = (k as f64 + 0.5) * self.spacing_m();
        let (h1, h2) = row_pair(&ws.mom1, &ws.mom2, TrigRows::row(&t.value, t.width, row));
        Self::moments(ws, x, h1, h2)
    }

    /// `(X, P1, P2)` at any rotor coordinate `X` by the recurrence, after
    /// `moment_coefficients`: the same functions as [`Self::centre_moments`].
    #[inline]
    fn rotor_moments(&self, ws: &LayerWorkspace, x: f64) -> (f64, f64, f64) {
        let (h1, h2) = self.basis.eval_two(&ws.mom1, &ws.mom2, x);
        Self::moments(ws, x, h1, h2)
    }

    /// `(X, P1, P2)` from the harmonic parts (with `m0` in `h1`).
    #[inline]
    fn moments(ws: &LayerWorkspace, x: f64, h1: f64, h2: f64) -> (f64, f64, f64) {
        let p0 = ws.mom_p0;
        (x, p0 * x + h1, (0.5 * p0 * x + ws.mom1[0]) * x + h2)
    }

    /// Friction stage: each point's surface speed from its value row,
    /// then its friction law; the points are the tangential quadrature
    /// nodes, accumulated per harmonic in rotor coordinates.
    fn point_friction_all(&self, f: &Fields, points: &PointInputs, ws: &mut LayerWorkspace) {
        let PointInputs {
            shear,
            modes,
            gamma_h,
        } = *points;
        let ns = f.stator_q.len();
        let nr = f.rotor_q.len();
        let cd = f.rotor_speed_m_s;
        let s = self.width_m;
        let delta = self.spacing_m();
        ws.contact_points = 0;
        ws.stick_points = 0;
        let kt = self.shear_stiffness_n_m3;
        let theta = self.relaxation_time_s;
        let theta_eff = theta + gamma_h;
        let b_r = self.rotor_offset_m;
        // Fields at the points by the point table, after rotating the
        // coefficients by the rotor position.
        rotate(f.stator_v, &ws.rot, &mut ws.rot_vs);
        rotate(f.rotor_v, &ws.rot, &mut ws.rot_vr);
        rotate(f.rotor_q, &ws.rot, &mut ws.rot_qr);
        self.surface_speed_coefficients(cd, ns, nr, ws);
        ws.acc_stator.iter_mut().for_each(|v| *v = (0.0, 0.0));
        let mut weight_sum = 0.0;
        // The switched law needs every point's surface speed (its free points'
        // slip direction follows it); the others only those in contact.
        let switched = matches!(self.friction, TransientFriction::CoulombSwitched { .. });
        let t = &self.point_rows;
        for (i, &u) in shear.iter().enumerate() {
            let p = ws.point_pressure_pa[i].max(0.0);
            let in_contact = p > 0.0;
            let row = TrigRows::row(&t.value, t.width, i);
            let v0 = if in_contact || switched {
                dot_tail(&ws.surface_v, row) - cd
            } else {
                0.0
            };
            ws.point_stick_stress_pa[i] = kt * (u + theta_eff * v0);
            if !in_contact {
                let rate = -u / theta_eff;
                ws.point_rate_m_s[i] = rate;
                ws.point_stress_pa[i] = 0.0;
                ws.point_slip_m_s[i] = if switched { v0 - rate } else { 0.0 };
                ws.point_state[i] = 0;
                ws.shear_viscous_power_w += s * delta * kt * theta * rate * rate;
                continue;
            }
            ws.contact_points += 1;
            let (tau, rate, stick) = match self.friction {
                TransientFriction::CoulombSwitched { mu_kinetic, .. } => {
                    let mode = modes.get(i).copied().unwrap_or(MODE_STICK);
                    if mode == MODE_STICK {
                        (ws.point_stick_stress_pa[i], v0, true)
                    } else {
                        let tau = mode.signum() * mu_kinetic * p;
                        (tau, (tau / kt - u) / theta_eff, false)
                    }
                }
                _ => self.point_friction(u, p, v0, ws.point_rate_m_s[i], theta_eff),
            };
            if stick {
                ws.stick_points += 1;
            }
            ws.point_state[i] = if stick { 1 } else { 2 };
            let slip = v0 - rate;
            ws.point_rate_m_s[i] = rate;
            ws.point_stress_pa[i] = tau;
            ws.point_slip_m_s[i] = slip;
            let w = s * delta * tau;
            for (acc, cs) in ws.acc_stator.iter_mut().zip(row.chunks_exact(2)) {
                acc.0 += w * cs[0];
                acc.1 += w * cs[1];
            }
            weight_sum += w;
            ws.tangential_resultant_n += w;
            ws.slip_power_w += w * slip;
            ws.shear_viscous_power_w += s * delta * kt * theta * rate * rate;
        }
        // sum_i w_i (1 + b_r w_r''(X_i)) with w_r'' = -(jk)^2 (a_j cos + b_j
        // sin): the per-harmonic sums of the weights carry it.
        let k = self.basis.wave_number();
        let mut curvature = 0.0;
        for j in 1..=(nr.saturating_sub(1) / 2).min(self.basis.harmonics) {
            let (ca, sa) = ws.acc_stator[j - 1];
            let kj = j as f64 * k;
            curvature -= kj * kj * (ws.rot_qr[2 * j - 1] * ca + ws.rot_qr[2 * j] * sa);
        }
        ws.rigid_force_n += weight_sum + b_r * curvature;
    }

    /// The coefficients of a point's surface speed against the value row,
    /// after the rotation: `V0 + c_dot = -a_s v_s' - b_r (v_r' + c_dot w_r'')`
    /// with `chi' = jk (-sin, cos)` and `chi'' = -(jk)^2 (cos, sin)` reads,
    /// per harmonic, `jk (-a_s vs_s - b_r vr_s) + b_r c_dot (jk)^2 wr_c` on the
    /// cosine and `jk (a_s vs_c + b_r vr_c) + b_r c_dot (jk)^2 wr_s` on the sine.
    fn surface_speed_coefficients(&self, cd: f64, ns: usize, nr: usize, ws: &mut LayerWorkspace) {
        let (a_s, b_r) = (self.stator_offset_m, self.rotor_offset_m);
        let k = self.basis.wave_number();
        let (hs, hr) = (ns.saturating_sub(1) / 2, nr.saturating_sub(1) / 2);
        ws.surface_v[0] = 0.0;
        for j in 1..=self.basis.harmonics {
            let kj = j as f64 * k;
            let (mut c, mut sn) = (0.0, 0.0);
            if j <= hs {
                c -= a_s * ws.rot_vs[2 * j];
                sn += a_s * ws.rot_vs[2 * j - 1];
            }
            if j <= hr {
                c += b_r * (cd * kj * ws.rot_qr[2 * j - 1] - ws.rot_vr[2 * j]);
                sn += b_r * (cd * kj * ws.rot_qr[2 * j] + ws.rot_vr[2 * j - 1]);
            }
            ws.surface_v[2 * j - 1] = kj * c;
            ws.surface_v[2 * j] = kj * sn;
        }
    }

    /// Projection stage: the per-harmonic sums of the point stresses back to
    /// lab coordinates, `sum_i w_i chi_j'(X_i + c)`, onto the stator and
    /// rotor coordinates through the surface offsets.
    fn project_tangential(&self, f: &Fields, ws: &mut LayerWorkspace) {
        let ns = f.stator_q.len();
        let nr = f.rotor_q.len();
        let (a_s, b_r) = (self.stator_offset_m, self.rotor_offset_m);
        let kw = self.basis.wave_number();
        for j in 1..=self.basis.harmonics {
            let (a, b) = ws.acc_stator[j - 1];
            let (c, sn) = ws.rot[j - 1];
            let (sum_cos, sum_sin) = (a * c - b * sn, b * c + a * sn);
            let kj = j as f64 * kw;
            // d/dx cos = -kj sin, d/dx sin = kj cos
            let (dc, ds) = (-kj * sum_sin, kj * sum_cos);
            if 2 * j < ns {
                ws.stator_force[2 * j - 1] += a_s * dc;
                ws.stator_force[2 * j] += a_s * ds;
            }
            if 2 * j < nr {
                ws.rotor_force[2 * j - 1] += b_r * dc;
                ws.rotor_force[2 * j] += b_r * ds;
            }
        }
    }

    /// `(tau, du/dt, sticking)` of a point in contact with pressure `p > 0`;
    /// `theta` is the relaxation time, or `theta + gamma_h` at an implicit
    /// stage with `u` the stage value's explicit part.
    #[inline]
    fn point_friction(&self, u: f64, p: f64, v0: f64, guess: f64, theta: f64) -> (f64, f64, bool) {
        let kt = self.shear_stiffness_n_m3;
        match self.friction {
            TransientFriction::Coulomb { mu } => {
                let tau_stick = kt * (u + theta * v0);
                let limit = mu * p;
                if tau_stick.abs() <= limit {
                    (tau_stick, v0, true)
                } else {
                    let tau = limit.copysign(tau_stick);
                    (tau, (tau / kt - u) / theta, false)
                }
            }
            TransientFriction::CoulombSwitched { .. } => {
                unreachable!("switched Coulomb points are evaluated with their modes")
            }
            TransientFriction::Slip { mu } => {
                // sign(V0), made Lipschitz over |V0| < SLIP_SIGN_WIDTH_M_S: the
                // discontinuity would otherwise stall the integrator at every
                // point crossing V0 = 0 (hundreds per period).
                let tau = mu * p * (v0 / SLIP_SIGN_WIDTH_M_S).clamp(-1.0, 1.0);
                (tau, (tau / kt - u) / theta, false)
            }
            TransientFriction::Smoothed { mu0, a, alpha } => {
                // kT (u + theta r) = p mu(v0 - r): in the slip speed g = v0 - r,
                // p mu(g) + kT theta g = kT (u + theta v0). The previous
                // evaluation's rate is the warm start (consecutive evaluations
                // are close in time).
                let g = crate::friction::solve_smoothed_slip_speed_fast(
                    mu0,
                    a,
                    alpha,
                    p,
                    kt * theta,
                    kt * (u + theta * v0),
                    v0 - guess,
                );
                let r = v0 - g;
                (kt * (u + theta * r), r, false)
            }
        }
    }

    /// Power lost when layer material leaves a zone across a viscous exit
    /// edge (`p = 0`, `eps > 0`) carrying elastic energy that the memoryless
    /// free layer releases: `s/2 k_N [eps_b^2 (c_dot - b_dot) - eps_a^2 (c_dot - a_dot)]`.
    /// Edge speeds from `p(x_e(t), t) = 0`, which needs the accelerations.
    pub fn exit_flux_power(
        &self,
        f: &Fields,
        stator_accel: &[f64],
        rotor_accel: &[f64],
        rotor_accel_m_s2: f64,
        ws: &LayerWorkspace,
    ) -> f64 {
        if ws.full_contact {
            return 0.0;
        }
        let theta = self.relaxation_time_s;
        let cd = f.rotor_speed_m_s;
        let mut power = 0.0;
        for z in &ws.zones {
            for (x, kind, sign) in [(z.start_m, z.start_kind, -1.0), (z.end_m, z.end_kind, 1.0)] {
                if kind != EdgeKind::Pressure {
                    continue;
                }
                let n = self.normal_at(ws, cd, x);
                let da = self.basis.value(stator_accel, x) - self.basis.value(rotor_accel, x);
                let dx_p = n.eps_d1 + theta * (n.diff_v_d1 + cd * n.eps_d2);
                let dt_p = n.diff_v + theta * (da + rotor_accel_m_s2 * n.eps_d1 + cd * n.diff_v_d1);
                if dx_p == 0.0 {
                    continue;
                }
                let edge_speed = -dt_p / dx_p;
                power += sign
                    * 0.5
                    * self.width_m
                    * self.normal_stiffness_n_m3
                    * n.eps
                    * n.eps
                    * (cd - edge_speed);
            }
        }
        power
    }

    /// Normal elastic energy of the layer over the exact zones,
    /// `E_n = integral s k_N eps^2 / 2` (J). By Leibniz over the moving zones,
    /// `dE_n/dt = integral s k_N eps R_N - P_exit`, with `P_exit` the energy
    /// carried out across viscous exit edges ([`LayerModel::exit_flux_power`]);
    /// so the exit release is `integral s k_N eps R_N dt - (E_n - E_n0)`,
    /// whose integrand is bounded where `P_exit` has its `1/sqrt` singularity
    /// (an exit edge turning tangent, a gap opening inside a zone).
    /// Call after `find_zones` on the same fields.
    pub fn normal_stored_energy(&self, f: &Fields, ws: &LayerWorkspace) -> f64 {
        let s = self.width_m;
        let cd = f.rotor_speed_m_s;
        let mut e = 0.0;
        self.for_each_node(ws, |x, w| {
            let n = self.normal_at(ws, cd, x);
            e += 0.5 * s * w * self.normal_stiffness_n_m3 * n.eps * n.eps;
        });
        e
    }

    /// Shear elastic energy of the points, `s Delta k_T u^2 / 2` each (J).
    pub fn shear_stored_energy(&self, shear: &[f64]) -> f64 {
        let s = self.width_m;
        let delta = self.spacing_m();
        shear
            .iter()
            .map(|u| 0.5 * s * delta * self.shear_stiffness_n_m3 * u * u)
            .sum::<f64>()
    }
}

/// Compression, its rate, pressure and derivatives at a point.
#[derive(Debug, Clone, Copy)]
pub struct NormalPoint {
    pub eps: f64,
    pub rate: f64,
    pub pressure: f64,
    pub eps_d1: f64,
    pub eps_d2: f64,
    /// `w_s_dot - w_r_dot` and its x-derivative.
    pub diff_v: f64,
    pub diff_v_d1: f64,
}

/// Brent's method on `[a, b]` with `f(a) = fa`, `f(b) = fb` of opposite signs
/// (the contact solver's zeroin).
fn brent_root(f: impl Fn(f64) -> f64, a: f64, b: f64, fa: f64, fb: f64, tol: f64) -> f64 {
    crate::contact::roots::brent(f, a, b, fa, fb, tol, 100).0
}

#[cfg(test)]
mod tests;
