//! Linear stability of a steady travelling state:
//! Floquet multipliers of the transient's material-point model about it.
//!
//! # Why a map, not a Jacobian
//! The wave-frame steady state is an equilibrium of the continuum, but the
//! transient carries the layer as `P` material points on the rotor: in the
//! frame of the wave they drift through the zones at `v_w - c_dot`, so the
//! discrete motor is periodic there, not steady. After
//! `T = m Delta / |v_w - c_dot|` (`Delta = L / P`, `m` point shifts) the
//! lattice looks as it did with every point moved `m` places. The map
//! `P(z)`: integrate the transient's right-hand side from `z` (lab time 0,
//! drive phase 0) to `T`, turn every harmonic pair of both bodies back by
//! the wave's phase `s j Omega T / n`, renumber the points by `m`, and
//! subtract the rotor's nominal travel `c_dot* T`. Because the drive is a
//! pure travelling wave and the ring is uniform, `P` does not depend on when
//! it is applied: the steady motion is a fixed point of it, and the
//! eigenvalues `mu` of its derivative are the Floquet multipliers. A mode
//! grows at `ln|mu| / T` (1/s); in the wave frame it turns at
//! `arg(mu) / (2 pi T)` (Hz), which in the lab is that plus or minus
//! `j Omega / (2 pi n)` for harmonic `j` (forward or backward travelling).
//!
//! # Numerics
//! * The state is the transient's without its energy accumulators (they
//!   integrate powers and feed nothing back): both bodies' coordinates and
//!   velocities, the rotor position and speed, the points' shear.
//! * The fixed point: the steady fields at lab time 0, the points' shear
//!   from zero, integrated over `settle_shifts` shifts (the points forget
//!   their start within one pass through a wavelength: they relax freely for
//!   ~50 `theta` between zones). The remaining residual `|P(z) - z|` (the
//!   steady state is the continuum's, the points' orbit differs from it at
//!   the order of the point spacing) is reported.
//! * The derivative: central differences, one column per state component,
//!   each run with the same fixed steps ([`FixedStepper`]), so the
//!   differences are smooth in the perturbation. Eigenvalues: nalgebra's
//!   real Schur form; eigenvectors of the reported modes by inverse
//!   iteration in complex arithmetic.
//! * One multiplier is 1 exactly on the orbit: the motion along it (a time
//!   shift, which moves the lattice against the pattern). It is identified
//!   by its eigenvector's alignment with the orbit's tangent and reported
//!   apart, as a check.
//! * Smooth friction only: the switched Coulomb law has no derivative at its
//!   switches.

use std::f64::consts::PI;

use nalgebra::{Complex, DMatrix, DVector};
use serde::Serialize;

use super::SteadyState;
use crate::integrate::{FixedStepper, OdeSystem};
use crate::model::{FourierBasis, Model};
use crate::sim::drive::{DriveWaveform, Excitation, Signal};
use crate::sim::layer::TransientFriction;
use crate::sim::system::{transient_friction, Layout};
use crate::sim::{Load, MotorSystem};

/// The Floquet map's layer: the cell averages, whose right-hand side is
/// smooth without events (its fixed steps locate none).
const FLOQUET_LAYER_PRESSURE: crate::scenario::LayerPressure = crate::scenario::LayerPressure::Cell;

/// Largest orbit residual for a trusted verdict. Measured: 5.8e-4 at the
/// 41 kHz operating point (the Floquet rate within 0.8 % of the transient's);
/// 4.8e-2 at 43.8 kHz, 57 % contact, where a layer-dominated mode appears
/// at 1e4 1/s that the transient, seeded the same way, does not show.
pub const ORBIT_RESIDUAL_LIMIT: f64 = 1e-2;

/// Growing modes whose stator, rotor and rigid-rotor parts together are
/// below this share are reported apart and left out of the verdict.
/// Measured: at 43.8 kHz, 400 V, 0.1 N m (57 % contact) one such mode grows
/// at 8060 1/s (100 % layer, 0.1 % structure), while the transient started
/// on that state with every harmonic seeded at 1 pm shows no growing
/// harmonic over 4 ms (it would have grown by e^32). Not yet explained: a
/// point's shear perturbation cannot grow without stress, and stress moves
/// the structure (docs/steady.md).
pub const LAYER_ONLY_SHARE: f64 = 1e-2;

/// Rigid share above which a multiplier of 1 is the rotor angle's neutral
/// mode (under a prescribed speed), not a growing or decaying one.
pub const RIGID_NEUTRAL_SHARE: f64 = 0.99;

/// Multipliers closer to 1 than this count as 1 when the orbit's neutral is
/// chosen. The neutral's own error is the map's truncation error: 4.7e-7 at
/// 8 Dormand-Prince steps per shift at 41 kHz, 1.9e-8 at 16; a growing mode
/// on a saddle branch sits at 1e-3 to 1e-2 from 1 (2000-3000 1/s over a map).
pub const NEUTRAL_TIE: f64 = 1e-6;

