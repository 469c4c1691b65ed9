//! Stator-rotor contact with a Kelvin-Voigt contact layer in the steady-wave
//! (quasi-stationary) view.
//!
//! # Physics (SI, planar model, lab coordinate `x`, period `L`)
//! * Layer compression at a rotor material point in contact:
//!   `eps = delta0 + w_s - w_r`; its material rate along the rotor path
//!   `R_N = (w_s_dot + c_dot w_s') - (w_r_dot + c_dot w_r')`; pressure
//!   `p = k_N (eps + theta R_N) >= 0`.
//! * Surface relative speed without the layer shear rate
//!   `V0 = -a w_s_dot' - c_dot - b (w_r_dot' + c_dot w_r'')`; true slip speed
//!   `g = V0 - Du/Dt`; shear stress on the rotor (`+x`)
//!   `tau = k_T (u + theta Du/Dt)`.
//! * The pattern travels steadily at `v_w`; the layer material passes through
//!   it at `U = c_dot - v_w`, so `D/Dt = U d/dx`. Each contact zone is swept
//!   from its entry (upstream edge, the relaxing free face meets the stator)
//!   to its exit (`p = 0`), switching stick/slip where the friction law says;
//!   free regions relax `u` and the compression by `exp(-t/theta)`. The layer
//!   state is made periodic around the domain.
//! * Generalized forces from the virtual power of the contact stresses:
//!   `Q_s,j = int s (-p chi_j + a tau chi_j')`,
//!   `Q_r,j = int s (p chi_j + b tau chi_j')`,
//!   `F_c = int s (p (w_r' - w_s') + tau (1 + b w_r''))`, so that
//!   `sum Q qdot + F_c c_dot = -int s (p R_N + tau V0)`, which (layer energy
//!   periodic) equals minus the slip and viscous losses.
//!
//! Zone edges and stick/slip transitions are roots of smooth functions
//! (trigonometric polynomials, times exponentials), located by a certified
//! forward search (quadratic bounds from the coefficient amplitudes, so no
//! root between samples is missed) and refined by safeguarded Newton.
//! Integrals use Gauss-Legendre rules on the exact subzones (sized for
//! ~1e-15), with the exponential transients of the slip subzones in closed
//! form; the smoothed law is integrated by Gauss collocation on the same
//! nodes, which keeps the discrete power balance exact.
//!
//! Per evaluation the solver does not allocate once its buffers have reached
//! their working size ([`ContactSolver`] owns the workspace,
//! [`ContactSolution`] the outputs; both are reused).
//!
//! # Modelling notes
//! * Entry of a viscous layer: the free face meets the stator with the
//!   compression it relaxed to (`~0`), but its rate jumps to `R_N`, so the
//!   pressure jumps to `k_N (eps_free + theta R_N) > 0` (the dashpot is hit
//!   at finite speed). The stick/slip decision at the entry therefore compares
//!   values for `theta > 0` (`|k_T (u + theta V0)|` against `mu_s p`) and the
//!   rates along the zone only for the elastic layer, where `p` and `tau`
//!   both start at zero. At the exit `p = 0` gives `eps = -theta R_N > 0`,
//!   which the free layer then relaxes (tangent to the penetration there).
//! * Elastic layer with `mu_s > mu_k`: at stick -> slip the shear drops
//!   instantly from `mu_s p/k_T` to `mu_k p/k_T`; the released energy
//!   `|U| s k_T (u1^2 - u2^2)/2` is booked as slip loss.
//! * Full contact in pure stick needs a zero-mean `V0` (rotor at rest); the
//!   shear is then fixed only up to a constant, chosen with zero mean (no net
//!   shear force from history). Otherwise the periodic shear is the root of
//!   `u_end(u0) - u0` (monotone), found by secant/Illinois, and the sweep is
//!   re-anchored at a slip -> stick transition so that the pattern and the
//!   start state are unambiguous.
//! * The smoothed law needs `theta > 0`: with an elastic layer its implicit
//!   slip rate is singular where `p -> 0`.
//! * The pure-slip law with `V0 = 0` everywhere has no friction direction:
//!   one subzone with `tau = 0`.
//!
//! # Use from a time integrator
//! Keep the accepted step's solution; for a trial state `clone_from` it into a
//! scratch solution and [`ContactSolver::solve`] into that (warm start from
//! the accepted one, no allocation). Compare [`ContactSolution::signature`]s;
//! on a change, locate the event on the [`indicators`] of the accepted
//! topology (positive while it holds, zero at the change; match them across
//! solutions with [`indicator_labels`]) by bisection or secant in time.

