//! The immutable model, built once from a scenario: resolved parameters with
//! their origins, geometry, section properties, calibration, Fourier bases,
//! structural matrices, piezo coupling and the static preloaded equilibrium.
//!
//! All quantities are SI. The planar model is a strip of width `s` at the
//! contact radius, unrolled to a periodic line of `n_waves` wavelengths.

pub mod admittance;
pub mod basis;
pub mod matrices;
pub mod modes;
pub mod params;
pub mod piezo;
pub mod quadrature;

use std::f64::consts::PI;

use nalgebra::DVector;

pub use basis::FourierBasis;
pub use matrices::StructuralMatrices;
pub use params::{Origin, ResolvedParameters};
pub use piezo::PiezoCoupling;

use crate::scenario::{Scenario, ScenarioError, MOTOR_PARAMETERS, OVERRIDE_PARAMETERS};

/// Geometry of the model strip.
#[derive(Debug, Clone)]
pub struct Geometry {
    pub ring_waves: usize,
    pub n_waves: usize,
    pub contact_radius_m: f64,
    pub strip_width_m: f64,
    pub wavelength_m: f64,
    /// `L = n_waves * wavelength`.
    pub model_length_m: f64,
    /// Fraction of the ring the model represents, `n_waves / ring_waves`.
    pub ring_fraction: f64,
}

impl Geometry {
    /// Wave number of the operating mode, `2 pi / wavelength`.
    pub fn operating_wave_number(&self) -> f64 {
        2.0 * PI / self.wavelength_m
    }

    /// Area of the model strip, `s L`.
    pub fn strip_area_m2(&self) -> f64 {
        self.strip_width_m * self.model_length_m
    }
}

/// Effective section properties of a beam (stator or rotor), per unit area / width.
#[derive(Debug, Clone, Copy)]
pub struct BeamSection {
    pub mass_per_area_kg_m2: f64,
    /// Integral of `rho z^2 dz` about the neutral axis.
    pub rotary_inertia_kg: f64,
    /// Bending stiffness per width used in the matrices (N m).
    pub bending_stiffness_n_m: f64,
    pub foundation_stiffness_n_m3: f64,
    pub foundation_damping_ns_m3: f64,
    /// Distance from the neutral axis to the contact surface (stator: up to its
    /// top; rotor: down to the layer's free face).
    pub contact_offset_m: f64,
}

/// The contact layer's Kelvin-Voigt properties per area.
#[derive(Debug, Clone, Copy)]
pub struct LayerProperties {
    pub normal_stiffness_n_m3: f64,
    pub shear_stiffness_n_m3: f64,
    pub relaxation_time_s: f64,
}

/// Static equilibrium under the preload, rotor at rest, full contact, no voltage.
#[derive(Debug, Clone)]
pub struct StaticEquilibrium {
    /// Stator coordinates (only the constant mode is non-zero for a uniform motor).
    pub stator_q: DVector<f64>,
    pub rotor_q: DVector<f64>,
    /// Uniform contact pressure (Pa).
    pub pressure_pa: f64,
    /// Layer compression `pressure / k_N` (m).
    pub layer_compression_m: f64,
    /// Displacement of the disc spring's far end that produces the preload (m).
    pub spring_end_m: f64,
}

/// Calibration outcome.
#[derive(Debug, Clone, Copy)]
pub struct Calibration {
    pub target_hz: f64,
    pub youngs_modulus_before_pa: f64,
    pub youngs_modulus_after_pa: f64,
}

/// The immutable model.
#[derive(Debug, Clone)]
pub struct Model {
    pub scenario: Scenario,
    pub parameters: ResolvedParameters,
    pub geometry: Geometry,
    pub stator: BeamSection,
    pub rotor: BeamSection,
    pub layer: LayerProperties,
    pub stator_basis: FourierBasis,
    pub rotor_basis: FourierBasis,
    pub stator_matrices: StructuralMatrices,
    pub rotor_matrices: StructuralMatrices,
    pub piezo: PiezoCoupling,
    /// Equivalent mass of the rotor's rigid tangential motion for the model
    /// strip: `(J_rotor + J_attached) / r^2 * ring_fraction` (kg).
    pub rotor_rigid_mass_kg: f64,
    /// Preload carried by the model strip (N): `force * ring_fraction`.
    pub model_preload_n: f64,
    pub calibration: Option<Calibration>,
    pub static_state: StaticEquilibrium,
}

