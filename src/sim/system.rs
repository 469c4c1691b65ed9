//! The motor as an ODE system: state layout, right-hand side, energies, observables.
//!
//! State (deviation from the static preloaded equilibrium):
//! `[q_s | q_r | v_s | v_r | c | c_dot | u_1..u_P | modes | energy accumulators]`,
//! the modes (stick 0, slip direction +-1 per layer point) with the
//! switched Coulomb law, or the contact modes (free 0, in contact 1) with
//! point pressures and the other laws: they are constant between located
//! events, so the sampled states carry the modes they were computed with.
//! The accumulators integrate the electrical input, each loss mechanism, the
//! output work and the work of a scheduled preload, so the power balance can
//! be checked against the stored energy computed from the state
//! ([`energy_balance_residual`]).

use std::sync::Arc;

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
use rustfft::{num_complex::Complex64, Fft, FftPlanner};
use serde::Serialize;

use super::drive::{DriveWaveform, Excitation, Signal, Voltages};
use super::layer::{
    Fields, LayerModel, LayerWorkspace, TransientFriction, Zone, CONTACT_FREE, CONTACT_IN,
    MODE_STICK,
};
use super::profile::RhsStage;
use crate::integrate::{Direction, EventAction, OdeSystem};
use crate::model::{FourierBasis, Model};
use crate::scenario::{FrictionLawName, LoadMode, Quantity, Scenario, ScenarioError, Waveform};

/// Energy accumulators, in state order. `input_j` and `preload_work_j` are
/// work done on the motor; the others leave it (losses, output work).
pub const ENERGY_NAMES: [&str; 9] = [
    "input_j",
    "stator_damping_j",
    "rotor_damping_j",
    "slip_j",
    "layer_normal_viscous_j",
    "layer_shear_viscous_j",
    "layer_exit_release_j",
    "output_j",
    "preload_work_j",
];

/// Index in [`ENERGY_NAMES`] of the exit release. Its state accumulator
/// integrates the bounded elastic power into the normal layer,
/// `integral s k_N eps R_N`, from `E_n(0)`; the release is that minus
/// `E_n(t)` ([`MotorSystem::energy_account`], `LayerModel::normal_stored_energy`).
pub const EXIT_RELEASE: usize = 6;

/// Indices in [`ENERGY_NAMES`] of the work done on the motor.
pub const SUPPLIED_ENERGIES: [usize; 2] = [0, 8];

/// `supplied - stored change - dissipated - output` from the accumulators
/// (in [`ENERGY_NAMES`] order) and the change of stored energy.
pub fn energy_balance_residual(accumulators: &[f64], stored_change_j: f64) -> f64 {
    accumulators
        .iter()
        .enumerate()
        .map(|(i, e)| {
            if SUPPLIED_ENERGIES.contains(&i) {
                *e
            } else {
                -e
            }
        })
        .sum::<f64>()
        - stored_change_j
}

/// Index in [`ENERGY_NAMES`] of the output work (negative when the load
/// drives the motor: the dragging and braking quadrants).
pub const OUTPUT_ENERGY: usize = 7;

/// Work the rig has done on the motor: the negative part of the net output work.
pub fn rig_work(accumulators: &[f64]) -> f64 {
    (-accumulators[OUTPUT_ENERGY]).max(0.0)
}

/// Scale of the balance: the magnitudes of the works done on the motor
/// (electrical input, preload work) plus the rig's work where the load
/// supplies energy.
pub fn energy_supplied_scale(accumulators: &[f64]) -> f64 {
    SUPPLIED_ENERGIES
        .iter()
        .map(|&i| accumulators[i].abs())
        .sum::<f64>()
        + rig_work(accumulators)
}

/// Per harmonic `1..=N` of one body (index `j - 1`): the power the contact's
/// normal elastic pressure, its viscous pressure and its tangential stress
/// feed into the harmonic, the damping's (negative) power, and the energy.
#[derive(Debug, Clone, Default, Serialize)]
pub struct BodyHarmonicPowers {
    pub normal_elastic_w: Vec<f64>,
    pub normal_viscous_w: Vec<f64>,
    pub tangential_w: Vec<f64>,
    pub damping_w: Vec<f64>,
    pub energy_j: Vec<f64>,
}

/// [`MotorSystem::harmonic_powers`].
#[derive(Debug, Clone, Default, Serialize)]
pub struct HarmonicPowers {
    pub stator: BodyHarmonicPowers,
    pub rotor: BodyHarmonicPowers,
}

/// Index ranges of the state vector.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub ns: usize,
    pub nr: usize,
    pub points: usize,
    /// Point modes in the state: `points` with the switched Coulomb law or
    /// with contact modes (point pressures), else 0.
    pub modes: usize,
}

impl Layout {
    pub fn qs(&self) -> std::ops::Range<usize> {
        0..self.ns
    }
    pub fn qr(&self) -> std::ops::Range<usize> {
        self.ns..self.ns + self.nr
    }
    pub fn vs(&self) -> std::ops::Range<usize> {
        let o = self.ns + self.nr;
        o..o + self.ns
    }
    pub fn vr(&self) -> std::ops::Range<usize> {
        let o = 2 * self.ns + self.nr;
        o..o + self.nr
    }
    pub fn c(&self) -> usize {
        2 * (self.ns + self.nr)
    }
    pub fn cd(&self) -> usize {
        self.c() + 1
    }
    pub fn shear(&self) -> std::ops::Range<usize> {
        let o = self.c() + 2;
        o..o + self.points
    }
    pub fn modes(&self) -> std::ops::Range<usize> {
        let o = self.c() + 2 + self.points;
        o..o + self.modes
    }
    pub fn energy(&self) -> std::ops::Range<usize> {
        let o = self.c() + 2 + self.points + self.modes;
        o..o + ENERGY_NAMES.len()
    }
    pub fn dim(&self) -> usize {
        self.energy().end
    }
}

/// Relative margin of the static over the kinetic coefficient when a
/// scenario gives them equal (see [`transient_friction`]).
pub const EQUAL_COEFFICIENT_MARGIN: f64 = 1e-9;

