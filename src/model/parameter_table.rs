//! The resolved parameter table `usm scenario check` prints: every motor
//! value with its origin, the overrides set, the model's sizes and what the
//! build derived from them, in that order.

use std::f64::consts::PI;

use super::{origin_of, Derivation, Model, Origin, ResolvedParameters};
use crate::scenario::{ModelSection, OverridesSection, MOTOR_PARAMETERS, OVERRIDE_PARAMETERS};

/// A derived row: name, value, unit and formula, or `"override"` when the
/// scenario set the value.
type DerivedRow = (&'static str, f64, &'static str, &'static str);

/// The table of the model just built (before the modal damping's and the
/// imperfection's rows).
pub(super) fn resolved_parameters(model: &Model, d: &Derivation) -> ResolvedParameters {
    let mut resolved = ResolvedParameters::default();
    push_motor(&mut resolved, model, d);
    push_overrides(&mut resolved, &model.scenario.overrides);
    push_model_sizes(&mut resolved, model);
    push_derived(&mut resolved, &geometry_rows(model));
    push_derived(&mut resolved, &stator_rows(model, d));
    push_derived(&mut resolved, &rotor_rows(model));
    push_derived(&mut resolved, &layer_rows(model, d));
    push_derived(&mut resolved, &drive_rows(model));
    resolved
}

/// Every `[motor]` value; the stator's modulus as the calibration left it.
fn push_motor(resolved: &mut ResolvedParameters, model: &Model, d: &Derivation) {
    for (name, value) in d.motor.values() {
        let spec = MOTOR_PARAMETERS
            .iter()
            .find(|s| s.name == name)
            .expect("declared");
        let (v, origin, note) = if name == "stator_youngs_modulus_pa" {
            let note = match model.calibration {
                Some(c) => format!(
                    "calibrated from {:.4e} Pa so that the free stator's operating mode is at {} Hz",
                    c.youngs_modulus_before_pa, c.target_hz
                ),
                None => spec.source.to_string(),
            };
            (d.modulus.youngs_modulus_pa, d.modulus.origin, note)
        } else {
            (value, origin_of(&d.set, name), spec.source.to_string())
        };
        resolved.push(format!("motor.{name}"), v, spec.unit, origin, note);
    }
}

fn push_overrides(resolved: &mut ResolvedParameters, o: &OverridesSection) {
    for (name, value) in o.set_values() {
        let spec = OVERRIDE_PARAMETERS
            .iter()
            .find(|s| s.name == name)
            .expect("declared");
        resolved.push(
            format!("overrides.{name}"),
            value,
            spec.unit,
            Origin::Scenario,
            spec.source,
        );
    }
}

/// The `[model]` sizes; a value equal to the preset's counts as the preset's.
fn push_model_sizes(resolved: &mut ResolvedParameters, model: &Model) {
    let m = &model.scenario.model;
    let d = ModelSection::default();
    let pick = |same: bool| {
        if same {
            Origin::Preset
        } else {
            Origin::Scenario
        }
    };
    let rotor_origin = if m.rotor_harmonics.is_some() {
        Origin::Scenario
    } else {
        Origin::Derived
    };
    for (name, value, origin, note) in [
        (
            "model.ring_waves",
            model.geometry.ring_waves as f64,
            pick(m.ring_waves == d.ring_waves),
            "waves on the full USR60 ring (9 nodal diameters, Section 4.2.1)",
        ),
        (
            "model.n_waves",
            model.geometry.n_waves as f64,
            pick(m.n_waves == d.n_waves),
            "waves over the model length (seed computes with 3)",
        ),
        (
            "model.harmonics",
            model.stator_basis.harmonics as f64,
            pick(m.harmonics == d.harmonics),
            "Fourier harmonics N (seed: 15)",
        ),
        (
            "model.rotor_harmonics",
            model.rotor_basis.harmonics as f64,
            rotor_origin,
            "rotor harmonics (the stator's unless set)",
        ),
    ] {
        resolved.push(name, value, "1", origin, note);
    }
}

fn push_derived(resolved: &mut ResolvedParameters, rows: &[DerivedRow]) {
    for &(name, value, unit, note) in rows {
        let origin = if note == "override" {
            Origin::Scenario
        } else {
            Origin::Derived
        };
        resolved.push(name, value, unit, origin, note);
    }
}

/// `note` unless the scenario overrides the value.
fn unless_overridden(overridden: Option<f64>, note: &'static str) -> &'static str {
    if overridden.is_some() {
        "override"
    } else {
        note
    }
}

fn geometry_rows(model: &Model) -> [DerivedRow; 3] {
    let g = &model.geometry;
    [
        (
            "geometry.wavelength_m",
            g.wavelength_m,
            "m",
            "2 pi r / ring_waves",
        ),
        (
            "geometry.model_length_m",
            g.model_length_m,
            "m",
            "n_waves * wavelength",
        ),
        (
            "geometry.ring_fraction",
            g.ring_fraction,
            "1",
            "n_waves / ring_waves",
        ),
    ]
}

fn stator_rows(model: &Model, d: &Derivation) -> [DerivedRow; 9] {
    let (o, stator, piezo) = (&model.scenario.overrides, &model.stator, &model.piezo);
    [
        (
            "stator.total_height_m",
            d.stator_total_height_m,
            "m",
            "h_s + h_p (Bernoulli-Euler beam, neutral axis at mid-height)",
        ),
        (
            "stator.mass_per_area_kg_m2",
            stator.mass_per_area_kg_m2,
            "kg/m^2",
            unless_overridden(o.stator_mass_per_area_kg_m2, "rho_s h_s + rho_p h_p"),
        ),
        (
            "stator.rotary_inertia_kg",
            stator.rotary_inertia_kg,
            "kg",
            unless_overridden(o.stator_rotary_inertia_kg, "integral of rho z^2 dz"),
        ),
        (
            "stator.bending_stiffness_n_m",
            stator.bending_stiffness_n_m,
            "N m",
            unless_overridden(o.stator_bending_stiffness_n_m, "E_s (h_s + h_p)^3 / 12"),
        ),
        (
            "stator.piezo_bending_correction_n_m",
            piezo.bending_correction_n_m,
            "N m",
            "-(h31^2/beta33) h_p z_m^2 under the electrodes (short circuit vs constant D)",
        ),
        (
            "stator.piezo_coupling_c_m",
            piezo.coupling_c_m,
            "C/m",
            "h31 z_m / beta33, z_m = -h_s/2",
        ),
        (
            "stator.surface_offset_m",
            stator.contact_offset_m,
            "m",
            "(h_s + h_p)/2, stator surface above its neutral axis",
        ),
        (
            "stator.damping_ns_m3",
            stator.foundation_damping_ns_m3,
            "N s/m^3",
            "omega_op (m + I k^2) / Q",
        ),
        (
            "stator.operating_mode_hz",
            d.operating_mode_rad_s / (2.0 * PI),
            "Hz",
            "free stator, electrodes short-circuited",
        ),
    ]
}

fn rotor_rows(model: &Model) -> [DerivedRow; 5] {
    let (o, rotor) = (&model.scenario.overrides, &model.rotor);
    [
        (
            "rotor.mass_per_area_kg_m2",
            rotor.mass_per_area_kg_m2,
            "kg/m^2",
            unless_overridden(o.rotor_mass_per_area_kg_m2, "rho_r h_r + rho_rc h_c"),
        ),
        (
            "rotor.rotary_inertia_kg",
            rotor.rotary_inertia_kg,
            "kg",
            unless_overridden(
                o.rotor_rotary_inertia_kg,
                "integral of rho z^2 dz about the rotor mid-plane",
            ),
        ),
        (
            "rotor.bending_stiffness_n_m",
            rotor.bending_stiffness_n_m,
            "N m",
            unless_overridden(o.rotor_bending_stiffness_n_m, "E_r h_r^3 / 12"),
        ),
        (
            "rotor.face_offset_m",
            rotor.contact_offset_m,
            "m",
            "h_c + h_r/2, layer face below the rotor neutral axis",
        ),
        (
            "rotor.rigid_mass_kg",
            model.rotor_rigid_mass_kg,
            "kg",
            "(J + J_attached) / r^2 * ring_fraction",
        ),
    ]
}

fn layer_rows(model: &Model, d: &Derivation) -> [DerivedRow; 4] {
    let (o, layer) = (&model.scenario.overrides, &model.layer);
    let normal_note = if d.motor.interface_roughness_m > 0.0 {
        "1 / (1/k_bulk + sigma*/p0): bulk layer in series with the rough interface"
    } else {
        "E (1-nu)/((1+nu)(1-2nu)) / h_c"
    };
    [
        (
            "layer.normal_stiffness_n_m3",
            layer.normal_stiffness_n_m3,
            "N/m^3",
            unless_overridden(o.layer_normal_stiffness_n_m3, normal_note),
        ),
        (
            "layer.bulk_normal_stiffness_n_m3",
            d.layer.bulk_normal_stiffness_n_m3,
            "N/m^3",
            "k_bulk = E (1-nu)/((1+nu)(1-2nu)) / h_c",
        ),
        (
            "layer.nominal_pressure_pa",
            d.layer.nominal_pressure_pa,
            "Pa",
            "p0 = preload / (2 pi r s), full contact",
        ),
        (
            "layer.shear_stiffness_n_m3",
            layer.shear_stiffness_n_m3,
            "N/m^3",
            unless_overridden(o.layer_shear_stiffness_n_m3, "E / (2 (1+nu)) / h_c"),
        ),
    ]
}

/// The electrodes' capacitances, the preload and the static state.
fn drive_rows(model: &Model) -> [DerivedRow; 5] {
    let ring_fraction = model.geometry.ring_fraction;
    let capacitance_f = &model.piezo.capacitance_f;
    [
        (
            "piezo.capacitance_a_f",
            capacitance_f[0][0] / ring_fraction,
            "F",
            "clamped, full ring: s integral(Psi^2) / (beta33 h_p)",
        ),
        (
            "piezo.capacitance_b_f",
            capacitance_f[1][1] / ring_fraction,
            "F",
            "clamped, full ring",
        ),
        (
            "preload.model_force_n",
            model.model_preload_n,
            "N",
            "preload * ring_fraction",
        ),
        (
            "static.pressure_pa",
            model.static_state.pressure_pa,
            "Pa",
            "preload / (2 pi r s)",
        ),
        (
            "static.layer_compression_m",
            model.static_state.layer_compression_m,
            "m",
            "pressure / k_N",
        ),
    ]
}