/// Errors building a model (bad scenario values or impossible calibration).
pub type ModelError = ScenarioError;

/// The frequency of a body's highest retained mode (Hz).
pub fn highest_mode_hz(body: &StructuralMatrices) -> Result<f64, String> {
    let (values, _) = modes::generalized_eigen(&body.stiffness, &body.mass)?;
    Ok(values.iter().copied().fold(0.0, f64::max).sqrt() / (2.0 * PI))
}

/// Every drive frequency the scenario reaches lies below the free stator's
/// highest retained mode: above it the modes the basis leaves out would
/// answer, and the truncated model means nothing.
fn check_drive_frequencies(
    scenario: &Scenario,
    stator: &StructuralMatrices,
) -> Result<(), ModelError> {
    let highest_hz = highest_mode_hz(stator).map_err(ScenarioError::new)?;
    let allowed = format!(
        "at most {highest_hz:.6e} Hz, the free stator's highest retained mode (model.harmonics = {})",
        scenario.model.harmonics
    );
    if scenario.excitation.frequency_hz > highest_hz {
        return Err(ScenarioError::field(
            "excitation.frequency_hz",
            scenario.excitation.frequency_hz,
            &allowed,
        ));
    }
    for (i, entry) in scenario.schedule.iter().enumerate() {
        if entry.quantity == crate::scenario::Quantity::FrequencyHz && entry.value > highest_hz {
            return Err(ScenarioError::field(
                &format!("schedule[{i}].value"),
                entry.value,
                &allowed,
            ));
        }
    }
    Ok(())
}