/// Rotor loading in time.
#[derive(Debug, Clone)]
pub enum Load {
    /// Load torque (N m) opposing the forward-wave driving direction.
    Torque(Signal),
    /// Prescribed speed (rpm), positive in the forward-wave driving direction.
    Speed(Signal),
}

/// Everything the right-hand side needs, with preallocated buffers.
pub struct MotorSystem<'m> {
    pub model: &'m Model,
    pub layer: LayerModel,
    pub excitation: Excitation,
    pub load: Load,
    pub layout: Layout,
    /// Preload schedule (N, full ring); starts at the model's static preload.
    pub preload_n: Signal,
    /// Generalized force on the rotor's constant mode per N of preload above
    /// the static one (see [`MotorSystem::preload_force`]).
    preload_force_per_n: f64,
    mass_s: Cholesky<f64, Dyn>,
    /// `(mass, damping, stiffness)` diagonals where all three matrices are
    /// diagonal (the uniform ring): the O(n) path of the right-hand side.
    diagonal_s: Option<Diagonals>,
    diagonal_r: Option<Diagonals>,
    mass_r: Cholesky<f64, Dyn>,
    /// Contact forces at the static equilibrium (subtracted: deviation form).
    static_stator_force: Vec<f64>,
    static_rotor_force: Vec<f64>,
    pub ws: LayerWorkspace,
    force_s: DVector<f64>,
    force_r: DVector<f64>,
    tmp_s: DVector<f64>,
    tmp_r: DVector<f64>,
    /// The topology signature of the last right-hand side and its key
    /// (`t`, then the structural state the zones depend on): DOPRI5's last
    /// stage is the step's end, so the signature the integrator asks there
    /// needs no second zone search.
    zone_key: Vec<f64>,
    zone_signature: Option<u64>,
    /// Metres of rotor travel per radian, and N m per N of model force.
    pub radius_m: f64,
    pub torque_per_model_force_m: f64,
    /// The inverse FFT over the speed bounds' grid of `64 H` points.
    bounds_fft: Arc<dyn Fft<f64>>,
}

/// The transient friction law of a scenario.
pub fn transient_friction(scenario: &Scenario) -> Result<TransientFriction, ScenarioError> {
    let f = &scenario.friction;
    Ok(match f.law {
        // Coulomb is integrated with per-point modes and located switches
        // (frozen modes keep every Runge-Kutta step smooth: measured 2.7x
        // fewer rhs evaluations than the continuous clamp, whose kinks the
        // step control has to find). Equal coefficients get a static
        // threshold 1e-9 above the kinetic one, so a point that just stuck
        // does not restart exactly on its stick/slip surface (g = 0); the
        // threshold shift moves a switch by ~1e-9 of the stress's time scale.
        FrictionLawName::Coulomb => TransientFriction::CoulombSwitched {
            mu_static: f
                .mu_static
                .max(f.mu_kinetic * (1.0 + EQUAL_COEFFICIENT_MARGIN)),
            mu_kinetic: f.mu_kinetic,
        },
        FrictionLawName::Smoothed => TransientFriction::Smoothed {
            mu0: f.mu0,
            a: f.a_s2_m2,
            alpha: f.alpha_s_m,
        },
        FrictionLawName::Slip => TransientFriction::Slip { mu: f.mu_kinetic },
    })
}

impl<'m> MotorSystem<'m> {
    pub fn new(
        model: &'m Model,
        excitation: Excitation,
        load: Load,
        points: usize,
    ) -> Result<Self, ScenarioError> {
        let friction = transient_friction(&model.scenario)?;
        Self::with_friction(model, excitation, load, points, friction)
    }

    /// As [`MotorSystem::new`] with a given transient friction law (for
    /// example the continuous Coulomb clamp, to compare formulations).
    pub fn with_friction(
        model: &'m Model,
        excitation: Excitation,
        load: Load,
        points: usize,
        friction: TransientFriction,
    ) -> Result<Self, ScenarioError> {
        let pressure = model.scenario.simulation.layer_pressure;
        Self::with_layer(model, excitation, load, points, friction, pressure)
    }

