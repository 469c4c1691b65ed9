//! The slow flow as an ODE: the operating pair by first-order averaging,
//! every other wave-frame coordinate quasi-static, the rotor rigid.

use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

use crate::integrate::OdeSystem;
use crate::model::FourierBasis;
use crate::scenario::Quantity;
use crate::sim::drive::{Excitation, Signal};
use crate::sim::system::{drive_from_scenario, Load};
use crate::steady::{
    Eval, Frame, OperatingPoint, SteadyLoad, SteadyOptions, SteadySolver, SteadyState,
    NOISE_FLOOR_TOLERANCE,
};

/// Indices of the operating pair among the steady unknowns (the stator's
/// coordinates start `[constant, cos n, sin n, ...]`).
pub(crate) const SLOW: [usize; 2] = [1, 2];

/// Chord iterations before the Jacobian is recomputed, and recomputations
/// before the solve fails.
const CHORD_ITERATIONS: usize = 25;
const JACOBIAN_REFRESHES: usize = 3;

/// Where the states sit in the slow flow's vector: the operating pair's
/// wave-frame (cos, sin) coordinates (m), the rotor's position `c` (m),
/// then its speed `c_dot` (m/s) under a torque load.
pub(crate) const ROTOR_POSITION: usize = 2;
pub(crate) const ROTOR_SPEED: usize = 3;

pub(crate) struct SlowFlow<'m> {
    pub(crate) solver: SteadySolver<'m>,
    pub(crate) excitation: Excitation,
    pub(crate) load: Load,
    preload_n: Signal,
    /// The steady unknowns at the last evaluation; the quasi-static ones are solved in place.
    pub(crate) x: Vec<f64>,
    fast: Vec<usize>,
    chord: Option<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
    rigid_mass_kg: f64,
    pub(crate) jacobians: usize,
    pub(crate) ev: Eval,
    /// The quasi-static rows' residual, then the chord step (reused).
    step: DVector<f64>,
    /// The quasi-static coordinates before the current solve.
    last_good: Vec<f64>,
    /// Time, state and derivative of the last evaluation.
    pub(crate) last_t: f64,
    pub(crate) last_y: Vec<f64>,
    pub(crate) last_dydt: Vec<f64>,
    pub(crate) error: Option<String>,
}

impl<'m> SlowFlow<'m> {
    /// The flow of `model`'s scenario from the unknowns `x` (stationary
    /// coordinates, then `c_dot`).
    pub(crate) fn new(solver: SteadySolver<'m>, x: Vec<f64>) -> Self {
        let model = solver.model;
        let (excitation, mut load) = drive_from_scenario(&model.scenario);
        if solver.options.lifted_rotor {
            // Without contact the rotor carries no torque: it keeps its speed.
            load = Load::Speed(Signal::constant(model.scenario.initial.rotor_speed_rpm));
        }
        let preload_n = Signal::from_schedule(
            model.scenario.preload.force_n,
            Quantity::PreloadN,
            &model.scenario.schedule,
        );
        let nu = solver.unknown_count();
        let fast: Vec<usize> = (0..nu - 1).filter(|i| !SLOW.contains(i)).collect();
        let dim = if matches!(load, Load::Torque(_)) {
            4
        } else {
            3
        };
        SlowFlow {
            solver,
            excitation,
            load,
            preload_n,
            x,
            step: DVector::zeros(fast.len()),
            last_good: vec![0.0; fast.len()],
            fast,
            chord: None,
            rigid_mass_kg: model.rotor_rigid_mass_kg,
            jacobians: 0,
            ev: Eval::default(),
            last_t: f64::NAN,
            last_y: vec![0.0; dim],
            last_dydt: vec![0.0; dim],
            error: None,
        }
    }

    pub(crate) fn operating_point(&self, t: f64) -> OperatingPoint {
        let e = &self.excitation;
        OperatingPoint {
            frequency_hz: e.frequency_hz.value(t),
            voltage_a_v: e.voltage_a_v.value(t),
            voltage_b_v: e.voltage_b_v.value(t),
            phase_deg: e.phase_deg.value(t),
            preload_n: self.preload_n.value(t),
            load: match &self.load {
                Load::Torque(s) => SteadyLoad::Torque {
                    torque_nm: s.value(t),
                },
                Load::Speed(s) => SteadyLoad::Speed {
                    speed_rpm: s.value(t),
                },
            },
        }
    }