impl Model {
    /// Resolves parameters, calibrates and assembles everything.
    pub fn build(scenario: &Scenario) -> Result<Self, ModelError> {
        scenario.validate()?;
        let (p, set) = scenario.motor_parameters()?;
        let mut resolved = ResolvedParameters::default();
        let origin_of = |name: &str| {
            if set.contains(&name) {
                Origin::Scenario
            } else {
                Origin::Preset
            }
        };

        let m = &scenario.model;
        let ring_waves = m.ring_waves as usize;
        let n_waves = m.n_waves as usize;
        let wavelength_m = 2.0 * PI * p.contact_radius_m / ring_waves as f64;
        let geometry = Geometry {
            ring_waves,
            n_waves,
            contact_radius_m: p.contact_radius_m,
            strip_width_m: p.strip_width_m,
            wavelength_m,
            model_length_m: n_waves as f64 * wavelength_m,
            ring_fraction: n_waves as f64 / ring_waves as f64,
        };
        let stator_basis = FourierBasis::new(geometry.model_length_m, m.harmonics as usize);
        let rotor_basis = FourierBasis::new(
            geometry.model_length_m,
            m.rotor_harmonics.unwrap_or(m.harmonics) as usize,
        );

        // Stator section: substrate h_s over piezo h_p, equal stiffness (seed 2.118),
        // so the neutral axis is at mid-height of H = h_s + h_p.
        let o = &scenario.overrides;
        let h_total = p.stator_height_m + p.piezo_height_m;
        let z_top = 0.5 * h_total;
        let z_piezo_top = -0.5 * h_total + p.piezo_height_m;
        let cube = |a: f64, b: f64| (b.powi(3) - a.powi(3)) / 3.0;
        let stator_mass = o.stator_mass_per_area_kg_m2.unwrap_or(
            p.stator_density_kg_m3 * p.stator_height_m + p.piezo_density_kg_m3 * p.piezo_height_m,
        );
        let stator_rotary = o.stator_rotary_inertia_kg.unwrap_or(
            p.stator_density_kg_m3 * cube(z_piezo_top, z_top)
                + p.piezo_density_kg_m3 * cube(-z_top, z_piezo_top),
        );
        let piezo_layer = piezo::PiezoLayer {
            h31_n_c: p.piezo_h31_n_c,
            beta33_m_f: p.piezo_beta33_m_f,
            height_m: p.piezo_height_m,
            mid_plane_m: -0.5 * h_total + 0.5 * p.piezo_height_m,
            strip_width_m: p.strip_width_m,
        };
        let profiles = piezo::electrode_profiles(m.electrode_shape, n_waves, &stator_basis);
        let mut piezo = piezo::build_coupling(&piezo_layer, profiles, &stator_basis);

        // Calibration: E_s such that the free stator's operating mode (electrodes
        // short-circuited, i.e. with the correction) is at the target.
        let k_op = geometry.operating_wave_number();
        let i_section = h_total.powi(3) / 12.0;
        let mut youngs = p.stator_youngs_modulus_pa;
        let mut youngs_origin = origin_of("stator_youngs_modulus_pa");
        let mut calibration = None;
        let cal = &scenario.calibration;
        if cal.enabled {
            if let Some(d) = o.stator_bending_stiffness_n_m {
                return Err(ScenarioError::new(format!(
                    "overrides.stator_bending_stiffness_n_m = {d}: conflicts with calibration.enabled = true \
                     (calibration adjusts the stator bending stiffness); set calibration.enabled = false or remove the override"
                )));
            }
            let omega = 2.0 * PI * cal.stator_frequency_hz;
            let modal_mass = stator_mass + stator_rotary * k_op * k_op;
            let needed = (omega * omega * modal_mass - p.stator_foundation_stiffness_n_m3)
                / k_op.powi(4)
                - piezo.bending_correction_n_m;
            if needed <= 0.0 {
                return Err(ScenarioError::field(
                    "calibration.stator_frequency_hz",
                    cal.stator_frequency_hz,
                    "high enough that the stator needs a positive bending stiffness",
                ));
            }
            let calibrated = needed / i_section;
            calibration = Some(Calibration {
                target_hz: cal.stator_frequency_hz,
                youngs_modulus_before_pa: youngs,
                youngs_modulus_after_pa: calibrated,
            });
            youngs = calibrated;
            youngs_origin = Origin::Calibrated;
        }
        let stator_bending_d = o.stator_bending_stiffness_n_m.unwrap_or(youngs * i_section);

        // Stator damping: viscous per area giving quality factor Q at the operating mode.
        let omega_op_sq = (stator_bending_d + piezo.bending_correction_n_m) * k_op.powi(4)
            + p.stator_foundation_stiffness_n_m3;
        let omega_op = (omega_op_sq / (stator_mass + stator_rotary * k_op * k_op)).sqrt();
        let stator_damping =
            omega_op * (stator_mass + stator_rotary * k_op * k_op) / p.stator_quality_factor;

        let stator = BeamSection {
            mass_per_area_kg_m2: stator_mass,
            rotary_inertia_kg: stator_rotary,
            bending_stiffness_n_m: stator_bending_d,
            foundation_stiffness_n_m3: p.stator_foundation_stiffness_n_m3,
            foundation_damping_ns_m3: stator_damping,
            contact_offset_m: z_top,
        };

        // Rotor: substrate h_r with the layer below it; neutral axis at the
        // substrate's mid-plane (h_c << h_r, seed 2.126).
        let hr2 = 0.5 * p.rotor_height_m;
        let rotor_mass = o.rotor_mass_per_area_kg_m2.unwrap_or(
            p.rotor_density_kg_m3 * p.rotor_height_m + p.layer_density_kg_m3 * p.layer_height_m,
        );
        let rotor_rotary = o.rotor_rotary_inertia_kg.unwrap_or(
            p.rotor_density_kg_m3 * cube(-hr2, hr2)
                + p.layer_density_kg_m3 * cube(-hr2 - p.layer_height_m, -hr2),
        );
        let rotor = BeamSection {
            mass_per_area_kg_m2: rotor_mass,
            rotary_inertia_kg: rotor_rotary,
            bending_stiffness_n_m: o
                .rotor_bending_stiffness_n_m
                .unwrap_or(p.rotor_youngs_modulus_pa * p.rotor_height_m.powi(3) / 12.0),
            foundation_stiffness_n_m3: p.rotor_foundation_stiffness_n_m3,
            foundation_damping_ns_m3: p.rotor_foundation_damping_ns_m3,
            contact_offset_m: hr2 + p.layer_height_m,
        };

        // Layer: thin bonded layer, plane strain: constrained modulus in
        // compression, shear modulus in shear (seed 2.133-2.135 with S11 ~ 0).
        let nu = p.layer_poisson_ratio;
        let constrained = p.layer_youngs_modulus_pa * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu));
        let shear = p.layer_youngs_modulus_pa / (2.0 * (1.0 + nu));
        // A rough interface in series with the bulk layer: an exponential
        // asperity law's stiffness p / sigma*, taken at the nominal pressure.
        let bulk_normal_stiffness = constrained / p.layer_height_m;
        let nominal_pressure_pa =
            scenario.preload.force_n / (2.0 * PI * p.contact_radius_m * p.strip_width_m);
        let interface_compliance = p.interface_roughness_m / nominal_pressure_pa;
        let layer = LayerProperties {
            normal_stiffness_n_m3: o
                .layer_normal_stiffness_n_m3
                .unwrap_or(1.0 / (1.0 / bulk_normal_stiffness + interface_compliance)),
            shear_stiffness_n_m3: o
                .layer_shear_stiffness_n_m3
                .unwrap_or(shear / p.layer_height_m),
            relaxation_time_s: p.layer_relaxation_time_s,
        };

        let s = geometry.strip_width_m;
        let mut stator = stator;
        let mut stator_matrices = matrices::beam_matrices(&stator_basis, &stator, s);
        stator_matrices.stiffness += &piezo.stiffness_correction;
        // Non-uniform electrodes (segmented) make the correction non-uniform:
        // refine E_s by Newton steps on the operating pair's mean omega^2,
        // which is linear in the bending stiffness.
        if let Some(cal) = calibration.as_mut() {
            if !piezo.is_uniform() {
                let unit = matrices::bending_unit(&stator_basis, s);
                let target = (2.0 * PI * cal.target_hz).powi(2);
                for _ in 0..8 {
                    let pair = modes::harmonic_pair(
                        &stator_matrices.stiffness,
                        &stator_matrices.mass,
                        &stator_basis,
                        n_waves,
                        &unit,
                    )
                    .map_err(ScenarioError::new)?;
                    let mean = 0.5 * (pair[0].0 + pair[1].0);
                    let slope = 0.5 * (pair[0].1 + pair[1].1);
                    let delta_d = (target - mean) / slope;
                    stator.bending_stiffness_n_m += delta_d;
                    stator_matrices.stiffness += &unit * delta_d;
                    if delta_d.abs() < 1e-15 * stator.bending_stiffness_n_m {
                        break;
                    }
                }
                youngs = stator.bending_stiffness_n_m / i_section;
                cal.youngs_modulus_after_pa = youngs;
            }
        }
        let stator_bending_d = stator.bending_stiffness_n_m;
        check_drive_frequencies(scenario, &stator_matrices)?;
        let mut rotor_matrices = matrices::beam_matrices(&rotor_basis, &rotor, s);

        let ring_fraction = geometry.ring_fraction;
        let rotor_rigid_mass_kg = (p.rotor_moment_of_inertia_kg_m2 + p.attached_inertia_kg_m2)
            / (p.contact_radius_m * p.contact_radius_m)
            * ring_fraction;
        let model_preload_n = scenario.preload.force_n * ring_fraction;

        let static_state = matrices::static_equilibrium(
            &stator_basis,
            &rotor_basis,
            &stator_matrices,
            &rotor_matrices,
            &layer,
            s,
            model_preload_n,
        )
        .ok_or_else(|| {
            ScenarioError::new(
                "the static equilibrium under the preload has no finite solution: the stiffnesses (stator foundation, contact layer, rotor and its disc spring) are singular or overflow together; check the [motor] and [overrides] values",
            )
        })?;
        // The Kelvin-Voigt layer is linear only for compressions well below
        // its height; one beyond it is outside the model.
        if static_state.layer_compression_m >= p.layer_height_m {
            let limit =
                scenario.preload.force_n * p.layer_height_m / static_state.layer_compression_m;
            return Err(ScenarioError::field(
                "preload.force_n",
                scenario.preload.force_n,
                &format!(
                    "below {limit:.4e} N: this preload compresses the {:e} m contact layer by {:.3e} m, beyond its height",
                    p.layer_height_m, static_state.layer_compression_m
                ),
            ));
        }

        // Resolved parameter table.
        for (name, value) in p.values() {
            let spec = MOTOR_PARAMETERS
                .iter()
                .find(|s| s.name == name)
                .expect("declared");
            let (v, origin, note) = if name == "stator_youngs_modulus_pa" {
                let note = match calibration {
                    Some(c) => format!(
                        "calibrated from {:.4e} Pa so that the free stator's operating mode is at {} Hz",
                        c.youngs_modulus_before_pa, c.target_hz
                    ),
                    None => spec.source.to_string(),
                };
                (youngs, youngs_origin, note)
            } else {
                (value, origin_of(name), spec.source.to_string())
            };
            resolved.push(format!("motor.{name}"), v, spec.unit, origin, note);
        }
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
        // A model value equal to the preset's counts as the preset's.
        let d = crate::scenario::ModelSection::default();
        let pick = |same: bool| {
            if same {
                Origin::Preset
            } else {
                Origin::Scenario
            }
        };
        resolved.push(
            "model.ring_waves",
            ring_waves as f64,
            "1",
            pick(m.ring_waves == d.ring_waves),
            "waves on the full USR60 ring (9 nodal diameters, Section 4.2.1)",
        );
        resolved.push(
            "model.n_waves",
            n_waves as f64,
            "1",
            pick(m.n_waves == d.n_waves),
            "waves over the model length (seed computes with 3)",
        );
        resolved.push(
            "model.harmonics",
            stator_basis.harmonics as f64,
            "1",
            pick(m.harmonics == d.harmonics),
            "Fourier harmonics N (seed: 15)",
        );
        resolved.push(
            "model.rotor_harmonics",
            rotor_basis.harmonics as f64,
            "1",
            if m.rotor_harmonics.is_some() {
                Origin::Scenario
            } else {
                Origin::Derived
            },
            "rotor harmonics (the stator's unless set)",
        );
        let derived = [
            (
                "geometry.wavelength_m",
                wavelength_m,
                "m",
                "2 pi r / ring_waves",
            ),
            (
                "geometry.model_length_m",
                geometry.model_length_m,
                "m",
                "n_waves * wavelength",
            ),
            (
                "geometry.ring_fraction",
                ring_fraction,
                "1",
                "n_waves / ring_waves",
            ),
            (
                "stator.total_height_m",
                h_total,
                "m",
                "h_s + h_p (Bernoulli-Euler beam, neutral axis at mid-height)",
            ),
            (
                "stator.mass_per_area_kg_m2",
                stator_mass,
                "kg/m^2",
                if o.stator_mass_per_area_kg_m2.is_some() {
                    "override"
                } else {
                    "rho_s h_s + rho_p h_p"
                },
            ),
            (
                "stator.rotary_inertia_kg",
                stator_rotary,
                "kg",
                if o.stator_rotary_inertia_kg.is_some() {
                    "override"
                } else {
                    "integral of rho z^2 dz"
                },
            ),
            (
                "stator.bending_stiffness_n_m",
                stator_bending_d,
                "N m",
                if o.stator_bending_stiffness_n_m.is_some() {
                    "override"
                } else {
                    "E_s (h_s + h_p)^3 / 12"
                },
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
                stator_damping,
                "N s/m^3",
                "omega_op (m + I k^2) / Q",
            ),
            (
                "stator.operating_mode_hz",
                omega_op / (2.0 * PI),
                "Hz",
                "free stator, electrodes short-circuited",
            ),
            (
                "rotor.mass_per_area_kg_m2",
                rotor_mass,
                "kg/m^2",
                if o.rotor_mass_per_area_kg_m2.is_some() {
                    "override"
                } else {
                    "rho_r h_r + rho_rc h_c"
                },
            ),
            (
                "rotor.rotary_inertia_kg",
                rotor_rotary,
                "kg",
                if o.rotor_rotary_inertia_kg.is_some() {
                    "override"
                } else {
                    "integral of rho z^2 dz about the rotor mid-plane"
                },
            ),
            (
                "rotor.bending_stiffness_n_m",
                rotor.bending_stiffness_n_m,
                "N m",
                if o.rotor_bending_stiffness_n_m.is_some() {
                    "override"
                } else {
                    "E_r h_r^3 / 12"
                },
            ),
            (
                "rotor.face_offset_m",
                rotor.contact_offset_m,
                "m",
                "h_c + h_r/2, layer face below the rotor neutral axis",
            ),
            (
                "rotor.rigid_mass_kg",
                rotor_rigid_mass_kg,
                "kg",
                "(J + J_attached) / r^2 * ring_fraction",
            ),
            (
                "layer.normal_stiffness_n_m3",
                layer.normal_stiffness_n_m3,
                "N/m^3",
                if o.layer_normal_stiffness_n_m3.is_some() {
                    "override"
                } else if p.interface_roughness_m > 0.0 {
                    "1 / (1/k_bulk + sigma*/p0): bulk layer in series with the rough interface"
                } else {
                    "E (1-nu)/((1+nu)(1-2nu)) / h_c"
                },
            ),
            (
                "layer.bulk_normal_stiffness_n_m3",
                bulk_normal_stiffness,
                "N/m^3",
                "k_bulk = E (1-nu)/((1+nu)(1-2nu)) / h_c",
            ),
            (
                "layer.nominal_pressure_pa",
                nominal_pressure_pa,
                "Pa",
                "p0 = preload / (2 pi r s), full contact",
            ),
            (
                "layer.shear_stiffness_n_m3",
                layer.shear_stiffness_n_m3,
                "N/m^3",
                if o.layer_shear_stiffness_n_m3.is_some() {
                    "override"
                } else {
                    "E / (2 (1+nu)) / h_c"
                },
            ),
            (
                "piezo.capacitance_a_f",
                piezo.capacitance_f[0][0] / ring_fraction,
                "F",
                "clamped, full ring: s integral(Psi^2) / (beta33 h_p)",
            ),
            (
                "piezo.capacitance_b_f",
                piezo.capacitance_f[1][1] / ring_fraction,
                "F",
                "clamped, full ring",
            ),
            (
                "preload.model_force_n",
                model_preload_n,
                "N",
                "preload * ring_fraction",
            ),
            (
                "static.pressure_pa",
                static_state.pressure_pa,
                "Pa",
                "preload / (2 pi r s)",
            ),
            (
                "static.layer_compression_m",
                static_state.layer_compression_m,
                "m",
                "pressure / k_N",
            ),
        ];
        for (name, value, unit, note) in derived {
            let origin = if note == "override" {
                Origin::Scenario
            } else {
                Origin::Derived
            };
            resolved.push(name, value, unit, origin, note);
        }

        apply_modal_damping(
            &scenario.damping,
            n_waves,
            &mut stator_matrices,
            &mut rotor_matrices,
            &mut resolved,
        );

        apply_imperfection(
            &scenario.imperfection,
            n_waves,
            &mut stator_matrices,
            &mut piezo,
            &mut resolved,
        )?;

        Ok(Self {
            scenario: scenario.clone(),
            parameters: resolved,
            geometry,
            stator,
            rotor,
            layer,
            stator_basis,
            rotor_basis,
            stator_matrices,
            rotor_matrices,
            piezo,
            rotor_rigid_mass_kg,
            model_preload_n,
            calibration,
            static_state,
        })
    }

    /// Frequency of the free stator's operating mode (short-circuited
    /// electrodes), Hz: the mean omega^2 of its (cos, sin) pair.
    pub fn operating_mode_hz(&self) -> f64 {
        let m = &self.stator_matrices;
        let zero = nalgebra::DMatrix::zeros(m.mass.nrows(), m.mass.ncols());
        let pair = modes::harmonic_pair(
            &m.stiffness,
            &m.mass,
            &self.stator_basis,
            self.geometry.n_waves,
            &zero,
        )
        .expect("operating pair exists");
        (0.5 * (pair[0].0 + pair[1].0)).sqrt() / (2.0 * PI)
    }
}