    /// As [`MotorSystem::with_friction`] with the layer points' pressure
    /// sampling given (the Floquet map, whose fixed steps have no events,
    /// keeps the cell averages).
    pub fn with_layer(
        model: &'m Model,
        excitation: Excitation,
        load: Load,
        points: usize,
        friction: TransientFriction,
        pressure: crate::scenario::LayerPressure,
    ) -> Result<Self, ScenarioError> {
        if model.layer.relaxation_time_s <= 0.0 {
            return Err(ScenarioError::field(
                "motor.layer_relaxation_time_s",
                model.layer.relaxation_time_s,
                "> 0 for the transient simulator (its shear state relaxes with it)",
            ));
        }
        let sb = &model.stator_basis;
        let rb = &model.rotor_basis;
        let mut layer = LayerModel::new(
            model.geometry.strip_width_m,
            model.layer.normal_stiffness_n_m3,
            model.layer.shear_stiffness_n_m3,
            model.layer.relaxation_time_s,
            model.stator.contact_offset_m,
            model.rotor.contact_offset_m,
            model.static_state.layer_compression_m,
            model.geometry.model_length_m,
            points,
            friction,
            sb.harmonics.max(rb.harmonics),
        );
        layer.lifted = model.scenario.model.free_stator;
        layer.pressure_sampling = pressure;
        let switched = matches!(friction, TransientFriction::CoulombSwitched { .. });
        let layout = Layout {
            ns: sb.dim(),
            nr: rb.dim(),
            points,
            modes: if switched || layer.carries_contact_modes() {
                points
            } else {
                0
            },
        };
        let mut ws = layer.workspace(sb.dim(), rb.dim());
        let zs = vec![0.0; sb.dim()];
        let zr = vec![0.0; rb.dim()];
        let zero_shear = vec![0.0; points];
        let f0 = Fields {
            stator_q: &zs,
            stator_v: &zs,
            rotor_q: &zr,
            rotor_v: &zr,
            rotor_position_m: 0.0,
            rotor_speed_m_s: 0.0,
        };
        layer.evaluate(&f0, &zero_shear, &mut ws);
        let static_stator_force = ws.stator_force.clone();
        let static_rotor_force = ws.rotor_force.clone();
        let mass_s = model
            .stator_matrices
            .mass
            .clone()
            .cholesky()
            .ok_or_else(|| ScenarioError::new("stator mass matrix is not positive definite"))?;
        let mass_r = model
            .rotor_matrices
            .mass
            .clone()
            .cholesky()
            .ok_or_else(|| ScenarioError::new("rotor mass matrix is not positive definite"))?;
        let radius_m = model.geometry.contact_radius_m;
        let f0 = model.scenario.preload.force_n;
        let preload_n = Signal::from_schedule(f0, Quantity::PreloadN, &model.scenario.schedule);
        // The static solve is linear in the preload: at preload F the disc
        // spring's far end sits at (F/F0) w_end(F0). Moving it by Delta adds
        // k_r s L Delta = K_r[0][0] Delta on the rotor's constant mode (basis
        // function 1), so per N: K_r[0][0] w_end(F0) / F0, written without
        // w_end (infinite for k_r = 0). Negative: towards the stator.
        let preload_force_per_n = (model.rotor_matrices.stiffness[(0, 0)]
            * model.static_state.rotor_q[0]
            - model.model_preload_n)
            / f0;
        Ok(Self {
            model,
            layer,
            excitation,
            load,
            layout,
            preload_n,
            preload_force_per_n,
            mass_s,
            diagonal_s: Diagonals::of(&model.stator_matrices),
            diagonal_r: Diagonals::of(&model.rotor_matrices),
            mass_r,
            static_stator_force,
            static_rotor_force,
            ws,
            force_s: DVector::zeros(sb.dim()),
            force_r: DVector::zeros(rb.dim()),
            tmp_s: DVector::zeros(sb.dim()),
            tmp_r: DVector::zeros(rb.dim()),
            zone_key: vec![0.0; layout.shear().start + 1],
            zone_signature: None,
            radius_m,
            torque_per_model_force_m: radius_m / model.geometry.ring_fraction,
            bounds_fft: FftPlanner::new().plan_fft_inverse(bounds_grid_points(model)),
        })
    }

    /// Initial state: the static equilibrium (all deviations zero, rotor at
    /// rest, every layer point sticking: mode 0; with contact modes, in
    /// contact where a zone covers it). The scenario's `[initial]` state
    /// (rest by default): the seeded random perturbation on every harmonic
    /// but the operating one (stator first, then rotor, harmonics in
    /// increasing order, one random phase each), plus the explicit modal
    /// displacements and velocities.
    pub fn initial_state(&mut self) -> Vec<f64> {
        use rand_chacha::rand_core::{Rng, SeedableRng};
        let mut y = vec![0.0; self.layout.dim()];
        let init = &self.model.scenario.initial;
        let l = self.layout;
        let n_op = self.model.geometry.n_waves;
        let (qs, qr) = (l.qs().start, l.qr().start);
        let (vs, vr) = (l.vs().start, l.vr().start);
        if let (Some(seed), true) = (init.seed, init.perturbation_m > 0.0) {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            for (offset, dim) in [(qs, l.ns), (qr, l.nr)] {
                for j in 1..=(dim - 1) / 2 {
                    let phase = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
                        * 2.0
                        * std::f64::consts::PI;
                    if j == n_op {
                        continue;
                    }
                    y[offset + FourierBasis::cos_index(j)] = init.perturbation_m * phase.cos();
                    y[offset + FourierBasis::sin_index(j)] = init.perturbation_m * phase.sin();
                }
            }
        }
        for (modes, q0, v0) in [(&init.stator, qs, vs), (&init.rotor, qr, vr)] {
            for m in modes {
                let j = m.harmonic as usize;
                if j == 0 {
                    y[q0] += m.cos_m;
                    y[v0] += m.cos_velocity_m_s;
                    continue;
                }
                y[q0 + FourierBasis::cos_index(j)] += m.cos_m;
                y[q0 + FourierBasis::sin_index(j)] += m.sin_m;
                y[v0 + FourierBasis::cos_index(j)] += m.cos_velocity_m_s;
                y[v0 + FourierBasis::sin_index(j)] += m.sin_velocity_m_s;
            }
        }
        y[l.cd()] = self.speed_m_s_from_rpm(init.rotor_speed_rpm);
        self.start_contact_modes(0.0, &mut y);
        y
    }

    /// Per-point shear rates of the last evaluation: the smoothed law's
    /// warm start, the only memory of the right-hand side besides the state
    /// (a checkpoint stores it so a resumed run is bit-identical).
    pub fn warm_start_rates(&self) -> &[f64] {
        &self.ws.point_rate_m_s
    }

    pub fn set_warm_start_rates(&mut self, rates: &[f64]) {
        if rates.len() == self.ws.point_rate_m_s.len() {
            self.ws.point_rate_m_s.copy_from_slice(rates);
        }
    }

    /// Whether the layer points switch by located events (switched Coulomb).
    pub fn has_point_modes(&self) -> bool {
        self.layout.modes > 0
    }

    /// Rotor speed in the model's x-convention from a speed in rpm (motor convention).
    pub fn speed_m_s_from_rpm(&self, rpm: f64) -> f64 {
        -rpm * 2.0 * std::f64::consts::PI / 60.0 * self.radius_m
    }

