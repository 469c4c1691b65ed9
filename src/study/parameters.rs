//! The parameters a sweep or `[set]` may change, and how each is applied to
//! a scenario.

use super::InputValue;
use crate::scenario::{LoadMode, Quantity, Scenario};

/// Parameters a sweep (or `[set]`) may change.
pub const PARAMETERS: &[&str] = &[
    "frequency_hz",
    "voltage_v",
    "voltage_a_v",
    "voltage_b_v",
    "phase_deg",
    "preload_n",
    "speed_rpm",
    "torque_nm",
    "friction_coefficient",
    "friction_law",
    "interface_roughness_m",
    "layer_relaxation_time_s",
    "layer_shear_stiffness_n_m3",
    "duration_s",
];

/// The values `friction_law` takes (`[friction] law`).
pub const FRICTION_LAWS: &[&str] = &["coulomb", "smoothed", "slip"];

/// Sets the value a scenario ends in: the last schedule entry of `q` when
/// there is one (so a start-up procedure is kept), else the initial value.
fn set_final(sc: &mut Scenario, q: Quantity, v: f64, initial: fn(&mut Scenario) -> &mut f64) {
    let last = sc
        .schedule
        .iter_mut()
        .filter(|e| e.quantity == q)
        .max_by(|a, b| a.time_s.total_cmp(&b.time_s));
    match last {
        Some(e) => e.value = v,
        None => *initial(sc) = v,
    }
}

/// Applies one parameter to a scenario.
pub fn apply(sc: &mut Scenario, parameter: &str, value: &InputValue) -> Result<(), String> {
    if parameter == "friction_law" {
        let law = match value {
            InputValue::Text(t) if FRICTION_LAWS.contains(&t.as_str()) => t,
            _ => {
                return Err(format!(
                    "must be one of \"{}\"",
                    FRICTION_LAWS.join("\", \"")
                ))
            }
        };
        sc.friction.law = serde_json::from_value(serde_json::Value::String(law.clone()))
            .map_err(|e| format!("friction_law = \"{law}\": {e}"))?;
        return Ok(());
    }
    let Some(v) = value.as_f64() else {
        return Err("must be a number (only friction_law takes a name)".into());
    };
    match parameter {
        "frequency_hz" => set_final(sc, Quantity::FrequencyHz, v, |s| {
            &mut s.excitation.frequency_hz
        }),
        "voltage_v" => {
            set_final(sc, Quantity::VoltageAV, v, |s| {
                &mut s.excitation.voltage_a_v
            });
            set_final(sc, Quantity::VoltageBV, v, |s| {
                &mut s.excitation.voltage_b_v
            });
        }
        "voltage_a_v" => set_final(sc, Quantity::VoltageAV, v, |s| {
            &mut s.excitation.voltage_a_v
        }),
        "voltage_b_v" => set_final(sc, Quantity::VoltageBV, v, |s| {
            &mut s.excitation.voltage_b_v
        }),
        "phase_deg" => set_final(sc, Quantity::PhaseDeg, v, |s| &mut s.excitation.phase_deg),
        "preload_n" => set_final(sc, Quantity::PreloadN, v, |s| &mut s.preload.force_n),
        "torque_nm" => {
            if sc.load.mode != LoadMode::Torque {
                sc.load.mode = LoadMode::Torque;
                sc.schedule.retain(|e| e.quantity != Quantity::SpeedRpm);
            }
            set_final(sc, Quantity::LoadTorqueNm, v, |s| &mut s.load.torque_nm);
        }
        "speed_rpm" => {
            if sc.load.mode != LoadMode::Speed {
                sc.load.mode = LoadMode::Speed;
                sc.schedule.retain(|e| e.quantity != Quantity::LoadTorqueNm);
            }
            set_final(sc, Quantity::SpeedRpm, v, |s| &mut s.load.speed_rpm);
        }
        "friction_coefficient" => {
            // The coefficient of every law: Coulomb's static and kinetic, the smoothed law's mu0.
            sc.friction.mu_static = v;
            sc.friction.mu_kinetic = v;
            sc.friction.mu0 = v;
        }
        "duration_s" => sc.simulation.duration_s = v,
        // Validated with the other motor parameters when the point's model is built.
        "interface_roughness_m" => sc.motor.interface_roughness_m = Some(v),
        "layer_relaxation_time_s" => sc.motor.layer_relaxation_time_s = Some(v),
        "layer_shear_stiffness_n_m3" => sc.overrides.layer_shear_stiffness_n_m3 = Some(v),
        other => {
            return Err(format!(
                "\"{other}\": must be one of {}",
                PARAMETERS.join(", ")
            ))
        }
    }
    Ok(())
}
