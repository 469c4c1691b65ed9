//! The report of a converged steady state: the cold contact evaluation at
//! the unknowns, the electrode currents, the power balance, the harmonic
//! amplitudes and the operating wave's phase.

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector};

use super::{
    CurrentPhasor, Eval, Frame, HarmonicAmplitude, OperatingPoint, SteadyError, SteadyReport,
    SteadySolver, SteadyState,
};
use crate::contact::{zone_reports, ContactSolution, ContactSummary};
use crate::model::FourierBasis;

/// The powers of the state (W, full ring) and the contact figures they
/// come from.
struct PowerBalance {
    stator_damping_loss_w: f64,
    rotor_damping_loss_w: f64,
    /// Generalized contact force on the rigid rotor (N, model; 0 lifted).
    rigid_force_n: f64,
    contact: ContactSummary,
    output_power_w: f64,
    active_power_w: f64,
    losses_w: f64,
}

/// The stator's operating harmonic: its amplitude (m) and its phase behind
/// its modal forcing (deg).
struct OperatingWave {
    amplitude_m: f64,
    phase_deg: f64,
}

impl SteadySolver<'_> {
    /// Cold contact evaluation at the converged unknowns and the report.
    pub(super) fn finish(
        &mut self,
        fr: &Frame,
        op: &OperatingPoint,
        x: &[f64],
        iterations: usize,
    ) -> Result<SteadyState, SteadyError> {
        let mut ev = Eval::default();
        self.evaluate(fr, x, &mut ev, false)?;
        std::mem::swap(&mut self.sol, &mut self.trial);
        let (residual, _) = ev.norm_max();
        Ok(self.state_from_solution(fr, op, x, iterations, residual))
    }

    /// The state at `x` from the contact solution of the last residual
    /// evaluation at `x` (no new contact solve: the envelope engine reports
    /// each step's quasi-static solution this way).
    pub(crate) fn state_from_last_solve(
        &mut self,
        fr: &Frame,
        op: &OperatingPoint,
        x: &[f64],
        residual: f64,
    ) -> SteadyState {
        self.set_fields(x, fr.wave_speed);
        self.state_from_solution(fr, op, x, 0, residual)
    }

    /// The report of the fields set from `x` and the contact in `self.sol`.
    fn state_from_solution(
        &mut self,
        fr: &Frame,
        op: &OperatingPoint,
        x: &[f64],
        iterations: usize,
        residual: f64,
    ) -> SteadyState {
        let m = self.model;
        let frac = self.ring_fraction;
        let n = m.geometry.n_waves;
        let c_dot = x[x.len() - 1];
        let lifted = self.options.lifted_rotor;
        let (current_a, current_b) = self.electrode_currents(fr, op);
        let powers = self.power_balance(c_dot, &current_a, &current_b);
        let sm = powers.contact;
        let (output, active) = (powers.output_power_w, powers.active_power_w);
        let wave = self.operating_wave(fr);
        let report = SteadyReport {
            frequency_hz: op.frequency_hz,
            speed_rpm: -c_dot * 60.0 / (2.0 * PI * m.geometry.contact_radius_m),
            torque_nm: -powers.rigid_force_n * self.torque_per_model_force_m,
            wave_speed_m_s: fr.wave_speed,
            operating_amplitude_m: wave.amplitude_m,
            operating_phase_deg: wave.phase_deg,
            stator_harmonics: harmonic_amplitudes(&self.qs, &m.stator_basis, n),
            rotor_harmonics: harmonic_amplitudes(&self.qr, &m.rotor_basis, n),
            rotor_axial_position_m: m.static_state.rotor_q[0] + self.qr[0],
            rotor_axial_deviation_m: self.qr[0],
            current_a,
            current_b,
            active_power_w: active,
            reactive_power_var: current_a.reactive_power_var + current_b.reactive_power_var,
            output_power_w: output,
            efficiency: if active != 0.0 { output / active } else { 0.0 },
            stator_damping_loss_w: powers.stator_damping_loss_w,
            rotor_damping_loss_w: powers.rotor_damping_loss_w,
            slip_loss_w: sm.slip_loss_w / frac,
            layer_viscous_zone_loss_w: sm.viscous_loss_zone_w / frac,
            layer_viscous_free_loss_w: sm.viscous_loss_free_w / frac,
            power_balance_residual_w: active - output - powers.losses_w,
            normal_force_n: sm.normal_resultant_n / frac,
            contact_fraction: sm.contact_fraction,
            stick_fraction: sm.stick_fraction,
            braking_stress_share: if lifted {
                0.0
            } else {
                // The rotor is driven against the wave's travel.
                braking_stress_share(&self.sol, -fr.direction)
            },
            zones: if lifted {
                Vec::new()
            } else {
                zone_reports(&self.sol)
            },
            newton_iterations: iterations,
            contact_evaluations: self.evaluations,
            residual,
        };
        SteadyState {
            point: *op,
            wave_direction: fr.direction,
            wave_speed_m_s: fr.wave_speed,
            stator_q_m: self.qs.clone(),
            stator_qdot_m_s: self.qsd.clone(),
            rotor_q_m: self.qr.clone(),
            rotor_qdot_m_s: self.qrd.clone(),
            rotor_speed_m_s: c_dot,
            unknowns: x.to_vec(),
            report,
        }
    }

    /// The layer's shear displacement `u` (m) at wave-frame position `x_m`
    /// in the last solve (zero with the rotor lifted).
    pub(crate) fn last_shear_at(&self, x_m: f64) -> f64 {
        if self.options.lifted_rotor {
            0.0
        } else {
            self.sol.stresses_at(x_m).shear_displacement_m
        }
    }

    /// The contact summary of the last solve (zero with the rotor lifted).
    pub(crate) fn last_contact_summary(&self) -> ContactSummary {
        if self.options.lifted_rotor {
            ContactSummary::default()
        } else {
            *self.sol.summary()
        }
    }

    /// The fundamentals of both electrode currents. Currents: I = C V_dot +
    /// f . q_dot at t = 0 and a quarter period later (the operating pair
    /// turned by s pi/2, the only pair the electrodes see).
    fn electrode_currents(
        &self,
        fr: &Frame,
        op: &OperatingPoint,
    ) -> (CurrentPhasor, CurrentPhasor) {
        let n = self.model.geometry.n_waves;
        let (ci, si) = (FourierBasis::cos_index(n), FourierBasis::sin_index(n));
        let pz = &self.model.piezo;
        let frac = self.ring_fraction;
        let (qd_c, qd_s) = (self.qsd[ci], self.qsd[si]);
        let (qd_c1, qd_s1) = (-fr.direction * qd_s, fr.direction * qd_c);
        let dphi = op.phase_deg.to_radians();
        let (va, vb) = (op.voltage_a_v, op.voltage_b_v);
        let w = fr.omega;
        let cap = &pz.capacitance_f;
        let (va_rate1, vb_rate1) = (0.0, -vb * w * (0.5 * PI + dphi).sin());
        let i_at = |fa: &DVector<f64>, row: usize, ra: f64, rb: f64, vc: f64, vs: f64| {
            cap[row][0] * ra + cap[row][1] * rb + fa[ci] * vc + fa[si] * vs
        };
        let ia0 = i_at(&pz.forcing_a, 0, fr.va_rate0, fr.vb_rate0, qd_c, qd_s);
        let ia1 = i_at(&pz.forcing_a, 0, va_rate1, vb_rate1, qd_c1, qd_s1);
        let ib0 = i_at(&pz.forcing_b, 1, fr.va_rate0, fr.vb_rate0, qd_c, qd_s);
        let ib1 = i_at(&pz.forcing_b, 1, va_rate1, vb_rate1, qd_c1, qd_s1);
        // V_A = -i V_a, V_B = V_b e^{i dphi}.
        let current_a = current_phasor(ia0 / frac, ia1 / frac, 0.0, -va);
        let current_b = current_phasor(ib0 / frac, ib1 / frac, vb * dphi.cos(), vb * dphi.sin());
        (current_a, current_b)
    }

    /// Damping losses, the contact's losses and the output, against the
    /// active input power of the currents.
    fn power_balance(
        &self,
        c_dot: f64,
        current_a: &CurrentPhasor,
        current_b: &CurrentPhasor,
    ) -> PowerBalance {
        let m = self.model;
        let frac = self.ring_fraction;
        let stator_damping = quadratic_form(&m.stator_matrices.damping, &self.qsd) / frac;
        let rotor_damping = quadratic_form(&m.rotor_matrices.damping, &self.qrd) / frac;
        let (fc, sm) = if self.options.lifted_rotor {
            (0.0, Default::default())
        } else {
            (self.sol.rotor_rigid_force(), *self.sol.summary())
        };
        let sm: ContactSummary = sm;
        let output = fc * c_dot / frac;
        let active = current_a.active_power_w + current_b.active_power_w;
        let losses = stator_damping
            + rotor_damping
            + (sm.slip_loss_w + sm.viscous_loss_zone_w + sm.viscous_loss_free_w) / frac;
        PowerBalance {
            stator_damping_loss_w: stator_damping,
            rotor_damping_loss_w: rotor_damping,
            rigid_force_n: fc,
            contact: sm,
            output_power_w: output,
            active_power_w: active,
            losses_w: losses,
        }
    }

    fn operating_wave(&self, fr: &Frame) -> OperatingWave {
        let n = self.model.geometry.n_waves;
        let (ci, si) = (FourierBasis::cos_index(n), FourierBasis::sin_index(n));
        let pz = &self.model.piezo;
        let z = (self.qs[ci], self.qs[si]);
        let fz = (
            pz.forcing_a[ci] * fr.va0 + pz.forcing_b[ci] * fr.vb0,
            pz.forcing_a[si] * fr.va0 + pz.forcing_b[si] * fr.vb0,
        );
        let lag = (fr.direction * (z.1.atan2(z.0) - fz.1.atan2(fz.0))).to_degrees();
        let lag = (lag + 180.0).rem_euclid(360.0) - 180.0;
        OperatingWave {
            amplitude_m: z.0.hypot(z.1),
            phase_deg: lag,
        }
    }
}