    fn fields<'a>(&self, y: &'a [f64], cd: f64) -> Fields<'a> {
        let l = &self.layout;
        Fields {
            stator_q: &y[l.qs()],
            stator_v: &y[l.vs()],
            rotor_q: &y[l.qr()],
            rotor_v: &y[l.vr()],
            rotor_position_m: y[l.c()],
            rotor_speed_m_s: cd,
        }
    }

    /// Extra generalized force (N) on the rotor's constant mode from the preload
    /// schedule at `t`, zero at the static preload. The spring end moves so
    /// that the contact carries the scheduled preload at rest (the static
    /// state `Model::build` gives for that preload is an equilibrium); the
    /// spring keeps its stiffness.
    pub fn preload_force(&self, t: f64) -> f64 {
        (self.preload_n.value(t) - self.model.scenario.preload.force_n) * self.preload_force_per_n
    }

    /// Times where a schedule (voltages, frequency, phase, load, preload) has
    /// a step or a kink, sorted, without repeats.
    pub fn schedule_breakpoints(&self) -> Vec<f64> {
        let x = &self.excitation;
        let load = match &self.load {
            Load::Torque(s) | Load::Speed(s) => s,
        };
        let mut b: Vec<f64> = [
            &x.frequency_hz,
            &x.voltage_a_v,
            &x.voltage_b_v,
            &x.phase_deg,
            load,
            &self.preload_n,
        ]
        .iter()
        .flat_map(|s| s.breakpoints())
        .collect();
        b.sort_by(f64::total_cmp);
        b.dedup();
        b
    }

    /// Rotor speed at `(t, y)`: prescribed in speed mode, the state otherwise.
    pub fn rotor_speed(&self, t: f64, y: &[f64]) -> f64 {
        match &self.load {
            Load::Speed(s) => self.speed_m_s_from_rpm(s.value(t)),
            Load::Torque(_) => y[self.layout.cd()],
        }
    }

    /// Electrode currents `(I_A, I_B)`: clamped plus motional part.
    pub fn currents(&self, v: &Voltages, stator_v: &[f64]) -> (f64, f64) {
        let c = &self.model.piezo.capacitance_f;
        let fa = &self.model.piezo.forcing_a;
        let fb = &self.model.piezo.forcing_b;
        let mot_a: f64 = fa.iter().zip(stator_v).map(|(f, v)| f * v).sum();
        let mot_b: f64 = fb.iter().zip(stator_v).map(|(f, v)| f * v).sum();
        (
            c[0][0] * v.a_rate_v_s + c[0][1] * v.b_rate_v_s + mot_a,
            c[1][0] * v.a_rate_v_s + c[1][1] * v.b_rate_v_s + mot_b,
        )
    }

    /// Starts the exit-release accumulator of a fresh state at the normal
    /// layer energy `E_n` (see [`EXIT_RELEASE`]).
    pub fn start_accumulators(&mut self, t: f64, y: &mut [f64]) {
        let e_n = self.normal_layer_energy(t, y);
        y[self.layout.energy().start + EXIT_RELEASE] = e_n;
    }

    /// Normal elastic energy of the layer over the zones at `(t, y)` (J).
    pub fn normal_layer_energy(&mut self, t: f64, y: &[f64]) -> f64 {
        let cd = self.rotor_speed(t, y);
        let f = self.fields(y, cd);
        self.layer.find_zones(&f, &mut self.ws);
        self.layer.normal_stored_energy(&f, &self.ws)
    }

    /// The exit release power from the exit edges' speeds at `(t, y)` (W),
    /// singular where an exit edge turns tangent: a diagnostic for checking
    /// the bounded form (Leibniz: `dE_n/dt = integral s k_N eps R_N - P_exit`).
    pub fn exit_flux_power(&mut self, t: f64, y: &[f64]) -> f64 {
        let mut dydt = vec![0.0; self.layout.dim()];
        self.evaluate(t, y, &mut dydt);
        let l = self.layout;
        let cd = self.rotor_speed(t, y);
        let f = self.fields(y, cd);
        self.layer
            .exit_flux_power(&f, &dydt[l.vs()], &dydt[l.vr()], dydt[l.cd()], &self.ws)
    }

    /// Power into each harmonic of the stator and rotor at `(t, y)`, by the
    /// contact's parts and the damping, and the harmonic's own energy: the
    /// ledger of a growing harmonic. Harmonic `j`'s entries sum
    /// its cos and sin coordinates; the energy is `(m v^2 + k q^2) / 2` with
    /// the uncoupled diagonal matrices (the uniform ring's).
    pub fn harmonic_powers(&mut self, t: f64, y: &[f64]) -> HarmonicPowers {
        let mut dydt = vec![0.0; self.layout.dim()];
        // A diagnostic: the run's trajectory must not see its evaluation
        // through the smoothed law's warm start.
        let rates = self.ws.point_rate_m_s.clone();
        self.ws.split_forces = true;
        self.evaluate(t, y, &mut dydt);
        self.ws.split_forces = false;
        self.ws.point_rate_m_s.copy_from_slice(&rates);
        let l = self.layout;
        let ws = &self.ws;
        let body = |matrices: &crate::model::matrices::StructuralMatrices,
                    total: &[f64],
                    normal: &[f64],
                    viscous: &[f64],
                    q: &[f64],
                    v: &[f64]| {
            let harmonics = (q.len() - 1) / 2;
            let mut out = BodyHarmonicPowers::default();
            for j in 1..=harmonics {
                let (mut el, mut vi, mut ta, mut da, mut en) = (0.0, 0.0, 0.0, 0.0, 0.0);
                for i in [FourierBasis::cos_index(j), FourierBasis::sin_index(j)] {
                    vi += viscous[i] * v[i];
                    el += (normal[i] - viscous[i]) * v[i];
                    ta += (total[i] - normal[i]) * v[i];
                    da -= matrices.damping[(i, i)] * v[i] * v[i];
                    en += 0.5
                        * (matrices.mass[(i, i)] * v[i] * v[i]
                            + matrices.stiffness[(i, i)] * q[i] * q[i]);
                }
                out.normal_elastic_w.push(el);
                out.normal_viscous_w.push(vi);
                out.tangential_w.push(ta);
                out.damping_w.push(da);
                out.energy_j.push(en);
            }
            out
        };
        HarmonicPowers {
            stator: body(
                &self.model.stator_matrices,
                &ws.stator_force,
                &ws.stator_force_normal,
                &ws.stator_force_viscous,
                &y[l.qs()],
                &y[l.vs()],
            ),
            rotor: body(
                &self.model.rotor_matrices,
                &ws.rotor_force,
                &ws.rotor_force_normal,
                &ws.rotor_force_viscous,
                &y[l.qr()],
                &y[l.vr()],
            ),
        }
    }

    /// The energy account at `(t, y)`: the works in [`ENERGY_NAMES`] order
    /// (electrical input with the capacitor's exact part, the exit release
    /// from its bounded accumulator) and the total stored energy.
    pub fn energy_account(&mut self, t: f64, y: &[f64]) -> ([f64; ENERGY_NAMES.len()], f64) {
        let mut acc = [0.0; ENERGY_NAMES.len()];
        acc.copy_from_slice(&y[self.layout.energy()]);
        acc[0] = self.input_energy(t, y);
        let (stored, normal) = self.stored_energy_parts(t, y);
        acc[EXIT_RELEASE] -= normal;
        (acc, stored)
    }

    /// Total stored energy at `(t, y)` (J): kinetic, strain, static-force
    /// potential, layer elastic, capacitor.
    pub fn stored_energy(&mut self, t: f64, y: &[f64]) -> f64 {
        self.stored_energy_parts(t, y).0
    }

    /// [`MotorSystem::stored_energy`] and the layer's normal energy `E_n`
    /// in it, from one zone search.
    fn stored_energy_parts(&mut self, t: f64, y: &[f64]) -> (f64, f64) {
        let l = self.layout;
        let m = self.model;
        let quad = |mat: &DMatrix<f64>, x: &[f64]| 0.5 * quadratic_form(mat, x);
        let cd = self.rotor_speed(t, y);
        let mut e = quad(&m.stator_matrices.mass, &y[l.vs()])
            + quad(&m.rotor_matrices.mass, &y[l.vr()])
            + quad(&m.stator_matrices.stiffness, &y[l.qs()])
            + quad(&m.rotor_matrices.stiffness, &y[l.qr()])
            + 0.5 * m.rotor_rigid_mass_kg * cd * cd;
        e += self
            .static_stator_force
            .iter()
            .zip(&y[l.qs()])
            .map(|(f, q)| f * q)
            .sum::<f64>();
        e += self
            .static_rotor_force
            .iter()
            .zip(&y[l.qr()])
            .map(|(f, q)| f * q)
            .sum::<f64>();
        let f = self.fields(y, cd);
        self.layer.find_zones(&f, &mut self.ws);
        let normal = self.layer.normal_stored_energy(&f, &self.ws);
        e += normal + self.layer.shear_stored_energy(&y[l.shear()]);
        // Minus the static layer energy so that the equilibrium has zero energy.
        e -= 0.5
            * self.layer.width_m
            * self.layer.length_m
            * self.layer.normal_stiffness_n_m3
            * self.layer.precompression_m.powi(2);
        (e + self.capacitor_energy(t), normal)
    }

    /// Energy of the clamped capacitance `V^T C V / 2` at `t` (J).
    pub fn capacitor_energy(&self, t: f64) -> f64 {
        let v = self.excitation.at(t);
        let c = &self.model.piezo.capacitance_f;
        0.5 * (c[0][0] * v.a_v * v.a_v + 2.0 * c[0][1] * v.a_v * v.b_v + c[1][1] * v.b_v * v.b_v)
    }

    /// Electrical input energy from 0 to `t`: the integrated motional part
    /// (accumulator `input_j` of the state) plus the clamped capacitance's
    /// part, an exact differential `d(V^T C V / 2)` added in closed form so
    /// that the large reactive exchange with the capacitor (several times
    /// the active power, seed Section 4.4.6) carries no integration error.
    pub fn input_energy(&self, t: f64, y: &[f64]) -> f64 {
        y[self.layout.energy().start] + self.capacitor_energy(t) - self.capacitor_energy(0.0)
    }

    /// Full right-hand side; also leaves the contact results in `self.ws`.
    pub fn evaluate(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Diagnostics {
        self.evaluate_stage(t, y, 0.0, dydt)
    }

    /// [`MotorSystem::evaluate`] at a diagonally implicit stage: the shear
    /// components of `y` hold the explicit part of their stage values (see
    /// [`LayerModel::evaluate_stage`]).
    pub fn evaluate_stage(
        &mut self,
        t: f64,
        y: &[f64],
        gamma_h: f64,
        dydt: &mut [f64],
    ) -> Diagnostics {
        let l = self.layout;
        let model = self.model;
        let volts = self.excitation.at(t);
        let cd = self.rotor_speed(t, y);
        let f = self.fields(y, cd);
        let mut lap =
            self.layer
                .evaluate_stage(&f, &y[l.shear()], &y[l.modes()], gamma_h, &mut self.ws);
        self.zone_key[0] = t;
        self.zone_key[1..].copy_from_slice(&y[..l.shear().start]);
        self.zone_signature = Some(Self::topology_signature(&self.ws));

        // Stator: M a = f_A V_A + f_B V_B + (Q - Q0) - D v - K q.
        let ms = &model.stator_matrices;
        let qs = &y[l.qs()];
        let vs = &y[l.vs()];
        if let Some(d) = &self.diagonal_s {
            for i in 0..l.ns {
                let f = model.piezo.forcing_a[i] * volts.a_v
                    + model.piezo.forcing_b[i] * volts.b_v
                    + self.ws.stator_force[i]
                    - self.static_stator_force[i];
                self.tmp_s[i] = (f - d.damping[i] * vs[i] - d.stiffness[i] * qs[i]) / d.mass[i];
            }
        } else {
            for i in 0..l.ns {
                let mut acc = model.piezo.forcing_a[i] * volts.a_v
                    + model.piezo.forcing_b[i] * volts.b_v
                    + self.ws.stator_force[i]
                    - self.static_stator_force[i];
                for j in 0..l.ns {
                    acc -= ms.damping[(i, j)] * vs[j] + ms.stiffness[(i, j)] * qs[j];
                }
                self.force_s[i] = acc;
            }
            self.tmp_s.copy_from(&self.force_s);
            self.mass_s.solve_mut(&mut self.tmp_s);
        }
        let mr = &model.rotor_matrices;
        let qr = &y[l.qr()];
        let vr = &y[l.vr()];
        let preload_force = self.preload_force(t);
        if let Some(d) = &self.diagonal_r {
            for i in 0..l.nr {
                let mut f = self.ws.rotor_force[i] - self.static_rotor_force[i];
                if i == 0 {
                    f += preload_force;
                }
                self.tmp_r[i] = (f - d.damping[i] * vr[i] - d.stiffness[i] * qr[i]) / d.mass[i];
            }
        } else {
            for i in 0..l.nr {
                let mut acc = self.ws.rotor_force[i] - self.static_rotor_force[i];
                if i == 0 {
                    acc += preload_force;
                }
                for j in 0..l.nr {
                    acc -= mr.damping[(i, j)] * vr[j] + mr.stiffness[(i, j)] * qr[j];
                }
                self.force_r[i] = acc;
            }
            self.tmp_r.copy_from(&self.force_r);
            self.mass_r.solve_mut(&mut self.tmp_r);
        }

        // Rigid rotor: torque mode integrates, speed mode follows the schedule.
        let m_rigid = model.rotor_rigid_mass_kg;
        let (cdd, external_force) = match &self.load {
            Load::Torque(sig) => {
                // A load torque opposes the driving direction (-x for the forward wave).
                let f_load = sig.value(t) / self.torque_per_model_force_m;
                ((self.ws.rigid_force_n + f_load) / m_rigid, f_load)
            }
            Load::Speed(sig) => {
                let a = self.speed_m_s_from_rpm(sig.rate(t));
                (a, m_rigid * a - self.ws.rigid_force_n)
            }
        };

        dydt[l.qs()].copy_from_slice(vs);
        dydt[l.qr()].copy_from_slice(vr);
        dydt[l.vs()].copy_from_slice(self.tmp_s.as_slice());
        dydt[l.vr()].copy_from_slice(self.tmp_r.as_slice());
        dydt[l.c()] = cd;
        dydt[l.cd()] = cdd;
        dydt[l.shear()].copy_from_slice(&self.ws.point_rate_m_s);
        dydt[l.modes()].iter_mut().for_each(|v| *v = 0.0);

        // Powers.
        let (ia, ib) = self.currents(&volts, vs);
        let input = volts.a_v * ia + volts.b_v * ib;
        let c = &model.piezo.capacitance_f;
        let clamped_a = c[0][0] * volts.a_rate_v_s + c[0][1] * volts.b_rate_v_s;
        let clamped_b = c[1][0] * volts.a_rate_v_s + c[1][1] * volts.b_rate_v_s;
        let motional_input = volts.a_v * (ia - clamped_a) + volts.b_v * (ib - clamped_b);
        let stator_damping = match &self.diagonal_s {
            Some(d) => d.damping_power(vs),
            None => quadratic_form(&ms.damping, vs),
        };
        let rotor_damping = match &self.diagonal_r {
            Some(d) => d.damping_power(vr),
            None => quadratic_form(&mr.damping, vr),
        };
        let output = -external_force * cd;
        let e = l.energy();
        let powers = [
            input,
            stator_damping,
            rotor_damping,
            self.ws.slip_power_w,
            self.ws.normal_viscous_power_w,
            self.ws.shear_viscous_power_w,
            // Bounded stand-in for the exit release (see EXIT_RELEASE).
            self.ws.normal_elastic_power_w,
            output,
            preload_force * vr[0],
        ];
        dydt[e].copy_from_slice(&powers);
        // The accumulator integrates the motional input only (see `input_energy`).
        dydt[l.energy().start] = motional_input;
        lap.mark(&mut self.ws.profile, RhsStage::Structure);
        Diagnostics {
            voltages: volts,
            current_a: ia,
            current_b: ib,
            rotor_speed_m_s: cd,
            rigid_force_n: self.ws.rigid_force_n,
            powers,
        }
    }

    /// Contact zones at `(t, y)` (lab coordinates) and whether contact is full.
    pub fn zones_at(&mut self, t: f64, y: &[f64]) -> (Vec<Zone>, bool) {
        let cd = self.rotor_speed(t, y);
        let f = self.fields(y, cd);
        self.layer.find_zones(&f, &mut self.ws);
        (self.ws.zones.clone(), self.ws.full_contact)
    }

    /// Upper bounds of the rotor speed (rpm, motor convention) from the
    /// instantaneous fields. The rigid-rotor bound of seed eq. (3.55):
    /// `a_s v_w max_x (-w_s'')` (at the crests, where w'' < 0), the crest speed of the stator surface
    /// (`a_s k A Omega` for a travelling wave of amplitude A; `v_w` the
    /// operating wave's speed). The flexible-rotor bound: the largest speed
    /// at which a layer point could stick, `max_x (a_s w_s_dot' + b_r
    /// w_r_dot')`: the rotor face's own tangential motion (its bending, `b_r`
    /// below the rotor's neutral axis) adds to the stator surface's.
    pub fn speed_bounds_rpm(&self, t: f64, y: &[f64]) -> (f64, f64) {
        let l = self.layout;
        let m = self.model;
        let (sb, rb) = (&m.stator_basis, &m.rotor_basis);
        let (a_s, b_r) = (self.layer.stator_offset_m, self.layer.rotor_offset_m);
        let wave_speed = self.excitation.frequency_hz.value(t) * m.geometry.wavelength_m;
        let n = bounds_grid_points(m);
        let (qs, vs, vr) = (&y[l.qs()], &y[l.vs()], &y[l.vr()]);
        let (hs, hr) = (sb.harmonics, rb.harmonics);
        // Both fields on the grid `x_i = i L / n` by one inverse FFT: the
        // rigid bound `-a_s v_w w_s''` in the real part, the flexible one
        // `a_s w_s_dot' + b_r w_r_dot'` in the imaginary part. A real series
        // `a cos(j k x) + b sin(j k x)` is `A e^(i j k x) + conj(A) e^(-i j k x)`,
        // `A = (a - i b) / 2`, with `chi' = jk (-sin, cos)`, `chi'' = -(jk)^2 (cos, sin)`.
        let k = self.layer.basis.wave_number();
        let mut spectrum = vec![Complex64::new(0.0, 0.0); n];
        for j in 1..=hs.max(hr) {
            let kj = j as f64 * k;
            let (ic, is) = (FourierBasis::cos_index(j), FourierBasis::sin_index(j));
            let (mut rigid_c, mut rigid_s, mut flexible_c, mut flexible_s) = (0.0, 0.0, 0.0, 0.0);
            if j <= hs {
                rigid_c = a_s * wave_speed * kj * kj * qs[ic];
                rigid_s = a_s * wave_speed * kj * kj * qs[is];
                flexible_c += a_s * kj * vs[is];
                flexible_s -= a_s * kj * vs[ic];
            }
            if j <= hr {
                flexible_c += b_r * kj * vr[is];
                flexible_s -= b_r * kj * vr[ic];
            }
            let rigid = Complex64::new(0.5 * rigid_c, -0.5 * rigid_s);
            let flexible = Complex64::new(0.5 * flexible_c, -0.5 * flexible_s);
            let i = Complex64::new(0.0, 1.0);
            spectrum[j] = rigid + i * flexible;
            spectrum[n - j] = rigid.conj() + i * flexible.conj();
        }
        self.bounds_fft.process(&mut spectrum);
        let (mut rigid, mut flexible) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for z in &spectrum {
            rigid = rigid.max(z.re);
            flexible = flexible.max(z.im);
        }
        let rpm = 60.0 / (2.0 * std::f64::consts::PI * self.radius_m);
        (rigid * rpm, flexible * rpm)
    }

    /// Modal amplitude of the operating (cos, sin) pair of the stator.
    pub fn operating_amplitude(&self, y: &[f64]) -> f64 {
        let n = self.model.geometry.n_waves;
        let q = &y[self.layout.qs()];
        q[FourierBasis::cos_index(n)].hypot(q[FourierBasis::sin_index(n)])
    }
}

