//! The steady travelling state in the frame of the wave.
//!
//! # Formulation (SI, model strip of length `L = n_waves * wavelength`)
//! With two sinusoidal electrodes driven at `V_A = V sin(Omega t)`,
//! `V_B = V cos(Omega t + dphi)`, `dphi = 0` or `180 deg`, the modal forcing
//! of the operating harmonic `n = n_waves` is a pure travelling wave of speed
//! `v_w = s Omega / (n k)`, `k = 2 pi / L`, `s = +-1`. In the frame
//! `xi = x - v_w t` the contact forcing is periodic over one wavelength, so
//! the stationary fields carry the harmonics `j = 0, n, 2n, ...`; harmonic
//! `j` of a stationary pattern `W(xi)` has the lab coordinates
//! `(q_cos + i q_sin)(t) = Z_j exp(i s (j/n) Omega t)`, whence at `t = 0`
//! `q_dot = -v_w dq/dx` and `q_ddot = -v_w d(q_dot)/dx = -omega_j^2 q`.
//! Unknowns (deviations from the static preloaded equilibrium, as in the
//! transient): the stator and rotor coordinates of these harmonics and the
//! rotor speed `c_dot`. Equations at `t = 0` (they then hold at every `t`
//! because every 2x2 harmonic block of `M`, `D`, `K` is rotation invariant,
//! checked on construction):
//! * stator: `M_s q_ddot + D_s q_dot + K_s q = f_A V_A(0) + f_B V_B(0) + Q_s - Q_s0`,
//! * rotor: `M_r q_ddot + D_r q_dot + K_r q = Q_r - Q_r0 + e_0 F_preload`
//!   (its constant mode is the axial force balance),
//! * rigid rotor: `F_c + F_load = 0` (torque mode) or `c_dot = c_dot*` (speed mode),
//!
//! with `Q`, `F_c` the generalized contact forces of [`crate::contact`] on the
//! stationary fields and `Q_0` the static ones (`-+ s L k_N delta_0` on the
//! constant modes). Newton with a forward-differenced Jacobian, rows scaled
//! by the magnitudes of their terms, columns by the amplitude and speed
//! scales; a backtracking line search on the scaled residual.
//!
//! Outputs follow [`crate::sim::system`]: currents `I = C V_dot + f . q_dot`,
//! input power `V . I`; forces, currents and powers reported for the full
//! ring (model values divided by the ring fraction), as the recorder does.

/// Residual accepted when Newton finds no descent: the resultants' noise
/// floor near full contact (the continuation's corrector stops there too).
pub const NOISE_FLOOR_TOLERANCE: f64 = 1e-9;

pub mod continuation;
mod report;
pub mod stability;

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use crate::contact::{
    ContactError, ContactInputs, ContactOptions, ContactParameters, ContactSolution, ContactSolver,
    ZoneReport,
};
use crate::friction::FrictionLaw;
use crate::model::{FourierBasis, Model};
use crate::scenario::{FrictionLawName, LoadMode, Quantity, Scenario, Waveform};

/// Load condition of the rotor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum SteadyLoad {
    /// Prescribed speed (rpm), positive in the forward wave's driving direction (as `usm run`).
    Speed { speed_rpm: f64 },
    /// Load torque (N m, full ring), opposing the forward wave's driving direction (as `usm run`).
    Torque { torque_nm: f64 },
}

/// The operating point: drive, preload and load.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OperatingPoint {
    pub frequency_hz: f64,
    pub voltage_a_v: f64,
    pub voltage_b_v: f64,
    /// 0 (forward wave) or 180 (backward wave).
    pub phase_deg: f64,
    /// Axial preload (N, full ring).
    pub preload_n: f64,
    pub load: SteadyLoad,
}

fn final_value(scenario: &Scenario, start: f64, q: Quantity) -> f64 {
    let mut entries: Vec<_> = scenario
        .schedule
        .iter()
        .filter(|e| e.quantity == q)
        .collect();
    entries.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    entries.last().map_or(start, |e| e.value)
}

impl OperatingPoint {
    /// The operating point a scenario ends in: its excitation, preload and
    /// load after the last schedule entry of each.
    pub fn from_scenario(scenario: &Scenario) -> Self {
        let e = &scenario.excitation;
        let load = match scenario.load.mode {
            LoadMode::Torque => SteadyLoad::Torque {
                torque_nm: final_value(scenario, scenario.load.torque_nm, Quantity::LoadTorqueNm),
            },
            LoadMode::Speed => SteadyLoad::Speed {
                speed_rpm: final_value(scenario, scenario.load.speed_rpm, Quantity::SpeedRpm),
            },
        };
        Self {
            frequency_hz: final_value(scenario, e.frequency_hz, Quantity::FrequencyHz),
            voltage_a_v: final_value(scenario, e.voltage_a_v, Quantity::VoltageAV),
            voltage_b_v: final_value(scenario, e.voltage_b_v, Quantity::VoltageBV),
            phase_deg: final_value(scenario, e.phase_deg, Quantity::PhaseDeg),
            preload_n: final_value(scenario, scenario.preload.force_n, Quantity::PreloadN),
            load,
        }
    }

    /// Checks the fields; the error names the field, its value and what is allowed.
    pub fn validate(&self) -> Result<(), SteadyError> {
        let bad = |field: &'static str, value: f64, allowed: &'static str| {
            Err(SteadyError::Input {
                field,
                value,
                allowed,
            })
        };
        if !(self.frequency_hz.is_finite() && self.frequency_hz > 0.0) {
            return bad("frequency_hz", self.frequency_hz, "finite, > 0");
        }
        if !(self.voltage_a_v.is_finite() && self.voltage_a_v > 0.0) {
            return bad("voltage_a_v", self.voltage_a_v, "finite, > 0");
        }
        if !(self.voltage_b_v.is_finite() && self.voltage_b_v > 0.0) {
            return bad("voltage_b_v", self.voltage_b_v, "finite, > 0");
        }
        let ph = self.phase_deg.rem_euclid(360.0);
        if !(ph.abs() < 1e-9 || (ph - 180.0).abs() < 1e-9 || (ph - 360.0).abs() < 1e-9) {
            return bad(
                "phase_deg",
                self.phase_deg,
                "0 or 180 (a pure travelling wave; other phases add a backward wave, not stationary in the wave frame)",
            );
        }
        if !(self.preload_n.is_finite() && self.preload_n > 0.0) {
            return bad("preload_n", self.preload_n, "finite, > 0");
        }
        match self.load {
            SteadyLoad::Speed { speed_rpm } if !speed_rpm.is_finite() => {
                bad("speed_rpm", speed_rpm, "finite")
            }
            SteadyLoad::Torque { torque_nm } if !torque_nm.is_finite() => {
                bad("torque_nm", torque_nm, "finite")
            }
            _ => Ok(()),
        }
    }
}