/// The phasor of a current (full ring) from its values at `t = 0` and a
/// quarter period later, against the voltage phasor `v_re + i v_im`.
/// Phasors x(t) = Re(X e^{i w t}): X = x(0) - i x(T/4).
fn current_phasor(i0: f64, i1: f64, v_re: f64, v_im: f64) -> CurrentPhasor {
    let (i_re, i_im) = (i0, -i1);
    // S = V conj(I) / 2
    let s_re = 0.5 * (v_re * i_re + v_im * i_im);
    let s_im = 0.5 * (v_im * i_re - v_re * i_im);
    let v2 = v_re * v_re + v_im * v_im;
    // Y = I / V = I conj(V) / |V|^2
    let y_re = (i_re * v_re + i_im * v_im) / v2;
    let y_im = (i_im * v_re - i_re * v_im) / v2;
    // Lead of the current over the voltage, wrapped to (-180, 180].
    let lead = (i_im.atan2(i_re) - v_im.atan2(v_re)).to_degrees();
    let lead = 180.0 - (180.0 - lead).rem_euclid(360.0);
    CurrentPhasor {
        amplitude_a: i_re.hypot(i_im),
        phase_deg: lead,
        admittance_re_s: y_re,
        admittance_im_s: y_im,
        active_power_w: s_re,
        reactive_power_var: s_im,
    }
}