pub(crate) mod roots;
mod steady;
mod sweep;
mod topology;
mod trig;

use crate::friction::{FrictionError, FrictionLaw};
use crate::model::basis::FourierBasis;
use serde::{Deserialize, Serialize};

pub use steady::{
    bench_contact, solve_axial_offset, speed_torque_sweep, travelling_rate, zone_reports,
    AxialCondition, AxialOffsetResult, BenchReport, RigidRotorProblem, SpeedTorquePoint,
    SubzoneReport, TravellingWaveSetup, ZoneReport,
};
pub use sweep::ContactSolver;
pub use topology::{
    indicator_labels, indicators, IndicatorKind, IndicatorLabel, TopologySignature, ZonePattern,
};

/// Largest number of harmonics a field may carry.
pub const MAX_HARMONICS: usize = 128;
/// Largest number of contact zones per period.
pub const MAX_ZONES: usize = 48;
/// Largest number of stick/slip subzones in one zone.
pub const MAX_SUBZONES_PER_ZONE: usize = 16;

/// Physical parameters of the contact layer and the friction law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactParameters {
    /// Width `s` of the contact strip (m).
    pub strip_width_m: f64,
    /// Normal layer stiffness per area `k_N` (N/m^3).
    pub normal_stiffness_n_m3: f64,
    /// Shear layer stiffness per area `k_T` (N/m^3).
    pub shear_stiffness_n_m3: f64,
    /// Kelvin-Voigt relaxation time `theta` (s); 0 is an elastic layer.
    pub relaxation_time_s: f64,
    /// Stator surface offset `a = H/2` above the stator neutral axis (m).
    pub stator_surface_offset_m: f64,
    /// Layer face offset `b = h_c + h_r/2` below the rotor neutral axis (m).
    pub rotor_face_offset_m: f64,
    /// Friction law.
    pub friction: FrictionLaw,
}

impl ContactParameters {
    /// Checks every field; the error names the field and its allowed range.
    pub fn validate(&self) -> Result<(), ContactError> {
        let check = |ok: bool, field: &'static str, value: f64, allowed: &'static str| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(ContactError::InvalidParameter {
                    field,
                    value,
                    allowed,
                })
            }
        };
        check(
            self.strip_width_m > 0.0,
            "strip_width_m",
            self.strip_width_m,
            "finite, > 0",
        )?;
        check(
            self.normal_stiffness_n_m3 > 0.0,
            "normal_stiffness_n_m3",
            self.normal_stiffness_n_m3,
            "finite, > 0",
        )?;
        check(
            self.shear_stiffness_n_m3 > 0.0,
            "shear_stiffness_n_m3",
            self.shear_stiffness_n_m3,
            "finite, > 0",
        )?;
        check(
            self.relaxation_time_s >= 0.0,
            "relaxation_time_s",
            self.relaxation_time_s,
            "finite, >= 0",
        )?;
        check(
            self.stator_surface_offset_m >= 0.0,
            "stator_surface_offset_m",
            self.stator_surface_offset_m,
            "finite, >= 0",
        )?;
        check(
            self.rotor_face_offset_m >= 0.0,
            "rotor_face_offset_m",
            self.rotor_face_offset_m,
            "finite, >= 0",
        )?;
        self.friction.validate()?;
        if let FrictionLaw::Smoothed { .. } = self.friction {
            // With an elastic layer the implicit slip rate of the smoothed law is
            // singular where p -> 0 (zone edges): the law needs the viscous layer.
            check(
                self.relaxation_time_s > 0.0,
                "relaxation_time_s",
                self.relaxation_time_s,
                "> 0 with the smoothed friction law",
            )?;
        }
        Ok(())
    }

    /// USR60-like reference values (docs/model.md, "Strip width, radius, inertia"): `s = 1.98 mm`,
    /// `k_N = 4.04e13`, `k_T = 1.15e13 N/m^3`, `theta = 0.4 us`, `a = 3 mm`,
    /// `b = 1.6 mm`, Coulomb `mu = 0.2`.
    pub fn usr60_reference() -> Self {
        Self {
            strip_width_m: 1.98e-3,
            normal_stiffness_n_m3: 4.04e13,
            shear_stiffness_n_m3: 1.15e13,
            relaxation_time_s: 4e-7,
            stator_surface_offset_m: 3e-3,
            rotor_face_offset_m: 1.6e-3,
            friction: FrictionLaw::coulomb(0.2),
        }
    }
}