/// Errors of the steady solver.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SteadyError {
    #[error("`{field}` = {value} is out of range: allowed {allowed}")]
    Input {
        field: &'static str,
        value: f64,
        allowed: &'static str,
    },
    #[error("the model has no steady travelling state in the wave frame: {0}")]
    NotStationary(String),
    #[error(transparent)]
    Contact(#[from] ContactError),
    #[error("steady state not converged at {point}: scaled residual {residual:.3e} (tolerance {tolerance:.1e}) after {iterations} Newton iterations, largest in equation `{equation}`")]
    NotConverged {
        point: String,
        residual: f64,
        tolerance: f64,
        iterations: usize,
        equation: String,
    },
}

/// Numerical settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteadyOptions {
    /// Convergence: every equation's residual below this fraction of the
    /// magnitudes of its terms.
    pub tolerance: f64,
    pub max_iterations: usize,
    /// Forward-difference step relative to each unknown's scale.
    pub difference_step: f64,
    /// The rotor is lifted off: no contact forces at all (the free stator's
    /// forced response; speed mode only).
    pub lifted_rotor: bool,
    pub contact: ContactOptions,
}

impl Default for SteadyOptions {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_iterations: 60,
            difference_step: 1e-7,
            lifted_rotor: false,
            contact: ContactOptions {
                // The smoothed law's collocation error enters the residual
                // directly: 1e-9 keeps it below the Newton tolerance.
                collocation_tolerance: 1e-9,
                ..ContactOptions::default()
            },
        }
    }
}

/// The contact parameters and friction law of a model.
pub fn contact_parameters(model: &Model) -> ContactParameters {
    let f = &model.scenario.friction;
    let friction = match f.law {
        FrictionLawName::Coulomb => FrictionLaw::Coulomb {
            mu_static: f.mu_static,
            mu_kinetic: f.mu_kinetic,
        },
        FrictionLawName::Smoothed => FrictionLaw::Smoothed {
            mu0: f.mu0,
            a: f.a_s2_m2,
            alpha: f.alpha_s_m,
        },
        FrictionLawName::Slip => FrictionLaw::Slip { mu: f.mu_kinetic },
    };
    ContactParameters {
        strip_width_m: model.geometry.strip_width_m,
        normal_stiffness_n_m3: model.layer.normal_stiffness_n_m3,
        shear_stiffness_n_m3: model.layer.shear_stiffness_n_m3,
        relaxation_time_s: model.layer.relaxation_time_s,
        stator_surface_offset_m: model.stator.contact_offset_m,
        rotor_face_offset_m: model.rotor.contact_offset_m,
        friction,
    }
}

/// A converged steady state: the unknowns and everything derived from them.
#[derive(Debug, Clone, Serialize)]
pub struct SteadyState {
    pub point: OperatingPoint,
    /// `+1`: the wave travels to `+x`; `-1`: to `-x`.
    pub wave_direction: f64,
    pub wave_speed_m_s: f64,
    /// Stator coordinates at wave-frame time 0 (deviation from the static state, m), full basis.
    pub stator_q_m: Vec<f64>,
    pub stator_qdot_m_s: Vec<f64>,
    /// Rotor coordinates (deviation, m), full basis.
    pub rotor_q_m: Vec<f64>,
    pub rotor_qdot_m_s: Vec<f64>,
    /// Rigid rotor speed `c_dot` along `x` (m/s).
    pub rotor_speed_m_s: f64,
    /// The unknown vector (stationary coordinates, then `c_dot`).
    pub unknowns: Vec<f64>,
    pub report: SteadyReport,
}

impl SteadyState {
    /// The state as a scenario's `[initial]`: every nonzero harmonic of both
    /// bodies (displacement and velocity at lab time 0, drive phase 0) and
    /// the rotor speed, so a transient starts on the steady motion.
    pub fn initial_section(&self) -> crate::scenario::InitialSection {
        let modes = |q: &[f64], v: &[f64]| {
            let mut out = Vec::new();
            if q[0] != 0.0 || v[0] != 0.0 {
                out.push(crate::scenario::InitialMode {
                    harmonic: 0,
                    cos_m: q[0],
                    cos_velocity_m_s: v[0],
                    ..Default::default()
                });
            }
            for j in 1..=(q.len() - 1) / 2 {
                let (c, s) = (FourierBasis::cos_index(j), FourierBasis::sin_index(j));
                if [q[c], q[s], v[c], v[s]].iter().any(|x| *x != 0.0) {
                    out.push(crate::scenario::InitialMode {
                        harmonic: j as u32,
                        cos_m: q[c],
                        sin_m: q[s],
                        cos_velocity_m_s: v[c],
                        sin_velocity_m_s: v[s],
                    });
                }
            }
            out
        };
        crate::scenario::InitialSection {
            seed: None,
            perturbation_m: 0.0,
            stator: modes(&self.stator_q_m, &self.stator_qdot_m_s),
            rotor: modes(&self.rotor_q_m, &self.rotor_qdot_m_s),
            rotor_speed_rpm: self.report.speed_rpm,
        }
    }