    pub(crate) fn speed_state(&self) -> bool {
        matches!(self.load, Load::Torque(_))
    }

    /// The initial slow state of the unknowns `x` at rotor position 0.
    pub(crate) fn initial_state(&self) -> Vec<f64> {
        let mut y = vec![self.x[SLOW[0]], self.x[SLOW[1]], 0.0];
        if self.speed_state() {
            y.push(self.x[self.x.len() - 1]);
        }
        y
    }

    /// Solves `R = 0` for the quasi-static coordinates with the slow ones
    /// held: chord Newton from the last solution, the Jacobian recomputed
    /// when the iteration stalls.
    fn solve_quasi_static(&mut self, fr: &Frame) -> Result<(), String> {
        for (a, &i) in self.fast.iter().enumerate() {
            self.last_good[a] = self.x[i];
        }
        let result = self.iterate_quasi_static(fr);
        if result.is_err() {
            // A failed trial (the integrator retries a shorter step) must not
            // leave the next solve its divergent iterate or its Jacobian.
            for (a, &i) in self.fast.iter().enumerate() {
                self.x[i] = self.last_good[a];
            }
            self.chord = None;
        }
        result
    }

    fn iterate_quasi_static(&mut self, fr: &Frame) -> Result<(), String> {
        let nf = self.fast.len();
        for refresh in 0..=JACOBIAN_REFRESHES {
            if self.chord.is_none() || refresh > 0 {
                self.solver
                    .wave_frame_residual(fr, &self.x, &mut self.ev)
                    .map_err(|e| e.to_string())?;
                let jac = self
                    .solver
                    .wave_frame_jacobian(fr, &self.x, &self.ev)
                    .map_err(|e| e.to_string())?;
                let fast = &self.fast;
                let j = DMatrix::from_fn(nf, nf, |a, b| jac[(fast[a], fast[b])]);
                self.chord = Some(j.lu());
                self.jacobians += 1;
            }
            for _ in 0..CHORD_ITERATIONS {
                self.solver
                    .wave_frame_residual(fr, &self.x, &mut self.ev)
                    .map_err(|e| e.to_string())?;
                if self.quasi_static_residual() <= NOISE_FLOOR_TOLERANCE {
                    return Ok(());
                }
                let ev = &self.ev;
                for (a, &i) in self.fast.iter().enumerate() {
                    self.step[a] = -ev.r[i];
                }
                let Some(lu) = self.chord.as_ref() else {
                    break;
                };
                if !lu.solve_mut(&mut self.step) {
                    break;
                }
                for (a, &i) in self.fast.iter().enumerate() {
                    self.x[i] += self.step[a];
                }
            }
        }
        Err("the quasi-static harmonics did not converge".into())
    }

    /// The largest scaled residual of the quasi-static rows at the last evaluation.
    pub(crate) fn quasi_static_residual(&self) -> f64 {
        let ev = &self.ev;
        // The contact solver's resultants carry about 1e-10 of round-off:
        // its noise floor ends the iteration.
        self.fast
            .iter()
            .map(|&i| (ev.r[i] / ev.scale[i]).abs())
            .fold(0.0, f64::max)
    }

    /// `D / M` of the operating pair (1/s).
    pub(crate) fn operating_damping_rate(&self) -> f64 {
        let m = &self.solver.model.stator_matrices;
        let c = self.solver.stator_coordinates()[SLOW[0]];
        m.damping[(c, c)] / m.mass[(c, c)]
    }