/// How the map and its derivative are computed.
#[derive(Debug, Clone, Copy)]
pub struct StabilityOptions {
    /// Layer material points (default: the transient's, 64 per wavelength).
    pub layer_points: Option<usize>,
    /// Point shifts per map (`m`).
    pub shifts: usize,
    /// Fixed Dormand-Prince steps per point shift.
    pub steps_per_shift: usize,
    /// Shifts integrated from the steady fields before the map is taken
    /// (default: one pass of every point through a wavelength and a half).
    pub settle_shifts: Option<usize>,
    /// Central-difference step, relative to each component's scale.
    pub relative_perturbation: f64,
    /// Modes reported (largest growth first).
    pub reported_modes: usize,
    /// Fixed-step scheme of the map: `Dopri5` (default; its neutral
    /// multiplier converges at the method's order: 4.7e-7 -> 1.9e-8 from 8
    /// to 16 steps per shift at 41 kHz) or `Ark548`, each point's shear
    /// implicit, for layers stiff enough to bound an explicit step (at the
    /// preset it gives the same rates, but its neutral multiplier does not
    /// converge below ~1e-7: 8.5e-8 -> 1.8e-7).
    pub scheme: crate::integrate::Method,
}

impl Default for StabilityOptions {
    fn default() -> Self {
        Self {
            layer_points: None,
            shifts: 1,
            steps_per_shift: 8,
            settle_shifts: None,
            relative_perturbation: 1e-6,
            reported_modes: 8,
            scheme: crate::integrate::Method::Dopri5,
        }
    }
}

/// A body's largest harmonic in a mode.
#[derive(Debug, Clone, Serialize)]
pub struct HarmonicPart {
    pub harmonic: usize,
    /// Its share of the mode (displacement-equivalent squared amplitude).
    pub share: f64,
    /// Lab frequency (Hz) and travel of that harmonic's part: `forward`
    /// (to +x), `backward`, or `standing` (the constant mode).
    pub lab_frequency_hz: f64,
    pub travel: &'static str,
}

/// One Floquet mode (one of each complex-conjugate pair).
#[derive(Debug, Clone, Serialize)]
pub struct FloquetMode {
    pub multiplier_re: f64,
    pub multiplier_im: f64,
    /// `ln|mu| / T` (1/s): positive grows.
    pub growth_rate_per_s: f64,
    /// `arg(mu) / (2 pi T)` (Hz, in `[0, 1/(2T)]`).
    pub wave_frame_frequency_hz: f64,
    /// Where the mode lives (its largest share): `stator`, `rotor`, `layer`
    /// (the points' shear) or `rigid` (rotor position and speed).
    pub body: &'static str,
    /// The stator's and the rotor's largest harmonic.
    pub stator_part: HarmonicPart,
    pub rotor_part: HarmonicPart,
    /// Shares of stator, rotor, layer points, rigid rotor.
    pub stator_share: f64,
    pub rotor_share: f64,
    pub layer_share: f64,
    pub rigid_share: f64,
}

/// A real multiplier near 1 considered for the orbit's neutral.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct NeutralCandidateReport {
    pub multiplier: f64,
    pub alignment: f64,
}

/// The stability of one steady state.
#[derive(Debug, Clone, Serialize)]
pub struct StabilityReport {
    /// No mode grows (the orbit's own neutral mode aside).
    pub stable: bool,
    pub layer_points: usize,
    pub shifts: usize,
    pub map_time_s: f64,
    pub state_dimension: usize,
    /// `|P(z) - z|`, scaled, largest component: how far the linearization
    /// point is from the discrete motor's periodic motion.
    pub orbit_residual: f64,
    /// Whether the linearization point is near the orbit
    /// (`orbit_residual < ORBIT_RESIDUAL_LIMIT`); otherwise the verdict is
    /// not to be trusted.
    pub reliable: bool,
    /// The multiplier of the motion along the orbit (1 on the orbit).
    pub neutral_multiplier: f64,
    /// Alignment of its eigenvector with the orbit's tangent (1: parallel).
    pub neutral_alignment: f64,
    /// Every real multiplier near 1 it was chosen from, with its alignment.
    pub neutral_candidates: Vec<NeutralCandidateReport>,
    /// Growing modes living in the layer points alone (structure share
    /// below [`LAYER_ONLY_SHARE`]), not counted in `stable`.
    pub layer_only_modes: Vec<FloquetMode>,
    /// The largest growth rate of the other modes (1/s).
    pub largest_growth_rate_per_s: f64,
    pub modes: Vec<FloquetMode>,
    /// Points free over the whole map (left out of the eigenproblem) and
    /// the mean modulus of their decay over the map (`e^{-T/theta}`).
    pub free_points: usize,
    pub free_point_multiplier: f64,
    /// Every multiplier of the motor's block `(re, im)`, the conjugates included.
    #[serde(skip)]
    pub multipliers: Vec<(f64, f64)>,
    /// Fixed steps per map.
    pub steps_per_map: usize,
    pub rhs_evaluations: u64,
    pub wall_s: f64,
}

/// The map `P` and what it needs.
struct FloquetMap<'m> {
    system: MotorSystem<'m>,
    layout: Layout,
    stepper: FixedStepper,
    /// Floquet state dimension (the transient's without accumulators).
    n: usize,
    full: Vec<f64>,
    /// Drive angular frequency (rad/s); harmonic `j` turns at `s j omega / n`.
    omega: f64,
    direction: f64,
    n_op: usize,
    rotor_speed_m_s: f64,
    /// Renumbering direction: `+1` when the wave outruns the rotor.
    drift_sign: isize,
}