/// The speed bounds' grid: 64 points per period of the highest harmonic.
fn bounds_grid_points(model: &Model) -> usize {
    64 * model
        .stator_basis
        .harmonics
        .max(model.rotor_basis.harmonics)
}

/// Diagonals of a structure's mass, damping and stiffness matrices.
#[derive(Debug, Clone)]
struct Diagonals {
    mass: Vec<f64>,
    damping: Vec<f64>,
    stiffness: Vec<f64>,
}

impl Diagonals {
    /// `Some` when all three matrices are exactly diagonal.
    fn of(m: &crate::model::matrices::StructuralMatrices) -> Option<Self> {
        let diagonal = |a: &DMatrix<f64>| {
            (0..a.nrows()).all(|i| (0..a.ncols()).all(|j| i == j || a[(i, j)] == 0.0))
        };
        if !(diagonal(&m.mass) && diagonal(&m.damping) && diagonal(&m.stiffness)) {
            return None;
        }
        let d = |a: &DMatrix<f64>| a.diagonal().iter().copied().collect::<Vec<_>>();
        Some(Self {
            mass: d(&m.mass),
            damping: d(&m.damping),
            stiffness: d(&m.stiffness),
        })
    }

    fn damping_power(&self, v: &[f64]) -> f64 {
        self.damping.iter().zip(v).map(|(d, v)| d * v * v).sum()
    }
}