/// Applies `[damping]`: adds `m_j omega_j / Q_j` to the damping of harmonic
/// `j`'s cos and sin coordinates (`omega_j = sqrt(k_jj / m_jj)`, the body's
/// uncoupled modal frequency; applied before `[imperfection]` moves the
/// operating pair).
fn apply_modal_damping(
    damping: &crate::scenario::DampingSection,
    n_waves: usize,
    stator: &mut matrices::StructuralMatrices,
    rotor: &mut matrices::StructuralMatrices,
    resolved: &mut ResolvedParameters,
) {
    if damping.is_none() {
        return;
    }
    for (is_rotor, body, m) in [(false, "stator", stator), (true, "rotor", rotor)] {
        let harmonics = (m.mass.nrows() - 1) / 2;
        for j in 1..=harmonics {
            let Some(q) = damping.quality_factor(is_rotor, j as u32, n_waves as u32) else {
                continue;
            };
            let mut rate = 0.0;
            for i in [FourierBasis::cos_index(j), FourierBasis::sin_index(j)] {
                let (mass, stiff) = (m.mass[(i, i)], m.stiffness[(i, i)]);
                let omega = (stiff / mass).sqrt();
                m.damping[(i, i)] += mass * omega / q;
                rate = m.damping[(i, i)] / (2.0 * mass);
            }
            resolved.push(
                format!("damping.{body}.harmonic_{j}.quality_factor"),
                q,
                "1",
                Origin::Scenario,
                format!("modal decay rate with the viscous damping {rate:.1} 1/s"),
            );
        }
    }
}