impl FloquetMap<'_> {
    /// `z <- P(z)` over `shifts` shifts (`time` the integration time).
    fn apply(&mut self, z: &mut [f64], shifts: usize, time: f64, steps: usize) {
        let n = self.n;
        self.full[..n].copy_from_slice(z);
        self.full[n..].fill(0.0);
        self.forget_warm_starts();
        self.stepper
            .advance(&mut self.system, 0.0, time, steps, &mut self.full);
        z.copy_from_slice(&self.full[..n]);
        self.to_base_frame(z, shifts, time);
    }

    /// The smoothed law's slip solve starts from each point's previous rate:
    /// cleared, every map is a function of its start alone (to the last bit,
    /// whichever map and thread computes it, in whatever order).
    fn forget_warm_starts(&mut self) {
        self.system.ws.point_rate_m_s.fill(0.0);
    }

    /// [`FloquetMap::apply`], marking in `touched` every point in contact at
    /// any stage of any step.
    fn apply_tracking_contact(
        &mut self,
        z: &mut [f64],
        shifts: usize,
        time: f64,
        steps: usize,
        touched: &mut [bool],
    ) {
        let n = self.n;
        self.full[..n].copy_from_slice(z);
        self.full[n..].fill(0.0);
        self.forget_warm_starts();
        let mut tracked = ContactTracking {
            system: &mut self.system,
            touched,
        };
        self.stepper
            .advance(&mut tracked, 0.0, time, steps, &mut self.full);
        z.copy_from_slice(&self.full[..n]);
        self.to_base_frame(z, shifts, time);
    }

    /// Turns every harmonic pair of both bodies by `sign` times the wave's
    /// phase over `time`: `(a + i b) e^{sign i phi}`.
    fn turn_harmonics(&self, z: &mut [f64], time: f64, sign: f64) {
        let l = &self.layout;
        for (range, dim) in [
            (l.qs(), l.ns),
            (l.qr(), l.nr),
            (l.vs(), l.ns),
            (l.vr(), l.nr),
        ] {
            let o = range.start;
            for j in 1..=(dim - 1) / 2 {
                let phi = sign * self.direction * j as f64 * self.omega * time / self.n_op as f64;
                let (sn, cs) = phi.sin_cos();
                let (ic, is) = (
                    o + FourierBasis::cos_index(j),
                    o + FourierBasis::sin_index(j),
                );
                let (a, b) = (z[ic], z[is]);
                z[ic] = a * cs - b * sn;
                z[is] = a * sn + b * cs;
            }
        }
    }

    /// Integrates the points' shear over `shifts` shifts along the steady
    /// motion itself: after every step the structure and the rigid rotor
    /// are put back on the stationary pattern's lab trajectory, so the
    /// points' start from zero shear does not kick the structure (whose
    /// response would decay only over milliseconds).
    fn settle_points(
        &mut self,
        z: &mut [f64],
        shifts: usize,
        shift_time: f64,
        steps_per_shift: usize,
    ) {
        let n = self.n;
        let l = self.layout;
        let base: Vec<f64> = z.to_vec();
        self.full[..n].copy_from_slice(z);
        self.full[n..].fill(0.0);
        let steps = shifts * steps_per_shift;
        let time = shifts as f64 * shift_time;
        let h = time / steps.max(1) as f64;
        let mut on_pattern = base.clone();
        for i in 0..steps {
            let (t0, t1) = (i as f64 * h, (i + 1) as f64 * h);
            self.stepper
                .advance(&mut self.system, t0, t1, 1, &mut self.full);
            on_pattern.copy_from_slice(&base);
            self.turn_harmonics(&mut on_pattern, t1, 1.0);
            for r in [l.qs(), l.qr(), l.vs(), l.vr()] {
                self.full[r.clone()].copy_from_slice(&on_pattern[r]);
            }
            self.full[l.c()] = base[l.c()] + self.rotor_speed_m_s * t1;
            self.full[l.cd()] = base[l.cd()];
        }
        z.copy_from_slice(&self.full[..n]);
        self.to_base_frame(z, shifts, time);
    }

    /// Turns the harmonics back by the wave's travel over `time`, renumbers
    /// the points by `shifts` and removes the rotor's nominal travel.
    fn to_base_frame(&self, z: &mut [f64], shifts: usize, time: f64) {
        let l = &self.layout;
        self.turn_harmonics(z, time, -1.0);
        z[l.c()] -= self.rotor_speed_m_s * time;
        let p = l.points;
        if p > 0 && shifts > 0 {
            let s = l.shear().start;
            let old: Vec<f64> = z[s..s + p].to_vec();
            let m = shifts as isize * self.drift_sign;
            for k in 0..p {
                let from = (k as isize + m).rem_euclid(p as isize) as usize;
                z[s + k] = old[from];
            }
        }
    }
}

/// The motor system, recording which layer points each evaluation finds
/// in contact.
struct ContactTracking<'a, 'm> {
    system: &'a mut MotorSystem<'m>,
    touched: &'a mut [bool],
}

impl OdeSystem for ContactTracking<'_, '_> {
    fn dim(&self) -> usize {
        self.system.dim()
    }

    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) {
        self.system.rhs(t, y, dydt);
        self.mark();
    }

    fn implicit_components(&self) -> std::ops::Range<usize> {
        self.system.implicit_components()
    }

    fn rhs_implicit(&mut self, t: f64, y: &[f64], gamma_h: f64, dydt: &mut [f64]) {
        self.system.rhs_implicit(t, y, gamma_h, dydt);
        self.mark();
    }
}

impl ContactTracking<'_, '_> {
    fn mark(&mut self) {
        for (t, &state) in self.touched.iter_mut().zip(&self.system.ws.point_state) {
            *t |= state != 0;
        }
    }
}