pub(crate) fn quadratic_form(a: &DMatrix<f64>, x: &[f64]) -> f64 {
    let mut s = 0.0;
    for (i, xi) in x.iter().enumerate() {
        for (j, xj) in x.iter().enumerate() {
            s += xi * a[(i, j)] * xj;
        }
    }
    s
}

/// Quantities computed along with the right-hand side.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Diagnostics {
    #[serde(skip)]
    pub voltages: Voltages,
    pub current_a: f64,
    pub current_b: f64,
    pub rotor_speed_m_s: f64,
    pub rigid_force_n: f64,
    /// Rates of the accumulators in [`ENERGY_NAMES`] order (W, model strip):
    /// at [`EXIT_RELEASE`] the elastic power into the normal layer, not the
    /// exit release itself (that exists only as the accumulated energy).
    pub powers: [f64; ENERGY_NAMES.len()],
}

impl OdeSystem for MotorSystem<'_> {
    fn dim(&self) -> usize {
        self.layout.dim()
    }

    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) {
        self.evaluate(t, y, dydt);
    }

    /// The layer points' shear: each depends on itself only through its
    /// friction law (its relaxation `1/theta` is the stiff part).
    fn implicit_components(&self) -> std::ops::Range<usize> {
        self.layout.shear()
    }

    fn rhs_implicit(&mut self, t: f64, y: &[f64], gamma_h: f64, dydt: &mut [f64]) {
        self.evaluate_stage(t, y, gamma_h, dydt);
    }

    fn has_signature(&self) -> bool {
        true
    }

    /// Switched Coulomb: one event function per layer point, falling through
    /// zero at its switch. Sticking: `mu_s p - |tau_stick|` (the stick stress
    /// reaches the static limit, or the point leaves contact); slipping in
    /// direction `d`: `d w`, `w` the slip speed (the surfaces come to relative rest).
    fn event_count(&self) -> usize {
        self.layout.modes
    }

    fn events(&mut self, t: f64, y: &[f64], g: &mut [f64]) {
        if self.layer.carries_contact_modes() {
            self.contact_mode_events(t, y, g);
            return;
        }
        let mu_static = match self.layer.friction {
            TransientFriction::CoulombSwitched { mu_static, .. } => mu_static,
            _ => return,
        };
        if self.layer.lifted {
            // No contact ever: no switch to locate.
            g.iter_mut().for_each(|v| *v = 1.0);
            return;
        }
        let l = self.layout;
        let cd = self.rotor_speed(t, y);
        let f = self.fields(y, cd);
        self.layer
            .evaluate_point_states(&f, &y[l.shear()], &y[l.modes()], &mut self.ws);
        let ws = &self.ws;
        for (i, (gi, &mode)) in g.iter_mut().zip(&y[l.modes()]).enumerate() {
            *gi = if mode == MODE_STICK {
                mu_static * ws.point_pressure_pa[i] - ws.point_stick_stress_pa[i].abs()
            } else {
                mode * ws.point_slip_m_s[i]
            };
        }
    }

    fn event_direction(&self, _i: usize) -> Direction {
        Direction::Falling
    }

    /// Stick -> slip in the direction of the stick stress; slip -> stick
    /// where the point is in contact (the stress `mu_k p` is then inside the
    /// static cone); a free point's slip direction follows its slip speed.
    fn handle_event(&mut self, t: f64, y: &mut [f64], fired: &[usize]) -> EventAction {
        if self.layer.carries_contact_modes() {
            self.switch_contact_modes(t, y, fired);
            return EventAction::Continue;
        }
        let l = self.layout;
        let cd = self.rotor_speed(t, y);
        {
            let f = self.fields(y, cd);
            self.layer
                .evaluate_with_modes(&f, &y[l.shear()], &y[l.modes()], &mut self.ws);
        }
        let o = l.modes().start;
        for &i in fired {
            let mode = y[o + i];
            y[o + i] = if mode == MODE_STICK {
                let tau = self.ws.point_stick_stress_pa[i];
                if tau >= 0.0 {
                    1.0
                } else {
                    -1.0
                }
            } else if self.ws.point_pressure_pa[i] > 0.0 {
                MODE_STICK
            } else {
                -mode
            };
        }
        EventAction::Continue
    }

    /// The contact topology: zone count and full contact. Its changes are
    /// the topology events (zone born, vanished, merged, split), located by
    /// the integrator and classified by [`super::topology::classify`].
    fn signature(&mut self, t: f64, y: &[f64]) -> u64 {
        let n = self.layout.shear().start;
        if let Some(sig) = self.zone_signature {
            if self.zone_key[0] == t && self.zone_key[1..] == y[..n] {
                return sig;
            }
        }
        let cd = self.rotor_speed(t, y);
        let f = self.fields(y, cd);
        let (zones, full) = self.layer.zone_topology(&f, &mut self.ws);
        zones as u64 | (u64::from(full) << 32)
    }
}