    /// `(2 M Omega + D)` on the operating pair, with `Omega (a, b) = (-w b, w a)`.
    fn slow_operator(&self, fr: &Frame) -> Matrix2<f64> {
        let model = self.solver.model;
        let m = &model.stator_matrices;
        let coords = self.solver.stator_coordinates();
        let (c, s) = (coords[SLOW[0]], coords[SLOW[1]]);
        let w =
            fr.wave_speed * FourierBasis::harmonic_of(c) as f64 * model.stator_basis.wave_number();
        Matrix2::new(
            m.damping[(c, c)] + 2.0 * m.mass[(c, s)] * w,
            m.damping[(c, s)] - 2.0 * m.mass[(c, c)] * w,
            m.damping[(s, c)] + 2.0 * m.mass[(s, s)] * w,
            m.damping[(s, s)] - 2.0 * m.mass[(s, c)] * w,
        )
    }

    fn derivative(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), String> {
        let op = self.operating_point(t);
        let fr = self.solver.frame(&op).map_err(|e| e.to_string())?;
        let last = self.x.len() - 1;
        self.x[SLOW[0]] = y[0];
        self.x[SLOW[1]] = y[1];
        self.x[last] = match op.load {
            SteadyLoad::Torque { .. } => y[ROTOR_SPEED],
            SteadyLoad::Speed { speed_rpm } => self.solver.speed_m_s_from_rpm(speed_rpm),
        };
        self.solve_quasi_static(&fr)?;
        let r = Vector2::new(self.ev.r[SLOW[0]], self.ev.r[SLOW[1]]);
        let rate = self
            .slow_operator(&fr)
            .lu()
            .solve(&(-r))
            .ok_or("singular slow operator")?;
        dydt[0] = rate[0];
        dydt[1] = rate[1];
        dydt[ROTOR_POSITION] = self.x[last];
        if self.speed_state() {
            // The rigid rotor's row is `F_rigid + F_load`: its acceleration.
            dydt[ROTOR_SPEED] = self.ev.r[last] / self.rigid_mass_kg;
        }
        Ok(())
    }

    /// Evaluates the flow at `(t, y)` unless it was the last evaluation.
    pub(crate) fn evaluate_at(&mut self, t: f64, y: &[f64]) -> Result<(), String> {
        if t == self.last_t && y == self.last_y.as_slice() {
            return Ok(());
        }
        let mut dydt = vec![0.0; y.len()];
        self.derivative(t, y, &mut dydt)?;
        self.last_t = t;
        self.last_y.copy_from_slice(y);
        self.last_dydt.copy_from_slice(&dydt);
        Ok(())
    }

    /// The steady engine's report of the last evaluation (no new contact solve).
    pub(crate) fn state(&mut self) -> SteadyState {
        let t = self.last_t;
        let op = self.operating_point(t);
        let fr = self
            .solver
            .frame(&op)
            .expect("the frame of an evaluated point");
        let residual = self.quasi_static_residual();
        self.solver
            .state_from_last_solve(&fr, &op, &self.x, residual)
    }
}

impl OdeSystem for SlowFlow<'_> {
    fn dim(&self) -> usize {
        self.last_y.len()
    }

    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) {
        match self.derivative(t, y, dydt) {
            Ok(()) => {
                self.last_t = t;
                self.last_y.copy_from_slice(y);
                self.last_dydt.copy_from_slice(dydt);
            }
            Err(e) => {
                // The integrator retries a shorter step on the non-finite
                // derivative, or stops and reports the latest reason (a stage
                // built on a failed one only repeats it).
                if std::env::var_os("USM_ENVELOPE_DEBUG").is_some() {
                    eprintln!("rhs failed: {e} at t = {t:.9e} s, y {y:?}");
                }
                if y.iter().all(|v| v.is_finite()) {
                    self.error = Some(format!("{e} at t = {t:.6e} s"));
                }
                dydt.iter_mut().for_each(|v| *v = f64::NAN);
                self.last_t = f64::NAN;
            }
        }
    }
}

/// A new solver for `model` with its default options; the free stator
/// (`model.free_stator`) lifts the rotor off.
pub(crate) fn solver(model: &crate::model::Model) -> Result<SteadySolver<'_>, String> {
    let options = SteadyOptions {
        lifted_rotor: model.scenario.model.free_stator,
        ..SteadyOptions::default()
    };
    SteadySolver::new(model, options).map_err(|e| e.to_string())
}