fn scales(
    layout: &Layout,
    z: &[f64],
    amplitude_m: f64,
    omega: f64,
    spacing_m: f64,
    drift_m_s: f64,
) -> Vec<f64> {
    let mut s = vec![0.0; layout.dim() - crate::sim::system::ENERGY_NAMES.len()];
    let a = amplitude_m.max(1e-9);
    for i in layout.qs().chain(layout.qr()) {
        s[i] = a;
    }
    for i in layout.vs().chain(layout.vr()) {
        s[i] = a * omega;
    }
    s[layout.c()] = spacing_m;
    s[layout.cd()] = drift_m_s.abs().max(a * omega) * 1e-3;
    let shear_max = z[layout.shear()]
        .iter()
        .fold(0.0_f64, |m, v| m.max(v.abs()));
    for i in layout.shear() {
        s[i] = shear_max.max(1e-3 * a);
    }
    s
}

/// Errors of the stability analysis.
#[derive(Debug, thiserror::Error)]
pub enum StabilityError {
    #[error("stability: {0}")]
    Input(String),
}

/// What every map is built from: the operating point's drive and load, the
/// layer's points and the speeds of the wave frame.
struct MapSpec<'m> {
    model: &'m Model,
    excitation: Excitation,
    load: Load,
    friction: TransientFriction,
    preload_n: f64,
    points: usize,
    layout: Layout,
    scheme: crate::integrate::Method,
    /// Floquet state dimension (the transient's without accumulators).
    n: usize,
    /// Point spacing (m) and the time the points take to drift by one (s).
    spacing_m: f64,
    shift_time_s: f64,
    /// `v_w - c_dot` (m/s): the points' drift through the zones.
    drift_m_s: f64,
    /// Drive angular frequency (rad/s).
    omega: f64,
    direction: f64,
    n_op: usize,
    rotor_speed_m_s: f64,
}

impl<'m> MapSpec<'m> {
    /// Checks the friction law and the options, and lays out the state.
    fn new(
        model: &'m Model,
        state: &SteadyState,
        options: &StabilityOptions,
    ) -> Result<Self, StabilityError> {
        let friction = transient_friction(&model.scenario)
            .map_err(|e| StabilityError::Input(e.to_string()))?;
        if matches!(friction, TransientFriction::CoulombSwitched { .. }) {
            return Err(StabilityError::Input(
                "friction.law = coulomb: the switched law has no derivative at its stick/slip switches; use law = \"smoothed\" for the stability of its steady states".into(),
            ));
        }
        if options.shifts == 0 || options.steps_per_shift == 0 {
            return Err(StabilityError::Input(format!(
                "shifts = {}, steps_per_shift = {}: both must be at least 1",
                options.shifts, options.steps_per_shift
            )));
        }
        let op = &state.point;
        let points = options
            .layer_points
            .unwrap_or(crate::sim::RunOptions::from_model(model).layer_points);
        let excitation = Excitation {
            frequency_hz: Signal::constant(op.frequency_hz),
            voltage_a_v: Signal::constant(op.voltage_a_v),
            voltage_b_v: Signal::constant(op.voltage_b_v),
            phase_deg: Signal::constant(op.phase_deg),
            start_phase_rad: 0.0,
            waveform: DriveWaveform::Sine,
        };
        let load = match op.load {
            super::SteadyLoad::Speed { speed_rpm } => Load::Speed(Signal::constant(speed_rpm)),
            super::SteadyLoad::Torque { torque_nm } => Load::Torque(Signal::constant(torque_nm)),
        };
        let layout = MotorSystem::with_layer(
            model,
            excitation.clone(),
            load.clone(),
            points,
            friction,
            FLOQUET_LAYER_PRESSURE,
        )
        .map_err(|e| StabilityError::Input(e.to_string()))?
        .layout;
        let n = layout.dim() - crate::sim::system::ENERGY_NAMES.len();
        let spacing_m = model.geometry.model_length_m / points as f64;
        let drift = state.wave_speed_m_s - state.rotor_speed_m_s;
        if drift.abs() < 1e-9 * state.wave_speed_m_s.abs() {
            return Err(StabilityError::Input(format!(
                "rotor speed {} m/s equals the wave speed: the points do not drift through the zones",
                state.rotor_speed_m_s
            )));
        }
        Ok(Self {
            model,
            excitation,
            load,
            friction,
            preload_n: op.preload_n,
            points,
            layout,
            scheme: options.scheme,
            n,
            spacing_m,
            shift_time_s: spacing_m / drift.abs(),
            drift_m_s: drift,
            omega: 2.0 * PI * op.frequency_hz,
            direction: state.wave_direction,
            n_op: model.geometry.n_waves,
            rotor_speed_m_s: state.rotor_speed_m_s,
        })
    }

    /// One map per thread: each is a pure function of its input state (the
    /// system's workspace is scratch), so a column does not depend on which
    /// map computes it.
    fn build(&self) -> FloquetMap<'m> {
        let mut system = MotorSystem::with_layer(
            self.model,
            self.excitation.clone(),
            self.load.clone(),
            self.points,
            self.friction,
            FLOQUET_LAYER_PRESSURE,
        )
        .expect("built once above");
        system.preload_n = Signal::constant(self.preload_n);
        FloquetMap {
            system,
            layout: self.layout,
            stepper: FixedStepper::with_method(self.layout.dim(), self.scheme),
            n: self.n,
            full: vec![0.0; self.layout.dim()],
            omega: self.omega,
            direction: self.direction,
            n_op: self.n_op,
            rotor_speed_m_s: self.rotor_speed_m_s,
            drift_sign: if self.drift_m_s > 0.0 { 1 } else { -1 },
        }
    }
}

/// One map: its point shifts, its fixed steps and its time (s).
#[derive(Debug, Clone, Copy)]
struct MapSchedule {
    shifts: usize,
    steps: usize,
    time_s: f64,
}