impl MotorSystem<'_> {
    /// Contact modes: a free point's entry, a point in contact's compression
    /// vanishing under pressure ([`LayerModel::contact_mode_events`]).
    fn contact_mode_events(&mut self, t: f64, y: &[f64], g: &mut [f64]) {
        if self.layer.lifted {
            g.iter_mut().for_each(|v| *v = 1.0);
            return;
        }
        self.point_normal_values_at(t, y);
        let l = self.layout;
        self.layer.contact_mode_events(&y[l.modes()], &self.ws, g);
    }

    /// `k_N eps` and `p` at every point's centre at `(t, y)`, into the workspace.
    fn point_normal_values_at(&mut self, t: f64, y: &[f64]) {
        let cd = self.rotor_speed(t, y);
        let f = self.fields(y, cd);
        self.layer.point_normal_values(&f, &mut self.ws);
    }

    /// Flips the fired points' contact modes, and sets free every point in
    /// contact that has left its zone (`min(k_N eps, p) <= 0`, where both
    /// modes give it the same free decay), so that its next entry is an event.
    fn switch_contact_modes(&mut self, t: f64, y: &mut [f64], fired: &[usize]) {
        self.point_normal_values_at(t, y);
        let l = self.layout;
        let o = l.modes().start;
        for i in 0..l.points {
            let (e, p) = (
                self.ws.point_compression_pa[i],
                self.ws.point_field_pressure_pa[i],
            );
            if fired.contains(&i) {
                y[o + i] = if y[o + i] == CONTACT_IN {
                    CONTACT_FREE
                } else {
                    CONTACT_IN
                };
            } else if y[o + i] == CONTACT_IN && e.min(p) <= 0.0 {
                y[o + i] = CONTACT_FREE;
            }
        }
    }

    /// The contact modes at the start of a run from rest: in contact where
    /// a zone covers the point (`min(k_N eps, p) > 0`). A no-op without
    /// contact modes.
    fn start_contact_modes(&mut self, t: f64, y: &mut [f64]) {
        if !self.layer.carries_contact_modes() || self.layer.lifted {
            return;
        }
        self.point_normal_values_at(t, y);
        let l = self.layout;
        let o = l.modes().start;
        for i in 0..l.points {
            let inside =
                self.ws.point_compression_pa[i].min(self.ws.point_field_pressure_pa[i]) > 0.0;
            y[o + i] = if inside { CONTACT_IN } else { CONTACT_FREE };
        }
    }

    /// Zone count and full contact, packed (as [`OdeSystem::signature`]).
    fn topology_signature(ws: &LayerWorkspace) -> u64 {
        ws.zones.len() as u64 | (u64::from(ws.full_contact) << 32)
    }
}