/// Numerical settings (defaults target ~1e-14 relative accuracy).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactOptions {
    /// Target absolute error of a Gauss rule for a unit-amplitude harmonic.
    pub quadrature_tolerance: f64,
    /// Largest Gauss-Legendre rule per panel (longer subzones get more panels).
    pub max_gauss_nodes: usize,
    /// Stages of the Gauss collocation used by the smoothed law.
    pub collocation_stages: usize,
    /// Smoothed law: bound on `h |defect|` per collocation panel (defect of
    /// the collocation polynomial at the panel end), relative to the shear
    /// scale `mu p_max / k_T`. The estimate is pessimistic: `1e-6` gives
    /// resultants to ~1e-10 relative (measured against `1e-14`).
    pub collocation_tolerance: f64,
    /// Smoothed law: quadrature tolerance of the collocation panels (their
    /// stages are also the quadrature nodes of the moments, so this bounds
    /// the panel length; the power balance stays exact whatever it is).
    pub collocation_quadrature_tolerance: f64,
    /// Root tolerance relative to the period `L`.
    pub root_tolerance: f64,
    /// Smallest uncertified search step, as a fraction of the wavelength of
    /// the highest harmonic present.
    pub min_search_step_fraction: f64,
    /// Largest number of periodicity passes / fixed-point sweeps.
    pub max_passes: usize,
    /// Relative tolerance on the periodic layer state.
    pub periodicity_tolerance: f64,
}

impl Default for ContactOptions {
    fn default() -> Self {
        Self {
            quadrature_tolerance: 1e-15,
            max_gauss_nodes: 24,
            collocation_stages: 8,
            collocation_tolerance: 1e-6,
            collocation_quadrature_tolerance: 1e-13,
            root_tolerance: 1e-14,
            min_search_step_fraction: 1.0 / 32.0,
            max_passes: 60,
            periodicity_tolerance: 1e-14,
        }
    }
}

/// Instantaneous fields and speeds for one evaluation.
#[derive(Debug, Clone, Copy)]
pub struct ContactInputs<'a> {
    pub stator_basis: &'a FourierBasis,
    pub rotor_basis: &'a FourierBasis,
    /// Stator modal coordinates (m).
    pub stator_q_m: &'a [f64],
    /// Stator modal velocities (m/s).
    pub stator_qdot_m_s: &'a [f64],
    /// Rotor modal coordinates (m), including the constant (axial) mode.
    pub rotor_q_m: &'a [f64],
    /// Rotor modal velocities (m/s).
    pub rotor_qdot_m_s: &'a [f64],
    /// Rotor rigid-body speed `c_dot` along `x` (m/s).
    pub rotor_speed_m_s: f64,
    /// Wave speed `v_w` (m/s, signed, `> 0` for a wave travelling to `+x`).
    pub wave_speed_m_s: f64,
    /// Precompression `delta0` (m).
    pub precompression_m: f64,
}