/// The steady fields at lab time 0 with the points' shear settled along the
/// steady motion: the state the map is linearised about.
fn linearization_point(
    map: &mut FloquetMap,
    spec: &MapSpec,
    state: &SteadyState,
    options: &StabilityOptions,
) -> Vec<f64> {
    let layout = spec.layout;
    let mut z = vec![0.0; spec.n];
    z[layout.qs()].copy_from_slice(&state.stator_q_m);
    z[layout.vs()].copy_from_slice(&state.stator_qdot_m_s);
    z[layout.qr()].copy_from_slice(&state.rotor_q_m);
    z[layout.vr()].copy_from_slice(&state.rotor_qdot_m_s);
    z[layout.cd()] = state.rotor_speed_m_s;
    let settle = options
        .settle_shifts
        .unwrap_or(3 * spec.points / (2 * spec.model.geometry.n_waves));
    map.settle_points(&mut z, settle, spec.shift_time_s, options.steps_per_shift);
    z
}

/// `|P(z) - z|` (scaled, largest component), and which points the map's own
/// trajectory brings into contact.
struct OrbitCheck {
    residual: f64,
    touched: Vec<bool>,
}

fn orbit_check(
    map: &mut FloquetMap,
    z: &[f64],
    scale: &[f64],
    schedule: MapSchedule,
    points: usize,
) -> OrbitCheck {
    let mut pz = z.to_vec();
    // The points the trajectory never brings into contact are free
    // throughout, and a perturbation of a free point's shear only decays (it
    // meets no pressure, moves no structure), so its column is known without
    // integrating it (see the free points in `motor_block`).
    let mut touched = vec![false; points];
    map.apply_tracking_contact(
        &mut pz,
        schedule.shifts,
        schedule.time_s,
        schedule.steps,
        &mut touched,
    );
    let residual = pz
        .iter()
        .zip(z)
        .zip(scale)
        .map(|((a, b), s)| ((a - b) / s).abs())
        .fold(0.0, f64::max);
    OrbitCheck { residual, touched }
}

/// The layer points' shear components and which points are free over the
/// whole map.
struct FreePoints<'a> {
    shear: std::ops::Range<usize>,
    touched: &'a [bool],
}

impl FreePoints<'_> {
    fn is_free(&self, col: usize) -> bool {
        self.shear.contains(&col) && !self.touched[col - self.shear.start]
    }

    /// The first free point's column, the one computed for all of them.
    fn first(&self, n: usize) -> Option<usize> {
        (0..n).find(|&col| self.is_free(col))
    }
}

/// The map's scaled derivative (columns of free points but the first left
/// zero) and the right-hand side evaluations its columns took.
struct MapDerivative {
    jac: DMatrix<f64>,
    column_evaluations: u64,
}

/// The scaled derivative by central differences, one column per state
/// component, in parallel.
fn map_derivative(
    spec: &MapSpec,
    z: &[f64],
    scale: &[f64],
    free: &FreePoints,
    schedule: MapSchedule,
    eps: f64,
) -> MapDerivative {
    let n = spec.n;
    let MapSchedule {
        shifts,
        steps,
        time_s: time,
    } = schedule;
    let first_free = free.first(n);
    let computed: Vec<usize> = (0..n)
        .filter(|&col| !free.is_free(col) || Some(col) == first_free)
        .collect();
    let columns: Vec<(usize, Vec<f64>, u64)> = {
        use rayon::prelude::*;
        computed
            .par_iter()
            .map_init(
                || (spec.build(), vec![0.0; n], vec![0.0; n]),
                |(m, plus, minus), &col| {
                    let before = m.stepper.rhs_evaluations;
                    let h = eps * scale[col];
                    plus.copy_from_slice(z);
                    plus[col] += h;
                    m.apply(plus, shifts, time, steps);
                    minus.copy_from_slice(z);
                    minus[col] -= h;
                    m.apply(minus, shifts, time, steps);
                    let column = (0..n)
                        .map(|row| (plus[row] - minus[row]) / (2.0 * eps) / scale[row])
                        .collect();
                    (col, column, m.stepper.rhs_evaluations - before)
                },
            )
            .collect()
    };
    let mut jac = DMatrix::<f64>::zeros(n, n);
    let mut column_evaluations = 0;
    for (col, column, evaluations) in &columns {
        jac.column_mut(*col).copy_from_slice(column);
        column_evaluations += evaluations;
    }
    MapDerivative {
        jac,
        column_evaluations,
    }
}

/// The orbit's tangent (scaled): the map's start moved by a small time.
fn orbit_tangent(
    map: &mut FloquetMap,
    z: &[f64],
    scale: &[f64],
    schedule: MapSchedule,
    drift_m_s: f64,
) -> Vec<f64> {
    let tau = schedule.time_s / schedule.steps as f64;
    let mut moved = z.to_vec();
    map.apply(&mut moved, 0, tau, 1);
    // Without renumbering, the lattice moved by drift * tau against the
    // pattern; the rotor position carries that offset.
    moved[map.layout.c()] -= drift_m_s * tau;
    moved
        .iter()
        .zip(z)
        .zip(scale)
        .map(|((a, b), s)| (a - b) / s)
        .collect()
}

/// The motor's block of the derivative: the components kept in the
/// eigenproblem, and the multipliers of the decoupled free points.
struct MotorBlock {
    /// Full state dimension.
    n: usize,
    active: Vec<usize>,
    jac_a: DMatrix<f64>,
    free_multipliers: Vec<f64>,
}

