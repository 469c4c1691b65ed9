//! The lab-frame fields of the envelope: the wave-frame pattern turned by
//! the drive's phase.
//!
//! A stationary pattern `Q` in the frame of a wave travelling at `v_w`
//! is the lab field `q(x, t) = Q(x - s(t))`, `s' = v_w`. Harmonic `j` of the
//! pattern, `(a, b)` on `(cos jkx, sin jkx)`, is then `(a, b)` turned by
//! `j k s`; with `v_w = direction Omega / (n k)` and the drive's phase
//! `phi = integral Omega`, that angle is `direction j phi / n`. The lab
//! velocity is the turned `Q' + Omega Q` (the pattern's own change and its
//! travel).

use crate::model::FourierBasis;

use super::flow::{ROTOR_POSITION, ROTOR_SPEED};
use super::StepEnd;

/// Both bodies' lab-frame coordinates and velocities (full bases, deviations
/// from the static state) and the rotor's rigid position and speed.
#[derive(Debug, Clone, Default)]
pub struct LabFields {
    pub stator_q_m: Vec<f64>,
    pub stator_v_m_s: Vec<f64>,
    pub rotor_q_m: Vec<f64>,
    pub rotor_v_m_s: Vec<f64>,
    pub rotor_position_m: f64,
    pub rotor_speed_m_s: f64,
    /// The velocities of the pattern's travel alone (without its own
    /// change `Q'`): the averaged flow's kinetic energy is theirs.
    pub stator_travel_v_m_s: Vec<f64>,
    pub rotor_travel_v_m_s: Vec<f64>,
}

/// The wave-frame pattern between two step ends at `t`: the operating pair
/// and the rotor's rigid state `y` from the integrator's dense output, every
/// other coordinate interpolated linearly between the step ends (it is
/// quasi-static: a function of the slow state), the operating pair's rate
/// likewise.
pub(crate) struct Pattern {
    pub stator_q: Vec<f64>,
    pub stator_rate: Vec<f64>,
    pub rotor_q: Vec<f64>,
    pub rotor_rate: Vec<f64>,
}

impl Pattern {
    pub(crate) fn between(
        a: &StepEnd,
        b: &StepEnd,
        t: f64,
        y: &[f64],
        operating: [usize; 2],
    ) -> Self {
        let span = b.t_s - a.t_s;
        let w = weight(a, b, t);
        let lerp = |u: &[f64], v: &[f64]| -> Vec<f64> {
            u.iter().zip(v).map(|(p, q)| p + w * (q - p)).collect()
        };
        let slope = |u: &[f64], v: &[f64]| -> Vec<f64> {
            if span > 0.0 {
                u.iter().zip(v).map(|(p, q)| (q - p) / span).collect()
            } else {
                vec![0.0; u.len()]
            }
        };
        let (sa, sb) = (&a.state, &b.state);
        let mut stator_q = lerp(&sa.stator_q_m, &sb.stator_q_m);
        let mut stator_rate = slope(&sa.stator_q_m, &sb.stator_q_m);
        for (k, &i) in operating.iter().enumerate() {
            stator_q[i] = y[k];
            stator_rate[i] = a.dydt[k] + w * (b.dydt[k] - a.dydt[k]);
        }
        Pattern {
            stator_q,
            stator_rate,
            rotor_q: lerp(&sa.rotor_q_m, &sb.rotor_q_m),
            rotor_rate: slope(&sa.rotor_q_m, &sb.rotor_q_m),
        }
    }
}

/// The weight of `b` at `t` in a linear interpolation between the step ends `a` and `b`.
pub(crate) fn weight(a: &StepEnd, b: &StepEnd, t: f64) -> f64 {
    let span = b.t_s - a.t_s;
    if span > 0.0 {
        ((t - a.t_s) / span).clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// The wave's travel `s` (m) at drive phase `phase_rad`: a lab point `x`
/// sits at `x - s` in the wave frame.
pub(crate) fn wave_shift_m(model: &crate::model::Model, direction: f64, phase_rad: f64) -> f64 {
    direction * phase_rad / (model.geometry.n_waves as f64 * model.stator_basis.wave_number())
}

/// `(a, b)` of every harmonic `j` of `q` turned by `j angle_per_harmonic`, into `out`.
fn turn(q: &[f64], angle_per_harmonic: f64, out: &mut [f64]) {
    out[0] = q[0];
    for j in 1..=(q.len() - 1) / 2 {
        let (c, s) = (FourierBasis::cos_index(j), FourierBasis::sin_index(j));
        let (sn, cs) = (j as f64 * angle_per_harmonic).sin_cos();
        let (a, b) = (q[c], q[s]);
        out[c] = a * cs - b * sn;
        out[s] = a * sn + b * cs;
    }
}

/// `Q' - v_w dQ/dx`: the pattern's velocity in the wave frame's own
/// coordinates (its change plus its travel at `wave_speed_m_s`).
fn pattern_velocity(
    basis: &FourierBasis,
    q: &[f64],
    rate: &[f64],
    wave_speed_m_s: f64,
) -> Vec<f64> {
    let k = basis.wave_number();
    let mut v = rate.to_vec();
    for j in 1..=basis.harmonics {
        let kj = j as f64 * k;
        let (c, s) = (FourierBasis::cos_index(j), FourierBasis::sin_index(j));
        v[c] -= wave_speed_m_s * kj * q[s];
        v[s] += wave_speed_m_s * kj * q[c];
    }
    v
}

/// The lab fields of `pattern` at drive phase `phase_rad`, the wave
/// travelling in `direction` at `wave_speed_m_s`, for `n_waves` waves on the
/// model length.
pub(crate) fn lab_fields(
    model: &crate::model::Model,
    pattern: &Pattern,
    y: &[f64],
    rotor_speed_m_s: f64,
    phase_rad: f64,
    direction: f64,
    wave_speed_m_s: f64,
) -> LabFields {
    let n = model.geometry.n_waves as f64;
    let angle = direction * phase_rad / n;
    let (sb, rb) = (&model.stator_basis, &model.rotor_basis);
    let vs = pattern_velocity(sb, &pattern.stator_q, &pattern.stator_rate, wave_speed_m_s);
    let vr = pattern_velocity(rb, &pattern.rotor_q, &pattern.rotor_rate, wave_speed_m_s);
    let still_s = vec![0.0; sb.dim()];
    let still_r = vec![0.0; rb.dim()];
    let ts = pattern_velocity(sb, &pattern.stator_q, &still_s, wave_speed_m_s);
    let tr = pattern_velocity(rb, &pattern.rotor_q, &still_r, wave_speed_m_s);
    let mut out = LabFields {
        stator_q_m: vec![0.0; sb.dim()],
        stator_v_m_s: vec![0.0; sb.dim()],
        rotor_q_m: vec![0.0; rb.dim()],
        rotor_v_m_s: vec![0.0; rb.dim()],
        rotor_position_m: y[ROTOR_POSITION],
        rotor_speed_m_s: y.get(ROTOR_SPEED).copied().unwrap_or(rotor_speed_m_s),
        stator_travel_v_m_s: vec![0.0; sb.dim()],
        rotor_travel_v_m_s: vec![0.0; rb.dim()],
    };
    turn(&ts, angle, &mut out.stator_travel_v_m_s);
    turn(&tr, angle, &mut out.rotor_travel_v_m_s);
    turn(&pattern.stator_q, angle, &mut out.stator_q_m);
    turn(&vs, angle, &mut out.stator_v_m_s);
    turn(&pattern.rotor_q, angle, &mut out.rotor_q_m);
    turn(&vr, angle, &mut out.rotor_v_m_s);
    out
}