/// Errors of the contact solver.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContactError {
    #[error("contact parameter `{field}` = {value} is out of range: allowed {allowed}")]
    InvalidParameter {
        field: &'static str,
        value: f64,
        allowed: &'static str,
    },
    #[error(transparent)]
    Friction(#[from] FrictionError),
    #[error("`{what}` has length {got}, expected {expected}")]
    DimensionMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("stator and rotor bases have different lengths ({stator_m} m, {rotor_m} m)")]
    LengthMismatch { stator_m: f64, rotor_m: f64 },
    #[error("{harmonics} harmonics exceed the solver capacity of {capacity}")]
    TooManyHarmonics { harmonics: usize, capacity: usize },
    #[error("layer material does not move relative to the wave (c_dot - v_w = {relative_speed_m_s} m/s): the steady sweep is undefined")]
    NoRelativeTransport { relative_speed_m_s: f64 },
    #[error("capacity exceeded: more than {capacity} {what}")]
    CapacityExceeded { what: &'static str, capacity: usize },
    #[error("{what} did not converge")]
    NotConverged { what: &'static str },
    #[error("{what}")]
    NoBracket { what: &'static str },
    #[error("input value `{what}` is not finite")]
    NonFinite { what: &'static str },
}

/// Tangential state of a subzone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SubzoneKind {
    /// No relative slip, `Du/Dt = V0`.
    #[default]
    Stick,
    /// Slipping, friction on the rotor along `+x` (`tau > 0`).
    SlipPositive,
    /// Slipping, friction on the rotor along `-x`.
    SlipNegative,
    /// Smoothed friction law (no stick/slip switch).
    Smooth,
}

impl SubzoneKind {
    /// Slip subzone whose friction on the rotor has the sign of `sigma`.
    pub fn slip(sigma: f64) -> Self {
        if sigma > 0.0 {
            SubzoneKind::SlipPositive
        } else {
            SubzoneKind::SlipNegative
        }
    }
}

/// State of the layer at a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LayerState {
    Free,
    Stick,
    SlipPositive,
    SlipNegative,
    Smooth,
}

impl From<SubzoneKind> for LayerState {
    fn from(k: SubzoneKind) -> Self {
        match k {
            SubzoneKind::Stick => LayerState::Stick,
            SubzoneKind::SlipPositive => LayerState::SlipPositive,
            SubzoneKind::SlipNegative => LayerState::SlipNegative,
            SubzoneKind::Smooth => LayerState::Smooth,
        }
    }
}

/// Which function a search (and its extremum hint) works on.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) enum SearchFn {
    /// `G = ec0 exp(-(xi - xi0)/ell) - eps` (free region, `G > 0`).
    Free { x0: f64, xi0: f64, ec0: f64 },
    /// `G = P` (contact zone, pressure).
    Pressure { x0: f64 },
    /// `G = mu_s p - |tau_stick|`.
    Stick {
        x0: f64,
        xi_a: f64,
        u_a: f64,
        ia_a: f64,
    },
    /// `G = sigma g` (Coulomb slip).
    Slip {
        x0: f64,
        xi_a: f64,
        sigma: f64,
        c: f64,
    },
    /// `G = sigma V0` (pure-slip law).
    SlipLaw { x0: f64, sigma: f64 },
    #[default]
    None,
}

/// Extremum hint left by a search: the bracket of the lowest interior local
/// minimum of its function (refined lazily by [`indicators`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Hint {
    pub f: SearchFn,
    pub has_min: bool,
    pub lo: f64,
    pub hi: f64,
    pub min_sample: f64,
    pub max_sample: f64,
}

/// One stick/slip subzone of a contact zone.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Subzone {
    pub kind: SubzoneKind,
    /// Upstream end (where material enters), wrapped to `[0, L)` (m).
    pub start_x_m: f64,
    /// Downstream end, wrapped (m).
    pub end_x_m: f64,
    /// Distance of the upstream end from the zone entry (m).
    pub start_offset_m: f64,
    pub length_m: f64,
    /// Layer shear displacement at the upstream and downstream ends (m).
    pub start_shear_m: f64,
    pub end_shear_m: f64,
    /// Stick: `Ia(x_a)`; slip: transient amplitude `C`; smoothed: first panel.
    #[serde(skip)]
    pub(crate) aux: f64,
    #[serde(skip)]
    pub(crate) panel_count: usize,
    /// Friction direction of a slip subzone (+1, -1, or 0 without any
    /// relative surface motion).
    #[serde(skip)]
    pub(crate) sigma: f64,
    #[serde(skip)]
    pub(crate) hint: Hint,
}