/// Applies `[imperfection]`: scales the diagonal stiffness of the operating
/// pair so the free, short-circuited cos and sin modes sit at `f +- split/2`
/// (exact for the diagonal matrices of the uniform ring; for coupled
/// matrices it moves the diagonal entries the same way), and shifts electrode
/// B's modal forcing, harmonic `j` rotated by `j / n` times the phase error
/// (its pattern moved by `error / (n k)`). The clamped capacitance and the
/// electrode's stiffness correction do not change with the shift of a full
/// sinusoidal electrode.
fn apply_imperfection(
    imp: &crate::scenario::ImperfectionSection,
    n_waves: usize,
    stator: &mut matrices::StructuralMatrices,
    piezo: &mut piezo::PiezoCoupling,
    resolved: &mut ResolvedParameters,
) -> Result<(), ScenarioError> {
    if imp.is_ideal() {
        return Ok(());
    }
    let (ic, is) = (
        FourierBasis::cos_index(n_waves),
        FourierBasis::sin_index(n_waves),
    );
    let split = imp.frequency_split_hz;
    if split != 0.0 {
        let f = |i: usize| (stator.stiffness[(i, i)] / stator.mass[(i, i)]).sqrt() / (2.0 * PI);
        let (fc, fs) = (f(ic), f(is));
        if 0.5 * split.abs() >= fc.min(fs) {
            return Err(ScenarioError::field(
                "imperfection.frequency_split_hz",
                split,
                &format!(
                    "below twice the operating mode's frequency ({:.1} Hz)",
                    fc.min(fs)
                ),
            ));
        }
        for (i, now, target) in [(ic, fc, fc + 0.5 * split), (is, fs, fs - 0.5 * split)] {
            stator.stiffness[(i, i)] *= (target / now).powi(2);
        }
        resolved.push(
            "imperfection.frequency_split_hz",
            split,
            "Hz",
            Origin::Scenario,
            format!(
                "free operating pair at {:.2} and {:.2} Hz",
                fc + 0.5 * split,
                fs - 0.5 * split
            ),
        );
    }
    let err = imp.electrode_phase_error_deg;
    if err != 0.0 {
        let fb = &mut piezo.forcing_b;
        let harmonics = (fb.len() - 1) / 2;
        for j in 1..=harmonics {
            // A pattern moved by d along x: coefficients rotate by j k d = j err / n.
            let (sn, cs) = (j as f64 * err.to_radians() / n_waves as f64).sin_cos();
            let (a, b) = (
                fb[FourierBasis::cos_index(j)],
                fb[FourierBasis::sin_index(j)],
            );
            fb[FourierBasis::cos_index(j)] = a * cs - b * sn;
            fb[FourierBasis::sin_index(j)] = b * cs + a * sn;
        }
        resolved.push(
            "imperfection.electrode_phase_error_deg",
            err,
            "deg",
            Origin::Scenario,
            "electrode B shifted by error / (n k)",
        );
    }
    Ok(())
}
