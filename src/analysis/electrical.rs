//! Electrical figures over whole excitation periods at the end of the
//! window: fundamental admittances (2.98), current phases (4.10), active,
//! apparent and reactive powers (2.106, 2.109, 2.111), output power and
//! efficiency.

use std::path::Path;

use super::columns::Columns;
use super::spectrum::phasor;
use super::{mean_std, Electrode, TimeBase};

/// Both electrodes and the output power over the last whole periods; the
/// motor's input and reactive powers follow from the electrodes.
pub(super) struct ElectricalFigures {
    pub electrodes: Vec<Electrode>,
    pub output_power_w: f64,
}

impl ElectricalFigures {
    /// Active input power (2.106 / 4.7): both electrodes'.
    pub fn input_power_w(&self) -> f64 {
        self.electrodes.iter().map(|e| e.active_power_w).sum()
    }

    /// Reactive power (2.109) from each electrode's apparent and active power.
    pub fn reactive_power_var(&self) -> f64 {
        self.electrodes
            .iter()
            .map(|e| {
                (e.apparent_power_va.powi(2) - e.active_power_w.powi(2))
                    .max(0.0)
                    .sqrt()
            })
            .sum()
    }

    /// Reactive power of the fundamentals (2.111).
    pub fn fundamental_reactive_power_var(&self) -> f64 {
        self.electrodes
            .iter()
            .map(|e| {
                0.5 * e.voltage_amplitude_v
                    * e.current_amplitude_a
                    * e.admittance_phase_deg.to_radians().sin()
            })
            .sum()
    }

    /// Current phase deviation (4.11): A's current phase less B's.
    pub fn current_phase_deviation_deg(&self) -> f64 {
        wrap_deg(self.electrodes[0].current_phase_deg - self.electrodes[1].current_phase_deg)
    }

    /// Output over active input power (0 without input).
    pub fn efficiency(&self) -> f64 {
        let input_power_w = self.input_power_w();
        if input_power_w > 0.0 {
            self.output_power_w / input_power_w
        } else {
            0.0
        }
    }
}

/// The whole excitation periods at the end of the electrical samples: the
/// index of the first sample and the time it was taken (s).
#[derive(Debug, Clone, Copy)]
struct LastPeriods {
    first: usize,
    t0_s: f64,
}

pub(super) fn electrical_figures(
    path: &Path,
    c: &Columns,
    time: &TimeBase,
    electrical_dt_s: f64,
) -> Result<ElectricalFigures, String> {
    let (dt_e, f0) = (electrical_dt_s, time.drive.mean_hz);
    let window = last_periods(path, c, time.period_s, dt_e)?;
    let e0 = window.first;
    let electrodes = vec![
        electrode("A", &c.va[e0..], &c.ia[e0..], true, window.t0_s, dt_e, f0),
        electrode("B", &c.vb[e0..], &c.ib[e0..], false, window.t0_s, dt_e, f0),
    ];
    Ok(ElectricalFigures {
        electrodes,
        output_power_w: mean_std(&c.p_out[e0..]).0,
    })
}

/// The last whole excitation periods (`period_s`) of the electrical samples,
/// or an error when the window holds less than one.
fn last_periods(path: &Path, c: &Columns, period_s: f64, dt_e: f64) -> Result<LastPeriods, String> {
    let samples_per_period = period_s / dt_e;
    let k_periods = ((c.elec_t.len() as f64) / samples_per_period).floor();
    if k_periods < 1.0 {
        return Err(format!(
            "{}: the window holds less than one excitation period of /electrical",
            path.display()
        ));
    }
    let n_e = ((k_periods * samples_per_period).round() as usize).min(c.elec_t.len());
    let e0 = c.elec_t.len() - n_e;
    Ok(LastPeriods {
        first: e0,
        t0_s: c.elec_t[e0],
    })
}

/// One electrode's fundamentals and powers from its voltage `v` and current
/// `i` over the last periods (`is_a`: electrode A, whose current the seed
/// refers to sin).
fn electrode(
    name: &'static str,
    v: &[f64],
    i: &[f64],
    is_a: bool,
    t0: f64,
    dt_e: f64,
    f0: f64,
) -> Electrode {
    let n_e = v.len();
    let vp = phasor(v, t0, dt_e, f0);
    let ip = phasor(i, t0, dt_e, f0);
    let p = v.iter().zip(i).map(|(a, b)| a * b).sum::<f64>() / n_e as f64;
    let rms = |x: &[f64]| (x.iter().map(|a| a * a).sum::<f64>() / n_e as f64).sqrt();
    let y = ip / vp;
    // (4.10): I_A against sin(Omega t), I_B against cos(Omega t).
    let alpha = ip.arg()
        + if is_a {
            std::f64::consts::FRAC_PI_2
        } else {
            0.0
        };
    Electrode {
        name,
        voltage_amplitude_v: vp.norm(),
        current_amplitude_a: ip.norm(),
        admittance_s: y.norm(),
        admittance_phase_deg: y.arg().to_degrees(),
        current_phase_deg: wrap_deg(alpha.to_degrees()),
        active_power_w: p,
        apparent_power_va: rms(v) * rms(i),
    }
}

fn wrap_deg(a: f64) -> f64 {
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 {
        180.0
    } else {
        w
    }
}