/// Builds the excitation and load of a scenario.
pub fn drive_from_scenario(scenario: &Scenario) -> (Excitation, Load) {
    let e = &scenario.excitation;
    let sch = &scenario.schedule;
    let excitation = Excitation {
        frequency_hz: Signal::from_schedule(e.frequency_hz, Quantity::FrequencyHz, sch),
        voltage_a_v: Signal::from_schedule(e.voltage_a_v, Quantity::VoltageAV, sch),
        voltage_b_v: Signal::from_schedule(e.voltage_b_v, Quantity::VoltageBV, sch),
        phase_deg: Signal::from_schedule(e.phase_deg, Quantity::PhaseDeg, sch),
        start_phase_rad: e.start_phase_deg.to_radians(),
        waveform: match e.waveform {
            Waveform::Sine => DriveWaveform::Sine,
            Waveform::Square => DriveWaveform::Square {
                max_harmonic: e.square_harmonics,
            },
        },
    };
    let load = match scenario.load.mode {
        LoadMode::Torque => Load::Torque(Signal::from_schedule(
            scenario.load.torque_nm,
            Quantity::LoadTorqueNm,
            sch,
        )),
        LoadMode::Speed => Load::Speed(Signal::from_schedule(
            scenario.load.speed_rpm,
            Quantity::SpeedRpm,
            sch,
        )),
    };
    (excitation, load)
}