/// A contact zone (material enters at `entry_x_m`, leaves at `exit_x_m`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ContactZone {
    /// Upstream edge, wrapped to `[0, L)` (m). For full contact: the sweep start.
    pub entry_x_m: f64,
    /// Downstream edge, wrapped (m).
    pub exit_x_m: f64,
    pub length_m: f64,
    /// Layer compression and shear entering and leaving (m).
    pub entry_compression_m: f64,
    pub entry_shear_m: f64,
    pub exit_compression_m: f64,
    pub exit_shear_m: f64,
    /// Coulomb: `mu_s p - |tau_stick|` at the entry (Pa), or its rate along
    /// the zone for the elastic layer (Pa/m); `> 0` means the zone starts in stick.
    pub entry_stick_margin: f64,
    pub first_subzone: usize,
    pub subzone_count: usize,
    #[serde(skip)]
    pub(crate) hint: Hint,
}

/// The free region after a zone, up to the next zone's entry.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct FreeRegion {
    pub start_x_m: f64,
    pub end_x_m: f64,
    pub length_m: f64,
    pub start_compression_m: f64,
    pub start_shear_m: f64,
    pub end_compression_m: f64,
    pub end_shear_m: f64,
    #[serde(skip)]
    pub(crate) hints: [Hint; 2],
}

/// Collocation panel of the smoothed law.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct SmoothPanel {
    pub xi0: f64,
    pub h: f64,
    pub u0: f64,
    pub values_at: usize,
}

/// Scalar results of one evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ContactSummary {
    /// `N = int s p` (N).
    pub normal_resultant_n: f64,
    /// `T = int s tau` (N, on the rotor along `+x`).
    pub tangential_resultant_n: f64,
    /// Generalized force on the rotor rigid-body coordinate `c` (N).
    pub rotor_rigid_force_n: f64,
    /// `int s tau g` (W), plus the instantaneous slips of an elastic layer.
    pub slip_loss_w: f64,
    /// `int s theta (k_N R_N^2 + k_T (Du/Dt)^2)` over the zones (W).
    pub viscous_loss_zone_w: f64,
    /// Relaxation losses of the free layer between zones (W).
    pub viscous_loss_free_w: f64,
    /// `sum Q_s qdot_s + sum Q_r qdot_r + F_c c_dot` (W); equals minus the losses.
    pub mechanical_power_w: f64,
    /// Contact length / `L`.
    pub contact_fraction: f64,
    /// Stick length / contact length (0 without contact).
    pub stick_fraction: f64,
    pub zone_count: usize,
    pub full_contact: bool,
    /// `c_dot - v_w` (m/s).
    pub relative_speed_m_s: f64,
    /// Sweeps used (periodicity passes or fixed-point iterations).
    pub passes: usize,
    /// Quadrature / collocation nodes evaluated.
    pub quadrature_nodes: usize,
    /// Search-function evaluations.
    pub probes: usize,
    /// Newton iterations of the smoothed-law collocation.
    pub newton_iterations: usize,
    /// Whether this evaluation was warm-started from the previous solution.
    pub warm_started: bool,
}

/// Stresses and layer state at one point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PointStresses {
    pub pressure_pa: f64,
    pub shear_stress_pa: f64,
    /// Layer shear displacement `u` (m).
    pub shear_displacement_m: f64,
    /// True relative slip speed `g = V0 - Du/Dt` (m/s).
    pub slip_speed_m_s: f64,
    /// Layer compression (m).
    pub compression_m: f64,
    pub state: LayerState,
}

/// Geometry, parameters and bounds of one evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Frame {
    pub length: f64,
    pub k: f64,
    /// `sign(U)`: downstream direction.
    pub dir: f64,
    /// `|U|`.
    pub speed: f64,
    /// `U = c_dot - v_w`.
    pub rel: f64,
    pub theta: f64,
    /// Relaxation length `theta |U|` (m).
    pub ell: f64,
    pub kn: f64,
    pub kt: f64,
    pub width: f64,
    pub a_off: f64,
    pub b_off: f64,
    pub mu_s: f64,
    pub mu_k: f64,
    pub law: Law,
    /// Highest harmonic present in the fields.
    pub n: usize,
    /// Harmonics of the moment vectors (max of stator and rotor bases).
    pub nb: usize,
    pub ns: usize,
    pub nr: usize,
    pub v00: f64,
    pub c_dot: f64,
    pub m2_eps: f64,
    pub m2_pres: f64,
    pub m2_v0: f64,
    pub m2_stick: f64,
    pub m2_slip_pos: f64,
    pub m2_slip_neg: f64,
    pub p_scale: f64,
    pub u_scale: f64,
    pub eps_scale: f64,
    pub smooth: (f64, f64, f64),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) enum Law {
    #[default]
    Coulomb,
    Smoothed,
    Slip,
}