/// Points free over the whole map are decoupled: a perturbation of one
/// only decays (`u' = -u / theta`) into its renumbered slot and acts on
/// nothing, and it reaches the next zone ~50 theta later, damped by
/// e^-50. Their columns are dropped (what remains is the motor's block;
/// the dropped chain would be a nearly nilpotent cycle, the worst case
/// for the QR iteration).
fn motor_block(jac: &DMatrix<f64>, free: &FreePoints) -> MotorBlock {
    let n = jac.ncols();
    let shear = &free.shear;
    let mut active: Vec<usize> = Vec::with_capacity(n);
    let mut free_multipliers = Vec::new();
    let first_free_decay = free.first(n).map(|col| jac.column(col).norm());
    for col in 0..n {
        if !shear.contains(&col) {
            active.push(col);
            continue;
        }
        if free.is_free(col) {
            free_multipliers.push(first_free_decay.expect("computed"));
            continue;
        }
        let column = jac.column(col);
        let norm = column.norm();
        let outside: f64 = (0..n)
            .filter(|r| !shear.contains(r))
            .map(|r| column[r].abs())
            .fold(0.0, f64::max);
        let nonzero_points = shear.clone().filter(|&r| column[r] != 0.0).count();
        if outside <= 1e-14 * norm && nonzero_points == 1 {
            free_multipliers.push(norm);
        } else {
            active.push(col);
        }
    }
    let jac_a = jac.select_rows(&active).select_columns(&active);
    MotorBlock {
        n,
        active,
        jac_a,
        free_multipliers,
    }
}

/// The motor block's multipliers: all of them, and one of each conjugate
/// pair, largest modulus first.
struct Multipliers {
    all: DVector<Complex<f64>>,
    candidates: Vec<Complex<f64>>,
}

impl MotorBlock {
    fn multipliers(&self) -> Result<Multipliers, StabilityError> {
        let na = self.active.len();
        let schur = nalgebra::linalg::Schur::try_new(self.jac_a.clone(), f64::EPSILON, 1000 * na)
            .ok_or_else(|| {
            StabilityError::Input(format!(
                "the real Schur form of the {na} x {na} map derivative did not converge"
            ))
        })?;
        let all = schur.complex_eigenvalues();
        let mut candidates: Vec<Complex<f64>> =
            all.iter().copied().filter(|m| m.im >= 0.0).collect();
        candidates.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
        Ok(Multipliers { all, candidates })
    }

    /// Inverse iteration in the active block, returned on the full state.
    fn eigenvector(&self, mu: Complex<f64>) -> DVector<Complex<f64>> {
        let na = self.active.len();
        let shift = mu + Complex::new(1e-10 * mu.norm().max(1e-300), 0.0);
        let mut a = self.jac_a.map(|v| Complex::new(v, 0.0));
        for i in 0..na {
            a[(i, i)] -= shift;
        }
        let lu = a.lu();
        let mut x = DVector::from_fn(na, |i, _| Complex::new(1.0 + (i % 7) as f64 * 0.1, 0.0));
        for _ in 0..3 {
            if let Some(y) = lu.solve(&x) {
                let norm = y.norm();
                x = y / Complex::new(norm.max(1e-300), 0.0);
            }
        }
        let mut full = DVector::from_element(self.n, Complex::new(0.0, 0.0));
        for (k, &i) in self.active.iter().enumerate() {
            full[i] = x[k];
        }
        full
    }
}

/// The real multipliers near 1 the orbit's neutral mode (the motion along
/// the orbit, multiplier 1 exactly) is chosen from, with their eigenvectors'
/// alignment with the tangent. Alignment alone does not identify it: on a
/// saddle branch a real growing multiplier of ~1.001 sits in the same window
/// and its eigenvector can line up as well ([`select_neutral`] chooses).
/// (On the motor's block: the free points' part is not in the eigenvectors.)
fn neutral_candidates(
    block: &MotorBlock,
    candidates: &[Complex<f64>],
    tangent: &[f64],
) -> Vec<NeutralCandidate> {
    let tangent_norm = block
        .active
        .iter()
        .map(|&i| tangent[i] * tangent[i])
        .sum::<f64>()
        .sqrt();
    candidates
        .iter()
        .enumerate()
        .filter(|(_, mu)| (*mu - Complex::new(1.0, 0.0)).norm() <= 0.05 && mu.im.abs() <= 1e-6)
        .map(|(index, mu)| {
            let x = block.eigenvector(*mu);
            let dot: Complex<f64> = x.iter().zip(tangent).map(|(a, &b)| a * b).sum();
            NeutralCandidate {
                index,
                distance_from_one: (mu.re - 1.0).abs(),
                alignment: dot.norm() / (x.norm() * tangent_norm).max(1e-300),
            }
        })
        .collect()
}

/// The modes other than the neutrals: the reported ones, those living in
/// the layer alone, and the largest growth rate of the others (1/s).
struct ModeClasses {
    modes: Vec<FloquetMode>,
    layer_only: Vec<FloquetMode>,
    largest_growth_rate_per_s: f64,
}