/// `v^T A v`.
fn quadratic_form(a: &DMatrix<f64>, v: &[f64]) -> f64 {
    let mut s = 0.0;
    for (i, vi) in v.iter().enumerate() {
        for (j, vj) in v.iter().enumerate() {
            s += vi * a[(i, j)] * vj;
        }
    }
    s
}

/// The constant mode's and every multiple of the operating harmonic `n`'s
/// amplitude in the coordinates `q`.
fn harmonic_amplitudes(q: &[f64], basis: &FourierBasis, n: usize) -> Vec<HarmonicAmplitude> {
    let mut v = vec![HarmonicAmplitude {
        harmonic: 0,
        amplitude_m: q[0].abs(),
    }];
    let mut j = n;
    while j <= basis.harmonics {
        v.push(HarmonicAmplitude {
            harmonic: j,
            amplitude_m: q[FourierBasis::cos_index(j)].hypot(q[FourierBasis::sin_index(j)]),
        });
        j += n;
    }
    v
}

/// Samples per period for [`SteadyReport::braking_stress_share`]: about 20
/// per layer point of the three-wave model at 64 per wavelength, so a sign
/// change is placed to a twentieth of one; 2.3 ms per report, 7 % of a
/// 60-point characteristic (`usm steady --bench`).
const BRAKING_SAMPLES: usize = 4096;

/// `int max(0, -d tau) dx / int |tau| dx` over one period (midpoint rule),
/// `d` the driving direction of the stress on the rotor along `+x`.
fn braking_stress_share(sol: &ContactSolution, driving_direction: f64) -> f64 {
    let l = sol.length_m();
    let (mut braking, mut total) = (0.0, 0.0);
    for k in 0..BRAKING_SAMPLES {
        let x = (k as f64 + 0.5) * l / BRAKING_SAMPLES as f64;
        let tau = sol.stresses_at(x).shear_stress_pa;
        total += tau.abs();
        braking += (-driving_direction * tau).max(0.0);
    }
    if total > 0.0 {
        braking / total
    } else {
        0.0
    }
}