/// Trigonometric polynomials of one evaluation (length `2 nmax + 1`).
#[derive(Debug, Default)]
pub(crate) struct Polys {
    /// `eps = delta0 + w_s - w_r`.
    pub eps: Vec<f64>,
    /// `R_N`.
    pub rate: Vec<f64>,
    /// `P = k_N (eps + theta R_N)`.
    pub pres: Vec<f64>,
    /// `V0`.
    pub v0: Vec<f64>,
    /// Antiderivative of the harmonic part of `V0`.
    pub v0_anti: Vec<f64>,
    /// `k_T (v0_anti / U + theta V0)` (stick stress without the linear part).
    pub stick_var: Vec<f64>,
    /// Particular slip solution for `mu sigma = 1`.
    pub up: Vec<f64>,
    /// `rhat = U up'`.
    pub rhat: Vec<f64>,
    /// `w_r' - w_s'`.
    pub wdiff_d1: Vec<f64>,
    /// `w_r''`.
    pub wr_d2: Vec<f64>,
    /// Scratch for bounds.
    pub scratch: Vec<f64>,
}

impl Clone for Polys {
    fn clone(&self) -> Self {
        let mut p = Polys::default();
        p.clone_from(self);
        p
    }

    /// Reuses the buffers (no allocation once sized).
    fn clone_from(&mut self, o: &Self) {
        self.eps.clone_from(&o.eps);
        self.rate.clone_from(&o.rate);
        self.pres.clone_from(&o.pres);
        self.v0.clone_from(&o.v0);
        self.v0_anti.clone_from(&o.v0_anti);
        self.stick_var.clone_from(&o.stick_var);
        self.up.clone_from(&o.up);
        self.rhat.clone_from(&o.rhat);
        self.wdiff_d1.clone_from(&o.wdiff_d1);
        self.wr_d2.clone_from(&o.wr_d2);
        self.scratch.clone_from(&o.scratch);
    }
}

impl Polys {
    fn with_len(len: usize) -> Self {
        let v = || vec![0.0; len];
        Self {
            eps: v(),
            rate: v(),
            pres: v(),
            v0: v(),
            v0_anti: v(),
            stick_var: v(),
            up: v(),
            rhat: v(),
            wdiff_d1: v(),
            wr_d2: v(),
            scratch: v(),
        }
    }
}

/// Where the periodic sweep starts (warm-start data).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct SweepStart {
    pub x: f64,
    pub compression: f64,
    pub shear: f64,
    pub full: bool,
}

/// Zones, subzones, free regions and collocation panels of one solution.
#[derive(Debug, Default)]
pub(crate) struct Topo {
    pub zones: Vec<ContactZone>,
    pub subzones: Vec<Subzone>,
    pub free: Vec<FreeRegion>,
    pub panels: Vec<SmoothPanel>,
    pub panel_values: Vec<f64>,
}

impl Clone for Topo {
    fn clone(&self) -> Self {
        let mut t = Topo::default();
        t.clone_from(self);
        t
    }

    fn clone_from(&mut self, o: &Self) {
        self.zones.clone_from(&o.zones);
        self.subzones.clone_from(&o.subzones);
        self.free.clone_from(&o.free);
        self.panels.clone_from(&o.panels);
        self.panel_values.clone_from(&o.panel_values);
    }
}

impl Topo {
    pub fn clear(&mut self) {
        self.zones.clear();
        self.subzones.clear();
        self.free.clear();
        self.panels.clear();
        self.panel_values.clear();
    }
}