    /// `base` at this operating point, without its schedule, starting on
    /// this state: a transient that continues the steady motion.
    pub fn scenario(&self, base: &Scenario) -> Scenario {
        let mut sc = base.clone();
        let op = &self.point;
        sc.schedule.clear();
        sc.excitation.frequency_hz = op.frequency_hz;
        sc.excitation.voltage_a_v = op.voltage_a_v;
        sc.excitation.voltage_b_v = op.voltage_b_v;
        sc.excitation.phase_deg = op.phase_deg;
        sc.excitation.start_phase_deg = 0.0;
        // The deviations are from the base's static state: a different
        // preload acts from t = 0 as the steady solver applies it.
        if op.preload_n != base.preload.force_n {
            sc.schedule.push(crate::scenario::ScheduleEntry {
                time_s: 0.0,
                quantity: Quantity::PreloadN,
                value: op.preload_n,
                ramp_s: 0.0,
            });
        }
        match op.load {
            SteadyLoad::Speed { speed_rpm } => {
                sc.load.mode = LoadMode::Speed;
                sc.load.speed_rpm = speed_rpm;
            }
            SteadyLoad::Torque { torque_nm } => {
                sc.load.mode = LoadMode::Torque;
                sc.load.torque_nm = torque_nm;
            }
        }
        sc.initial = self.initial_section();
        sc
    }
}

/// Amplitude of one harmonic.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HarmonicAmplitude {
    pub harmonic: usize,
    /// `|q_0|` or `sqrt(q_cos^2 + q_sin^2)` (m).
    pub amplitude_m: f64,
}

/// Fundamental of an electrode current.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CurrentPhasor {
    /// Amplitude (A, full ring).
    pub amplitude_a: f64,
    /// Phase lead of the current over its electrode's voltage (deg).
    pub phase_deg: f64,
    /// Admittance `I/V` (S, full ring): real and imaginary parts.
    pub admittance_re_s: f64,
    pub admittance_im_s: f64,
    /// `Re(V I*)/2`, `Im(V I*)/2` (W, var; capacitive reactive power is negative).
    pub active_power_w: f64,
    pub reactive_power_var: f64,
}

/// Outputs of a steady state (full ring unless stated).
#[derive(Debug, Clone, Serialize)]
pub struct SteadyReport {
    pub frequency_hz: f64,
    pub speed_rpm: f64,
    /// Load torque (N m): positive opposes the forward wave's driving direction.
    pub torque_nm: f64,
    pub wave_speed_m_s: f64,
    /// Amplitude of the stator's operating harmonic (m).
    pub operating_amplitude_m: f64,
    /// Phase of the operating wave behind its modal forcing (deg; -90 at the free resonance).
    pub operating_phase_deg: f64,
    pub stator_harmonics: Vec<HarmonicAmplitude>,
    pub rotor_harmonics: Vec<HarmonicAmplitude>,
    /// Rotor axial position (its constant mode, m): absolute from the
    /// just-touching configuration, and as a deviation from the static state.
    pub rotor_axial_position_m: f64,
    pub rotor_axial_deviation_m: f64,
    pub current_a: CurrentPhasor,
    pub current_b: CurrentPhasor,
    pub active_power_w: f64,
    pub reactive_power_var: f64,
    /// `F_c c_dot` (W): the power delivered to the load.
    pub output_power_w: f64,
    /// `output / active input` (only meaningful in the operation quadrant).
    pub efficiency: f64,
    pub stator_damping_loss_w: f64,
    pub rotor_damping_loss_w: f64,
    pub slip_loss_w: f64,
    pub layer_viscous_zone_loss_w: f64,
    pub layer_viscous_free_loss_w: f64,
    /// `active - output - losses` (W).
    pub power_balance_residual_w: f64,
    pub normal_force_n: f64,
    pub contact_fraction: f64,
    pub stick_fraction: f64,
    /// Share of the tangential stress on the rotor, `int |tau|`, that acts
    /// against the wave's driving direction (opposite to the wave's travel):
    /// 0 while every stress drives, as the seed supposes up to the largest
    /// torque (Section 4.4.5); 1 where the rotor is dragged past every
    /// surface point.
    pub braking_stress_share: f64,
    /// Zones at wave-frame time 0 (model coordinates).
    pub zones: Vec<ZoneReport>,
    pub newton_iterations: usize,
    /// Contact evaluations of this solver so far (a cold start's sweep included).
    pub contact_evaluations: usize,
    /// Largest scaled residual at the returned state.
    pub residual: f64,
}

/// The steady solver of one model (reusable across operating points).
pub struct SteadySolver<'m> {
    pub model: &'m Model,
    pub options: SteadyOptions,
    contact: ContactSolver,
    sol: ContactSolution,
    trial: ContactSolution,
    /// Stationary coordinates of the stator and rotor bases.
    stator_coords: Vec<usize>,
    rotor_coords: Vec<usize>,
    /// Layer precompression of the static state (m) and static normal force (N, model).
    precompression_m: f64,
    static_normal_n: f64,
    preload_force_per_n: f64,
    ring_fraction: f64,
    torque_per_model_force_m: f64,
    qs: Vec<f64>,
    qsd: Vec<f64>,
    qsdd: Vec<f64>,
    qr: Vec<f64>,
    qrd: Vec<f64>,
    qrdd: Vec<f64>,
    evaluations: usize,
}

/// Frame data of an operating point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame {
    omega: f64,
    pub(crate) direction: f64,
    pub(crate) wave_speed: f64,
    /// Modal forcing `f_A V_A(0) + f_B V_B(0)` is `forcing_scale * f0`.
    va0: f64,
    vb0: f64,
    va_rate0: f64,
    vb_rate0: f64,
    f_load_n: Option<f64>,
    c_target: Option<f64>,
    preload_force_n: f64,
}

/// Residual evaluation.
#[derive(Debug, Clone, Default)]
pub(crate) struct Eval {
    pub r: Vec<f64>,
    pub scale: Vec<f64>,
}

impl Eval {
    fn norm_max(&self) -> (f64, usize) {
        let mut m = 0.0;
        let mut at = 0;
        for (i, (r, s)) in self.r.iter().zip(&self.scale).enumerate() {
            let v = r.abs() / s;
            if v > m || v.is_nan() {
                m = v;
                at = i;
            }
        }
        (m, at)
    }
}