fn classify_modes(
    spec: &MapSpec,
    block: &MotorBlock,
    candidates: &[Complex<f64>],
    neutral_index: Option<usize>,
    scale: &[f64],
    time: f64,
    reported_modes: usize,
) -> ModeClasses {
    let mut modes = Vec::new();
    let mut layer_only: Vec<FloquetMode> = Vec::new();
    let mut largest = f64::NEG_INFINITY;
    for (idx, mu) in candidates.iter().enumerate() {
        if Some(idx) == neutral_index {
            continue;
        }
        let growth = mu.norm().ln() / time;
        // The eigenvector is needed to report a mode, or to tell whether a
        // growing one moves the structure at all.
        if growth <= 0.0 && modes.len() >= reported_modes {
            largest = largest.max(growth);
            continue;
        }
        let x = block.eigenvector(*mu);
        let mode = describe_mode(
            &spec.layout,
            *mu,
            growth,
            time,
            &x,
            scale,
            spec.omega,
            spec.direction,
            spec.n_op,
        );
        // Under a prescribed speed the rotor's angle is a second neutral
        // coordinate: shifting it moves nothing (the bodies are uniform), so its
        // multiplier is 1 to round-off and its mode purely rigid.
        if mode.rigid_share > RIGID_NEUTRAL_SHARE
            && mu.im.abs() < 1e-9
            && (mu.norm() - 1.0).abs() < 1e-7
        {
            continue;
        }
        // A growing mode that hardly moves the structure (below 1 % of its
        // displacement-equivalent amplitude) is kept apart: see
        // LAYER_ONLY_SHARE.
        if growth > 0.0
            && mode.stator_share + mode.rotor_share + mode.rigid_share < LAYER_ONLY_SHARE
        {
            layer_only.push(mode);
            continue;
        }
        largest = largest.max(growth);
        if modes.len() < reported_modes {
            modes.push(mode);
        }
    }
    ModeClasses {
        modes,
        layer_only,
        largest_growth_rate_per_s: largest,
    }
}