/// Result of one evaluation; reusable buffers, also the warm start of the
/// next. `clone_from` reuses the buffers (no allocation once sized), so an
/// integrator can copy an accepted solution into a trial one cheaply.
#[derive(Debug, Default)]
pub struct ContactSolution {
    pub(crate) frame: Frame,
    pub(crate) polys: Polys,
    pub(crate) topo: Topo,
    pub(crate) stator_forces: Vec<f64>,
    pub(crate) rotor_forces: Vec<f64>,
    pub(crate) summary: ContactSummary,
    pub(crate) start: SweepStart,
    pub(crate) valid: bool,
    /// Collocation nodes and barycentric weights (for interpolation).
    pub(crate) colloc_c: Vec<f64>,
    pub(crate) colloc_bary: Vec<f64>,
}

impl Clone for ContactSolution {
    fn clone(&self) -> Self {
        let mut c = ContactSolution::default();
        c.clone_from(self);
        c
    }

    fn clone_from(&mut self, o: &Self) {
        self.frame = o.frame;
        self.polys.clone_from(&o.polys);
        self.topo.clone_from(&o.topo);
        self.stator_forces.clone_from(&o.stator_forces);
        self.rotor_forces.clone_from(&o.rotor_forces);
        self.summary = o.summary;
        self.start = o.start;
        self.valid = o.valid;
        self.colloc_c.clone_from(&o.colloc_c);
        self.colloc_bary.clone_from(&o.colloc_bary);
    }
}

impl ContactSolution {
    /// Empty solution with buffers for fields of up to `max_harmonics`.
    pub fn new(max_harmonics: usize) -> Self {
        let len = 2 * max_harmonics + 1;
        Self {
            polys: Polys::with_len(len),
            topo: Topo {
                zones: Vec::with_capacity(MAX_ZONES),
                subzones: Vec::with_capacity(MAX_ZONES * 4),
                free: Vec::with_capacity(MAX_ZONES),
                panels: Vec::with_capacity(64),
                panel_values: Vec::with_capacity(512),
            },
            stator_forces: Vec::with_capacity(len),
            rotor_forces: Vec::with_capacity(len),
            ..Default::default()
        }
    }

    /// Whether this holds a solved state.
    pub fn is_valid(&self) -> bool {
        self.valid
    }

    /// Forgets the warm start (the next solve is cold).
    pub fn invalidate(&mut self) {
        self.valid = false;
    }

    pub fn summary(&self) -> &ContactSummary {
        &self.summary
    }

    /// Generalized contact forces on the stator coordinates (N).
    pub fn stator_forces(&self) -> &[f64] {
        &self.stator_forces
    }

    /// Generalized contact forces on the rotor flexural coordinates (N).
    pub fn rotor_forces(&self) -> &[f64] {
        &self.rotor_forces
    }

    /// Generalized force on the rotor rigid-body coordinate (N).
    pub fn rotor_rigid_force(&self) -> f64 {
        self.summary.rotor_rigid_force_n
    }

    pub fn normal_resultant(&self) -> f64 {
        self.summary.normal_resultant_n
    }

    pub fn tangential_resultant(&self) -> f64 {
        self.summary.tangential_resultant_n
    }

    /// Zones in sweep (material) order.
    pub fn zones(&self) -> &[ContactZone] {
        &self.topo.zones
    }

    /// Subzones of a zone, from its entry downstream.
    pub fn subzones_of(&self, zone: &ContactZone) -> &[Subzone] {
        &self.topo.subzones[zone.first_subzone..zone.first_subzone + zone.subzone_count]
    }

    /// All subzones (zones index into this).
    pub fn subzones(&self) -> &[Subzone] {
        &self.topo.subzones
    }

    /// Free regions; region `i` follows zone `i`.
    pub fn free_regions(&self) -> &[FreeRegion] {
        &self.topo.free
    }

    pub fn is_full_contact(&self) -> bool {
        self.summary.full_contact
    }

    /// Downstream direction `sign(c_dot - v_w)` (+1 or -1).
    pub fn downstream_direction(&self) -> f64 {
        self.frame.dir
    }

    /// Period length `L` (m).
    pub fn length_m(&self) -> f64 {
        self.frame.length
    }

    /// Topology of this solution.
    pub fn signature(&self) -> TopologySignature {
        topology::signature(self)
    }

    /// Pressure, shear stress, shear displacement, slip speed and state at
    /// lab position `x_m` (any real; wrapped), from the stored solution.
    pub fn stresses_at(&self, x_m: f64) -> PointStresses {
        sweep::stresses_at(self, x_m)
    }
}