fn rotation_invariant(m: &DMatrix<f64>, coords: &[usize], tol: f64) -> Result<(), String> {
    let n = m.nrows();
    let scale = m
        .iter()
        .fold(0.0_f64, |a, v| a.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    for &i in coords {
        for c in 0..n {
            if c == i || coords.contains(&c) {
                continue;
            }
            if m[(i, c)].abs() > tol * scale || m[(c, i)].abs() > tol * scale {
                return Err(format!(
                    "coordinate {i} couples to the non-stationary coordinate {c}"
                ));
            }
        }
    }
    for &i in coords {
        for &c in coords {
            let (hi, hc) = (FourierBasis::harmonic_of(i), FourierBasis::harmonic_of(c));
            if hi != hc && m[(i, c)].abs() > tol * scale {
                return Err(format!(
                    "harmonics {hi} and {hc} are coupled (they rotate at different speeds)"
                ));
            }
        }
    }
    let mut j = 1;
    while FourierBasis::sin_index(j) < n {
        let (c, s) = (FourierBasis::cos_index(j), FourierBasis::sin_index(j));
        if coords.contains(&c) {
            let (a, b) = (m[(c, c)] - m[(s, s)], m[(c, s)] + m[(s, c)]);
            if a.abs() > tol * scale || b.abs() > tol * scale {
                return Err(format!(
                    "the (cos, sin) block of harmonic {j} is not rotation invariant (a split pair: [imperfection])"
                ));
            }
        }
        j += 1;
    }
    Ok(())
}

impl<'m> SteadySolver<'m> {
    pub fn new(model: &'m Model, options: SteadyOptions) -> Result<Self, SteadyError> {
        let n = model.geometry.n_waves;
        let coords = |basis: &FourierBasis| {
            let mut c = vec![0];
            let mut j = n;
            while j <= basis.harmonics {
                c.push(FourierBasis::cos_index(j));
                c.push(FourierBasis::sin_index(j));
                j += n;
            }
            c
        };
        let sb = &model.stator_basis;
        let rb = &model.rotor_basis;
        if sb.harmonics < n {
            return Err(SteadyError::Input {
                field: "model.harmonics",
                value: sb.harmonics as f64,
                allowed: ">= model.n_waves (the basis must carry the operating harmonic)",
            });
        }
        if model.scenario.model.free_stator && !options.lifted_rotor {
            return Err(SteadyError::NotStationary(
                "model.free_stator = true: without the rotor the stator is linear, its steady response is `usm modes` block (e), the admittance; the transient engine runs the free stator".into(),
            ));
        }
        let stator_coords = coords(sb);
        let rotor_coords = coords(rb);
        if model.scenario.excitation.waveform != Waveform::Sine {
            return Err(SteadyError::NotStationary(
                "excitation.waveform = square: its odd drive harmonics force the operating pattern at 3, 5, ... times the drive frequency, which is not stationary in the wave frame; use waveform = \"sine\"".into(),
            ));
        }
        for (name, f) in [("A", &model.piezo.forcing_a), ("B", &model.piezo.forcing_b)] {
            let scale = f.amax().max(f64::MIN_POSITIVE);
            for (i, v) in f.iter().enumerate() {
                if FourierBasis::harmonic_of(i) != n && v.abs() > 1e-12 * scale {
                    return Err(SteadyError::NotStationary(format!(
                        "electrode {name} forces harmonic {} (model.electrode_shape = segmented?): only the operating harmonic {n} is stationary at the drive frequency",
                        FourierBasis::harmonic_of(i)
                    )));
                }
            }
        }
        for (name, m, c) in [
            ("stator mass", &model.stator_matrices.mass, &stator_coords),
            (
                "stator damping",
                &model.stator_matrices.damping,
                &stator_coords,
            ),
            (
                "stator stiffness",
                &model.stator_matrices.stiffness,
                &stator_coords,
            ),
            ("rotor mass", &model.rotor_matrices.mass, &rotor_coords),
            (
                "rotor damping",
                &model.rotor_matrices.damping,
                &rotor_coords,
            ),
            (
                "rotor stiffness",
                &model.rotor_matrices.stiffness,
                &rotor_coords,
            ),
        ] {
            rotation_invariant(m, c, 1e-12)
                .map_err(|e| SteadyError::NotStationary(format!("{name} matrix: {e}")))?;
        }
        let params = contact_parameters(model);
        let contact = ContactSolver::new(params, options.contact, sb.harmonics.max(rb.harmonics))?;
        let sol = contact.new_solution();
        let trial = contact.new_solution();
        let precompression_m = model.static_state.layer_compression_m;
        let static_normal_n = model.geometry.strip_width_m
            * model.geometry.model_length_m
            * model.layer.normal_stiffness_n_m3
            * precompression_m;
        // As the transient (MotorSystem::preload_force): per N of preload above
        // the scenario's, the disc spring's end moves the rotor's constant mode.
        let f0 = model.scenario.preload.force_n;
        let preload_force_per_n = (model.rotor_matrices.stiffness[(0, 0)]
            * model.static_state.rotor_q[0]
            - model.model_preload_n)
            / f0;
        let r = model.geometry.contact_radius_m;
        Ok(Self {
            model,
            options,
            contact,
            sol,
            trial,
            stator_coords,
            rotor_coords,
            precompression_m,
            static_normal_n,
            preload_force_per_n,
            ring_fraction: model.geometry.ring_fraction,
            torque_per_model_force_m: r / model.geometry.ring_fraction,
            qs: vec![0.0; sb.dim()],
            qsd: vec![0.0; sb.dim()],
            qsdd: vec![0.0; sb.dim()],
            qr: vec![0.0; rb.dim()],
            qrd: vec![0.0; rb.dim()],
            qrdd: vec![0.0; rb.dim()],
            evaluations: 0,
        })
    }

    /// Number of unknowns (stationary stator and rotor coordinates, rotor speed).
    pub fn unknown_count(&self) -> usize {
        self.stator_coords.len() + self.rotor_coords.len() + 1
    }

    /// Stationary stator coordinates (indices into the stator basis).
    pub fn stator_coordinates(&self) -> &[usize] {
        &self.stator_coords
    }

    pub fn rotor_coordinates(&self) -> &[usize] {
        &self.rotor_coords
    }

    /// Contact evaluations since construction.
    pub fn contact_evaluations(&self) -> usize {
        self.evaluations
    }

    /// Metres per second of `c_dot` per rpm (motor convention: the forward wave drives to `-x`).
    pub fn speed_m_s_from_rpm(&self, rpm: f64) -> f64 {
        -rpm * 2.0 * PI / 60.0 * self.model.geometry.contact_radius_m
    }

    /// The wave frame of `op` (its drive must be a pure travelling wave).
    pub(crate) fn frame(&self, op: &OperatingPoint) -> Result<Frame, SteadyError> {
        op.validate()?;
        let n = self.model.geometry.n_waves;
        let omega = 2.0 * PI * op.frequency_hz;
        let dphi = op.phase_deg.to_radians();
        let (va, vb) = (op.voltage_a_v, op.voltage_b_v);
        // Wave-frame time 0 at drive phase 0: V_A = V_a sin(Omega t), V_B = V_b cos(Omega t + dphi).
        let va0 = 0.0;
        let vb0 = vb * dphi.cos();
        let (va_rate0, vb_rate0) = (va * omega, -vb * omega * dphi.sin());
        // A quarter period later the forcing must be the t = 0 forcing turned by s pi/2.
        let pz = &self.model.piezo;
        let (c, s) = (FourierBasis::cos_index(n), FourierBasis::sin_index(n));
        let f0 = [
            pz.forcing_a[c] * va0 + pz.forcing_b[c] * vb0,
            pz.forcing_a[s] * va0 + pz.forcing_b[s] * vb0,
        ];
        let vb_q = vb * (0.5 * PI + dphi).cos();
        let f1 = [
            pz.forcing_a[c] * va + pz.forcing_b[c] * vb_q,
            pz.forcing_a[s] * va + pz.forcing_b[s] * vb_q,
        ];
        let norm = f0[0].hypot(f0[1]).max(f1[0].hypot(f1[1]));
        let mut best = (f64::INFINITY, 1.0);
        for dir in [1.0, -1.0] {
            // s J f0 = s (-f0_sin, f0_cos)
            let d = (f1[0] + dir * f0[1]).hypot(f1[1] - dir * f0[0]);
            if d < best.0 {
                best = (d, dir);
            }
        }
        if norm.is_nan() || norm <= 0.0 || best.0 > 1e-9 * norm {
            return Err(SteadyError::NotStationary(format!(
                "the drive (voltage_a_v = {va}, voltage_b_v = {vb}, phase_deg = {}) is not a pure travelling wave: the backward part is {:.3e} of the forcing (equal voltages and phase 0 or 180 deg needed)",
                op.phase_deg,
                best.0 / norm.max(f64::MIN_POSITIVE)
            )));
        }
        let direction = best.1;
        let wave_speed = direction * omega / self.model.geometry.operating_wave_number();
        let (f_load_n, c_target) = match op.load {
            SteadyLoad::Torque { torque_nm } => {
                if self.options.lifted_rotor {
                    return Err(SteadyError::Input {
                        field: "torque_nm",
                        value: torque_nm,
                        allowed: "none with the rotor lifted (no contact carries a torque): use speed mode",
                    });
                }
                (Some(torque_nm / self.torque_per_model_force_m), None)
            }
            SteadyLoad::Speed { speed_rpm } => (None, Some(self.speed_m_s_from_rpm(speed_rpm))),
        };
        let preload_force_n =
            (op.preload_n - self.model.scenario.preload.force_n) * self.preload_force_per_n;
        Ok(Frame {
            omega,
            direction,
            wave_speed,
            va0,
            vb0,
            va_rate0,
            vb_rate0,
            f_load_n,
            c_target,
            preload_force_n,
        })
    }

    /// Fills the full field vectors from the unknowns.
    fn set_fields(&mut self, x: &[f64], wave_speed: f64) {
        let ns = self.stator_coords.len();
        self.qs.iter_mut().for_each(|v| *v = 0.0);
        self.qr.iter_mut().for_each(|v| *v = 0.0);
        for (k, &i) in self.stator_coords.iter().enumerate() {
            self.qs[i] = x[k];
        }
        for (k, &i) in self.rotor_coords.iter().enumerate() {
            self.qr[i] = x[ns + k];
        }
        rate_into(
            &self.model.stator_basis,
            &self.qs,
            wave_speed,
            &mut self.qsd,
        );
        rate_into(
            &self.model.stator_basis,
            &self.qsd,
            wave_speed,
            &mut self.qsdd,
        );
        rate_into(&self.model.rotor_basis, &self.qr, wave_speed, &mut self.qrd);
        rate_into(
            &self.model.rotor_basis,
            &self.qrd,
            wave_speed,
            &mut self.qrdd,
        );
    }

    /// Residual at `x` into `ev`; the contact into `self.trial` (warm-started from
    /// `self.sol` when `warm`, cold otherwise).
    fn evaluate(
        &mut self,
        fr: &Frame,
        x: &[f64],
        ev: &mut Eval,
        warm: bool,
    ) -> Result<(), SteadyError> {
        self.set_fields(x, fr.wave_speed);
        let c_dot = x[x.len() - 1];
        let lifted = self.options.lifted_rotor;
        if !lifted {
            let inp = ContactInputs {
                stator_basis: &self.model.stator_basis,
                rotor_basis: &self.model.rotor_basis,
                stator_q_m: &self.qs,
                stator_qdot_m_s: &self.qsd,
                rotor_q_m: &self.qr,
                rotor_qdot_m_s: &self.qrd,
                rotor_speed_m_s: c_dot,
                wave_speed_m_s: fr.wave_speed,
                precompression_m: self.precompression_m,
            };
            self.evaluations += 1;
            if warm && self.sol.is_valid() {
                self.trial.clone_from(&self.sol);
                self.contact.solve(&inp, &mut self.trial)?;
            } else {
                self.contact.solve_cold(&inp, &mut self.trial)?;
            }
        }
        let m = self.model;
        let nu = self.unknown_count();
        ev.r.resize(nu, 0.0);
        ev.scale.resize(nu, 0.0);
        let pz = &m.piezo;
        let ns = self.stator_coords.len();
        // The force equations' scale is the sum of their terms' sizes. With a
        // small wave in full contact every term is tiny while the contact
        // forces keep their round-off (measured at 37 nm, 50 V: 2.4e-16 N
        // against a scale of 2.3e-7 N, where Newton stalls at 1e-9), so a
        // millionth of the static normal force bounds the scale from below.
        let force_floor_n = 1e-6 * self.static_normal_n.abs();
        for (side, coords, offset) in [(0, &self.stator_coords, 0), (1, &self.rotor_coords, ns)] {
            let (mats, q, qd, qdd) = if side == 0 {
                (&m.stator_matrices, &self.qs, &self.qsd, &self.qsdd)
            } else {
                (&m.rotor_matrices, &self.qr, &self.qrd, &self.qrdd)
            };
            for (k, &i) in coords.iter().enumerate() {
                let (mut inertia, mut damping, mut stiffness) = (0.0, 0.0, 0.0);
                let (mut s_in, mut s_d, mut s_k) = (0.0, 0.0, 0.0);
                for &c in coords.iter() {
                    let (a, b, e) = (
                        mats.mass[(i, c)] * qdd[c],
                        mats.damping[(i, c)] * qd[c],
                        mats.stiffness[(i, c)] * q[c],
                    );
                    inertia += a;
                    damping += b;
                    stiffness += e;
                    s_in += a.abs();
                    s_d += b.abs();
                    s_k += e.abs();
                }
                let (mut external, mut s_ext) = (0.0, 0.0);
                if side == 0 {
                    let fp = pz.forcing_a[i] * fr.va0 + pz.forcing_b[i] * fr.vb0;
                    external += fp;
                    s_ext += fp.abs();
                }
                if !lifted {
                    let q_c = if side == 0 {
                        self.trial.stator_forces()[i]
                    } else {
                        self.trial.rotor_forces()[i]
                    };
                    let q0 = if i == 0 {
                        if side == 0 {
                            -self.static_normal_n
                        } else {
                            self.static_normal_n
                        }
                    } else {
                        0.0
                    };
                    external += q_c - q0;
                    s_ext += q_c.abs() + q0.abs();
                }
                if side == 1 && i == 0 {
                    external += fr.preload_force_n;
                    s_ext += fr.preload_force_n.abs();
                }
                ev.r[offset + k] = inertia + damping + stiffness - external;
                ev.scale[offset + k] = (s_in + s_d + s_k + s_ext).max(force_floor_n);
            }
        }
        // A (cos, sin) pair shares its scale: the equations rotate into each other.
        for (coords, offset) in [(&self.stator_coords, 0), (&self.rotor_coords, ns)] {
            let mut k = 1;
            while k + 1 < coords.len() {
                let s = ev.scale[offset + k].max(ev.scale[offset + k + 1]);
                ev.scale[offset + k] = s;
                ev.scale[offset + k + 1] = s;
                k += 2;
            }
        }
        let last = nu - 1;
        match (fr.f_load_n, fr.c_target) {
            (Some(f_load), _) => {
                let fc = self.trial.rotor_rigid_force();
                let t = self.trial.tangential_resultant();
                ev.r[last] = fc + f_load;
                ev.scale[last] =
                    (fc.abs() + f_load.abs() + t.abs() + (fc - t).abs()).max(force_floor_n);
            }
            (None, Some(c)) => {
                ev.r[last] = c_dot - c;
                ev.scale[last] = c.abs().max(self.speed_scale(fr));
            }
            _ => unreachable!(),
        }
        for s in ev.scale.iter_mut() {
            if s.is_nan() || *s <= 0.0 {
                *s = f64::MIN_POSITIVE;
            }
        }
        Ok(())
    }

    /// A speed scale: the rigid-rotor bound `a_s k_op A Omega` at 1 um.
    fn speed_scale(&self, fr: &Frame) -> f64 {
        self.model.stator.contact_offset_m
            * self.model.geometry.operating_wave_number()
            * 1e-6
            * fr.omega
    }

    /// Column scales of the unknowns.
    fn column_scales(&self, fr: &Frame, x: &[f64]) -> Vec<f64> {
        let nu = self.unknown_count();
        // The operating amplitude for every coordinate: the constant modes move
        // by about it, the higher harmonics are smaller but resolved at that step.
        let amp = x[1].hypot(x[2]).max(1e-9);
        let mut out = vec![amp; nu];
        out[nu - 1] = x[nu - 1].abs().max(self.speed_scale(fr));
        out
    }

    /// Initial guess: the free stator's forced response at the operating
    /// harmonic, rotor static, speed from the load (speed mode) or 0.6 of the
    /// rigid-rotor bound.
    pub fn initial_guess(&self, op: &OperatingPoint) -> Result<Vec<f64>, SteadyError> {
        let fr = self.frame(op)?;
        let m = self.model;
        let n = m.geometry.n_waves;
        let (c, s) = (FourierBasis::cos_index(n), FourierBasis::sin_index(n));
        let mm = &m.stator_matrices;
        let w = fr.omega;
        // (k - m w^2) q + s w d J q = f  with J (a, b) = (-b, a).
        let kk = mm.stiffness[(c, c)] - w * w * mm.mass[(c, c)];
        let dd = fr.direction * w * mm.damping[(c, c)];
        let pz = &m.piezo;
        let f = [
            pz.forcing_a[c] * fr.va0 + pz.forcing_b[c] * fr.vb0,
            pz.forcing_a[s] * fr.va0 + pz.forcing_b[s] * fr.vb0,
        ];
        // complex (kk + i dd) z = f
        let den = kk * kk + dd * dd;
        let za = (kk * f[0] + dd * f[1]) / den;
        let zb = (kk * f[1] - dd * f[0]) / den;
        let mut x = vec![0.0; self.unknown_count()];
        x[1] = za;
        x[2] = zb;
        let amp = za.hypot(zb);
        let nu = x.len();
        x[nu - 1] = match fr.c_target {
            Some(c) => c,
            None => {
                -fr.direction
                    * 0.6
                    * m.stator.contact_offset_m
                    * m.geometry.operating_wave_number()
                    * amp
                    * w
            }
        };
        Ok(x)
    }

    /// Solves the steady state at `op`, from `guess` (unknown vector) or the
    /// built-in initial guess (the free stator's forced response, which
    /// converges well above resonance only: near it use
    /// [`SteadySolver::solve_swept_down`]).
    pub fn solve(
        &mut self,
        op: &OperatingPoint,
        guess: Option<&[f64]>,
    ) -> Result<SteadyState, SteadyError> {
        let fr = self.frame(op)?;
        let mut x = match guess {
            Some(g) if g.len() == self.unknown_count() => g.to_vec(),
            _ => self.initial_guess(op)?,
        };
        self.project_axial(&fr, &mut x)?;
        let iterations = self.newton(&fr, op, &mut x)?;
        self.finish(&fr, op, &x, iterations)
    }

    /// The state at given unknowns without iterating (a converged point of a
    /// branch, turning points included, where a Newton solve at fixed
    /// parameter would meet a singular Jacobian).
    pub fn state_at(
        &mut self,
        op: &OperatingPoint,
        unknowns: &[f64],
    ) -> Result<SteadyState, SteadyError> {
        let fr = self.frame(op)?;
        self.finish(&fr, op, unknowns, 0)
    }

    /// Puts the constant modes on the axial balance for the other unknowns
    /// held fixed: with the gap `g = q_r0 - q_s0` (the normal force `N(g)`
    /// falls with it) the constant-mode equations read
    /// `K_s00 q_s0 + N - N0 = 0`, `K_r00 q_r0 - (N - N0) - F_pre = 0`, so
    /// `phi(g) = K_r00 K_s00 g - K_s00 (N - N0 + F_pre) - K_r00 (N - N0) = 0`,
    /// increasing in `g`: solved by bracketed false position (Illinois).
    /// The penetration depth (~0.1 um) is far below the amplitude, so
    /// without this a Newton step moves the rotor through the stator.
    fn project_axial(&mut self, fr: &Frame, x: &mut [f64]) -> Result<(), SteadyError> {
        if self.options.lifted_rotor {
            return Ok(());
        }
        let ns = self.stator_coords.len();
        let ks = self.model.stator_matrices.stiffness[(0, 0)];
        let kr = self.model.rotor_matrices.stiffness[(0, 0)];
        let n0 = self.static_normal_n;
        let fp = fr.preload_force_n;
        let amp = x[1].hypot(x[2]).max(1e-12);
        let mut ev = Eval::default();
        let mut phi = |this: &mut Self, g: f64, x: &mut [f64]| -> Result<(f64, f64), SteadyError> {
            // Constant modes from N at this gap: the contact sees only the gap.
            x[ns] = x[0] + g;
            this.evaluate(fr, x, &mut ev, true)?;
            let dn = this.trial.normal_resultant() - n0;
            let v = kr * ks * g - ks * (dn + fp) - kr * dn;
            let scale =
                (kr * ks * g).abs() + ks * (dn.abs() + fp.abs() + n0) + kr * (dn.abs() + n0);
            Ok((v, scale))
        };
        let finish = |this: &Self, g: f64, x: &mut [f64]| {
            let dn = this.trial.normal_resultant() - n0;
            x[0] = -dn / ks;
            x[ns] = x[0] + g;
        };
        let g0 = x[ns] - x[0];
        let (f0, sc) = phi(self, g0, x)?;
        if f0.abs() <= 1e-15 * sc {
            finish(self, g0, x);
            return Ok(());
        }
        // Bracket: phi increases with g.
        let dir = if f0 < 0.0 { 1.0 } else { -1.0 };
        let mut step = 1e-3 * amp;
        let (mut a, mut fa) = (g0, f0);
        let (mut b, mut fb);
        let mut tries = 0;
        loop {
            b = a + dir * step;
            fb = phi(self, b, x)?.0;
            if fb.signum() != fa.signum() {
                break;
            }
            a = b;
            fa = fb;
            step *= 4.0;
            tries += 1;
            if tries > 40 {
                return Err(SteadyError::NotStationary(
                    "axial balance not bracketed".into(),
                ));
            }
        }
        // Illinois.
        let mut side = 0;
        let mut g = b;
        for _ in 0..100 {
            g = (a * fb - b * fa) / (fb - fa);
            if !(g > a.min(b) && g < a.max(b)) {
                g = 0.5 * (a + b);
            }
            let (fg, scg) = phi(self, g, x)?;
            if fg.abs() <= 1e-15 * scg || (b - a).abs() <= 1e-15 * amp {
                break;
            }
            if fg.signum() == fb.signum() {
                b = g;
                fb = fg;
                if side == -1 {
                    fa *= 0.5;
                }
                side = -1;
            } else {
                a = g;
                fa = fg;
                if side == 1 {
                    fb *= 0.5;
                }
                side = 1;
            }
        }
        // `trial` holds the contact at `g` (the last evaluation).
        finish(self, g, x);
        Ok(())
    }

    fn describe(&self, op: &OperatingPoint) -> String {
        let load = match op.load {
            SteadyLoad::Speed { speed_rpm } => format!("speed {speed_rpm} rpm"),
            SteadyLoad::Torque { torque_nm } => format!("torque {torque_nm} N m"),
        };
        format!(
            "{} Hz, {} V / {} V, phase {} deg, preload {} N, {load}",
            op.frequency_hz, op.voltage_a_v, op.voltage_b_v, op.phase_deg, op.preload_n
        )
    }

    fn equation_name(&self, i: usize) -> String {
        let ns = self.stator_coords.len();
        let nr = self.rotor_coords.len();
        let coord = |idx: usize| {
            let j = FourierBasis::harmonic_of(idx);
            if j == 0 {
                "constant".to_string()
            } else if idx % 2 == 1 {
                format!("cos {j}")
            } else {
                format!("sin {j}")
            }
        };
        if i < ns {
            format!("stator {}", coord(self.stator_coords[i]))
        } else if i < ns + nr {
            format!("rotor {}", coord(self.rotor_coords[i - ns]))
        } else {
            "rigid rotor".into()
        }
    }

    /// Forward-difference Jacobian of the scaled residual (rows divided by
    /// `row_scale`, columns multiplied by `col`), at `x` whose residual is `ev`.
    pub(crate) fn jacobian(
        &mut self,
        fr: &Frame,
        x: &[f64],
        ev: &Eval,
        row_scale: &[f64],
        col: &[f64],
    ) -> Result<DMatrix<f64>, SteadyError> {
        let nu = x.len();
        let mut jac = DMatrix::zeros(nu, nu);
        let mut xp = x.to_vec();
        let mut evp = Eval::default();
        let h_rel = self.options.difference_step;
        for j in 0..nu {
            let h = h_rel * col[j];
            xp[j] = x[j] + h;
            self.evaluate(fr, &xp, &mut evp, true)?;
            xp[j] = x[j];
            for i in 0..nu {
                jac[(i, j)] = (evp.r[i] - ev.r[i]) / h * col[j] / row_scale[i];
            }
        }
        Ok(jac)
    }

    /// Damped Newton on the unknowns (in place); returns the iterations used.
    fn newton(
        &mut self,
        fr: &Frame,
        op: &OperatingPoint,
        x: &mut [f64],
    ) -> Result<usize, SteadyError> {
        let tol = self.options.tolerance;
        let mut ev = Eval::default();
        self.evaluate(fr, x, &mut ev, false)?;
        std::mem::swap(&mut self.sol, &mut self.trial);
        let mut it = 0;
        loop {
            let (norm, at) = ev.norm_max();
            if norm <= tol {
                return Ok(it);
            }
            if it >= self.options.max_iterations || !norm.is_finite() {
                return Err(SteadyError::NotConverged {
                    point: self.describe(op),
                    residual: norm,
                    tolerance: tol,
                    iterations: it,
                    equation: self.equation_name(at),
                });
            }
            it += 1;
            if std::env::var_os("USM_STEADY_DEBUG").is_some() {
                eprintln!(
                    "newton {it}: {norm:.3e} at {} (residual {:.3e}, scale {:.3e}) amp {:.4e} rot0 {:.4e} st0 {:.4e}",
                    self.equation_name(at),
                    ev.r[at],
                    ev.scale[at],
                    x[1].hypot(x[2]),
                    x[self.stator_coords.len()],
                    x[0]
                );
            }
            let row = ev.scale.clone();
            let col = self.column_scales(fr, x);
            let jac = self.jacobian(fr, x, &ev, &row, &col)?;
            let rhs = DVector::from_iterator(x.len(), ev.r.iter().zip(&row).map(|(r, s)| -r / s));
            let Some(dz) = jac.lu().solve(&rhs) else {
                return Err(SteadyError::NotConverged {
                    point: self.describe(op),
                    residual: norm,
                    tolerance: tol,
                    iterations: it,
                    equation: "singular Jacobian".into(),
                });
            };
            let merit = |e: &Eval| -> f64 {
                e.r.iter()
                    .zip(&row)
                    .map(|(r, s)| (r / s).powi(2))
                    .sum::<f64>()
            };
            let m0 = merit(&ev);
            let mut t = 1.0;
            let mut evt = Eval::default();
            let mut xt = x.to_vec();
            let mut accepted = false;
            for _ in 0..30 {
                for i in 0..x.len() {
                    xt[i] = x[i] + t * dz[i] * col[i];
                }
                if self.project_axial(fr, &mut xt).is_ok()
                    && self.evaluate(fr, &xt, &mut evt, true).is_ok()
                    && merit(&evt) < m0
                {
                    accepted = true;
                    break;
                }
                t *= 0.5;
            }
            // No descent below the contact solver's noise floor (~1e-10
            // relative near full contact): the state is converged as far
            // as the resultants allow; its residual is reported.
            if !accepted && norm <= NOISE_FLOOR_TOLERANCE {
                return Ok(it);
            }
            if !accepted {
                return Err(SteadyError::NotConverged {
                    point: self.describe(op),
                    residual: norm,
                    tolerance: tol,
                    iterations: it,
                    equation: format!(
                        "{} (no descent along the Newton step)",
                        self.equation_name(at)
                    ),
                });
            }
            if std::env::var_os("USM_STEADY_DEBUG").is_some() {
                eprintln!("   step t = {t}, merit {m0:.3e} -> {:.3e}", merit(&evt));
            }
            x.copy_from_slice(&xt);
            ev = evt;
            std::mem::swap(&mut self.sol, &mut self.trial);
        }
    }

    /// The residual at the unknowns `x` in the frame `fr`, into `ev`; the
    /// contact solve starts from the last one and becomes the next start.
    pub(crate) fn wave_frame_residual(
        &mut self,
        fr: &Frame,
        x: &[f64],
        ev: &mut Eval,
    ) -> Result<(), SteadyError> {
        self.evaluate(fr, x, ev, true)?;
        std::mem::swap(&mut self.sol, &mut self.trial);
        Ok(())
    }

    /// `dR_i / dx_j` at `x` (residual `ev`), by forward differences on the
    /// unknowns' own scales.
    pub(crate) fn wave_frame_jacobian(
        &mut self,
        fr: &Frame,
        x: &[f64],
        ev: &Eval,
    ) -> Result<DMatrix<f64>, SteadyError> {
        let col = self.column_scales(fr, x);
        let ones = vec![1.0; x.len()];
        let mut jac = self.jacobian(fr, x, ev, &ones, &col)?;
        for (j, c) in col.iter().enumerate() {
            jac.column_mut(j).scale_mut(1.0 / c);
        }
        Ok(jac)
    }

    /// Residual of every equation at `state` (recomputed with a cold contact
    /// solve) and its scale (the sum of the magnitudes of its terms), in
    /// unknown order (stationary stator coordinates, rotor coordinates, rigid rotor).
    pub fn residuals(&mut self, state: &SteadyState) -> Result<(Vec<f64>, Vec<f64>), SteadyError> {
        let fr = self.frame(&state.point)?;
        let mut ev = Eval::default();
        self.evaluate(&fr, &state.unknowns, &mut ev, false)?;
        Ok((ev.r, ev.scale))
    }

    /// Generalized contact forces of the last converged state: stator, rotor, rigid.
    pub fn contact_forces(&self) -> (Vec<f64>, Vec<f64>, f64) {
        (
            self.sol.stator_forces().to_vec(),
            self.sol.rotor_forces().to_vec(),
            self.sol.rotor_rigid_force(),
        )
    }

    /// The static layer precompression (m) the contact solver is given.
    pub fn precompression_m(&self) -> f64 {
        self.precompression_m
    }
}

/// `out = -v_w d(q)/dx` (the rate of a pattern travelling at `v_w`), in place.
fn rate_into(basis: &FourierBasis, q: &[f64], wave_speed_m_s: f64, out: &mut [f64]) {
    let k = basis.wave_number();
    out[0] = 0.0;
    for j in 1..=basis.harmonics {
        let kj = j as f64 * k;
        let (a, b) = (q[2 * j - 1], q[2 * j]);
        out[2 * j - 1] = -wave_speed_m_s * kj * b;
        out[2 * j] = wave_speed_m_s * kj * a;
    }
}