/// Floquet multipliers of the transient motor about the steady state:
/// the map's setup, the linearization point and its orbit residual, the
/// derivative, the orbit's tangent, the motor's block and its multipliers,
/// the neutral mode, the classified modes.
pub fn analyze(
    model: &Model,
    state: &SteadyState,
    options: &StabilityOptions,
) -> Result<StabilityReport, StabilityError> {
    let started = std::time::Instant::now();
    let spec = MapSpec::new(model, state, options)?;
    let mut map = spec.build();
    let z = linearization_point(&mut map, &spec, state, options);
    let amplitude = state.report.operating_amplitude_m;
    let scale = scales(
        &spec.layout,
        &z,
        amplitude,
        spec.omega,
        spec.spacing_m,
        spec.drift_m_s,
    );
    let shifts = options.shifts;
    let schedule = MapSchedule {
        shifts,
        steps: shifts * options.steps_per_shift,
        time_s: shifts as f64 * spec.shift_time_s,
    };
    let orbit = orbit_check(&mut map, &z, &scale, schedule, spec.points);
    let free = FreePoints {
        shear: spec.layout.shear(),
        touched: &orbit.touched,
    };
    let derivative = map_derivative(
        &spec,
        &z,
        &scale,
        &free,
        schedule,
        options.relative_perturbation,
    );
    let tangent = orbit_tangent(&mut map, &z, &scale, schedule, spec.drift_m_s);
    let block = motor_block(&derivative.jac, &free);
    let multipliers = block.multipliers()?;
    let candidates = &multipliers.candidates;
    // Among the real multipliers near 1, the orbit's neutral; under a
    // prescribed speed the rotor angle's neutral is also 1, and purely rigid:
    // it is told apart in `classify_modes`.
    let near_one = neutral_candidates(&block, candidates, &tangent);
    let neutral = select_neutral(&near_one).map(|c| (c.index, c.alignment));
    let classes = classify_modes(
        &spec,
        &block,
        candidates,
        neutral.map(|(i, _)| i),
        &scale,
        schedule.time_s,
        options.reported_modes,
    );
    let (neutral_multiplier, neutral_alignment) = match neutral {
        Some((i, a)) => (candidates[i].re, a),
        None => (f64::NAN, 0.0),
    };
    let largest = classes.largest_growth_rate_per_s;
    let free_multipliers = &block.free_multipliers;
    Ok(StabilityReport {
        stable: largest < 0.0,
        reliable: orbit.residual < ORBIT_RESIDUAL_LIMIT,
        layer_points: spec.points,
        shifts,
        map_time_s: schedule.time_s,
        state_dimension: block.active.len(),
        orbit_residual: orbit.residual,
        neutral_multiplier,
        neutral_alignment,
        neutral_candidates: near_one
            .iter()
            .map(|c| NeutralCandidateReport {
                multiplier: candidates[c.index].re,
                alignment: c.alignment,
            })
            .collect(),
        largest_growth_rate_per_s: largest,
        modes: classes.modes,
        layer_only_modes: classes.layer_only,
        multipliers: multipliers.all.iter().map(|m| (m.re, m.im)).collect(),
        free_points: free_multipliers.len(),
        free_point_multiplier: if free_multipliers.is_empty() {
            f64::NAN
        } else {
            free_multipliers.iter().sum::<f64>() / free_multipliers.len() as f64
        },
        steps_per_map: schedule.steps,
        rhs_evaluations: map.stepper.rhs_evaluations + derivative.column_evaluations,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// A real multiplier near 1: its place among the candidates, its distance
/// from 1 and its eigenvector's alignment with the orbit's tangent.
#[derive(Debug, Clone, Copy)]
struct NeutralCandidate {
    index: usize,
    distance_from_one: f64,
    alignment: f64,
}

/// The orbit's neutral among `near_one` (see [`analyze`]): the closest to 1
/// of those aligned at least half as well as the best, ties within
/// [`NEUTRAL_TIE`] of 1 broken by alignment.
fn select_neutral(near_one: &[NeutralCandidate]) -> Option<NeutralCandidate> {
    let best = near_one.iter().map(|c| c.alignment).fold(0.0, f64::max);
    let distance = |c: &NeutralCandidate| {
        if c.distance_from_one < NEUTRAL_TIE {
            0.0
        } else {
            c.distance_from_one
        }
    };
    near_one
        .iter()
        .filter(|c| c.alignment >= 0.5 * best)
        .min_by(|a, b| {
            distance(a)
                .total_cmp(&distance(b))
                .then(b.alignment.total_cmp(&a.alignment))
        })
        .copied()
}

#[allow(clippy::too_many_arguments)]
fn describe_mode(
    layout: &Layout,
    mu: Complex<f64>,
    growth: f64,
    time: f64,
    x: &DVector<Complex<f64>>,
    scale: &[f64],
    omega: f64,
    direction: f64,
    n_op: usize,
) -> FloquetMode {
    // Displacement-equivalent parts (m): velocities over the drive's
    // angular frequency, so a harmonic's share does not depend on the phase.
    let part = |i: usize| -> f64 {
        let per_unit = if layout.vs().contains(&i) || layout.vr().contains(&i) || i == layout.cd() {
            scale[i] / omega
        } else {
            scale[i]
        };
        (x[i] * per_unit).norm_sqr()
    };
    let e = |r: std::ops::Range<usize>| r.map(part).sum::<f64>();
    let stator = e(layout.qs()) + e(layout.vs());
    let rotor = e(layout.qr()) + e(layout.vr());
    let layer = e(layout.shear());
    let rigid = part(layout.c()) + part(layout.cd());
    let total = (stator + rotor + layer + rigid).max(1e-300);
    let wave_frame = mu.arg() / time;
    let i_unit = Complex::new(0.0, 1.0);
    let largest_harmonic = |q: usize, v: usize, dim: usize| -> HarmonicPart {
        let mut best = (0usize, -1.0);
        for j in 0..=(dim - 1) / 2 {
            let h = if j == 0 {
                part(q) + part(v)
            } else {
                let (c, s) = (FourierBasis::cos_index(j), FourierBasis::sin_index(j));
                [q + c, q + s, v + c, v + s].into_iter().map(part).sum()
            };
            if h > best.1 {
                best = (j, h);
            }
        }
        let j = best.0;
        let (lab, travel) = if j == 0 {
            (wave_frame.abs(), "standing")
        } else {
            // (q_c + i q_s) of the real mode holds e^{+i w t} with
            // (x_c + i x_s)/2 and e^{-i w t} with (conj x_c + i conj x_s)/2;
            // the lab adds the wave's turn s j Omega / n.
            let (c, s) = (
                q + FourierBasis::cos_index(j),
                q + FourierBasis::sin_index(j),
            );
            let plus = (x[c] + i_unit * x[s]).norm();
            let minus = (x[c].conj() + i_unit * x[s].conj()).norm();
            let turn = direction * j as f64 * omega / n_op as f64;
            let w = if plus >= minus {
                wave_frame + turn
            } else {
                -wave_frame + turn
            };
            (w.abs(), if w >= 0.0 { "forward" } else { "backward" })
        };
        HarmonicPart {
            harmonic: j,
            share: best.1 / total,
            lab_frequency_hz: lab / (2.0 * PI),
            travel,
        }
    };
    let stator_part = largest_harmonic(layout.qs().start, layout.vs().start, layout.ns);
    let rotor_part = largest_harmonic(layout.qr().start, layout.vr().start, layout.nr);
    let body = [
        ("stator", stator),
        ("rotor", rotor),
        ("layer", layer),
        ("rigid", rigid),
    ]
    .into_iter()
    .max_by(|a, b| a.1.total_cmp(&b.1))
    .map_or("stator", |(name, _)| name);
    FloquetMode {
        multiplier_re: mu.re,
        multiplier_im: mu.im,
        growth_rate_per_s: growth,
        wave_frame_frequency_hz: wave_frame / (2.0 * PI),
        body,
        stator_part,
        rotor_part,
        stator_share: stator / total,
        rotor_share: rotor / total,
        layer_share: layer / total,
        rigid_share: rigid / total,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candidate(index: usize, multiplier: f64, alignment: f64) -> NeutralCandidate {
        NeutralCandidate {
            index,
            distance_from_one: (multiplier - 1.0).abs(),
            alignment,
        }
    }

    #[test]
    fn a_growing_saddle_mode_aligned_best_is_not_the_neutral() {
        // The saddle branch's case: a real growing multiplier (2000 1/s over a
        // 0.5 us map is 1.001) lines up with the tangent better than the
        // neutral (its truncation error 4.7e-7).
        let near = [candidate(0, 1.001, 0.97), candidate(1, 1.0 + 4.7e-7, 0.81)];
        assert_eq!(select_neutral(&near).map(|c| c.index), Some(1));
    }

    #[test]
    fn a_candidate_near_one_that_hardly_aligns_is_not_the_neutral() {
        let near = [
            candidate(0, 1.0 - 3e-8, 0.2),
            candidate(1, 1.0 + 2e-4, 0.99),
            candidate(2, 1.0 + 8e-7, 0.95),
        ];
        assert_eq!(select_neutral(&near).map(|c| c.index), Some(2));
    }

    #[test]
    fn two_multipliers_of_one_are_told_apart_by_alignment() {
        // Under a prescribed speed the rotor angle's neutral is 1 to round-off
        // and the orbit's is 1 to the truncation error: both within the tie,
        // the orbit's aligned best.
        let near = [
            candidate(0, 1.0 + 1e-15, 0.6),
            candidate(1, 1.0 - 4e-7, 0.9),
        ];
        assert_eq!(select_neutral(&near).map(|c| c.index), Some(1));
        assert!(select_neutral(&[]).is_none());
    }
}
