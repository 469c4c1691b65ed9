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
mod parameter_table;
pub mod params;
pub mod piezo;
pub mod quadrature;

use std::f64::consts::PI;

use nalgebra::DVector;

pub use basis::FourierBasis;
pub use matrices::StructuralMatrices;
pub use params::{Origin, ResolvedParameters};
pub use piezo::PiezoCoupling;

use crate::scenario::{
    ElectrodeShape, ModelSection, MotorParameters, OverridesSection, Scenario, ScenarioError,
};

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
    /// Resolves parameters, calibrates and assembles everything, stage by
    /// stage: geometry and bases, the stator's stack and piezo coupling, its
    /// modulus (calibrated or not), the beam sections and the layer, the
    /// matrices, the preloaded equilibrium, the parameter table, then the
    /// modal damping and the imperfections. A stage's error stops the build.
    pub fn build(scenario: &Scenario) -> Result<Self, ModelError> {
        scenario.validate()?;
        let (p, set) = scenario.motor_parameters()?;
        let o = &scenario.overrides;
        let geometry = strip_geometry(&scenario.model, &p);
        let n_waves = geometry.n_waves;
        let k_op = geometry.operating_wave_number();
        let s = geometry.strip_width_m;
        let (stator_basis, rotor_basis) = fourier_bases(&scenario.model, &geometry);

        let stack = stator_stack(&p, o);
        let piezo = piezo_coupling(
            &p,
            &stack,
            scenario.model.electrode_shape,
            n_waves,
            &stator_basis,
        );
        let mut modulus = stator_modulus(scenario, &p, &set, &stack, &piezo, k_op)?;
        let (mut stator, operating_mode_rad_s) =
            stator_section(&p, o, &stack, &modulus, &piezo, k_op);
        let rotor = rotor_section(&p, o);
        let (layer, layer_derivation) = contact_layer(&p, o, scenario.preload.force_n);

        let mut stator_matrices = matrices::beam_matrices(&stator_basis, &stator, s);
        stator_matrices.stiffness += &piezo.stiffness_correction;
        if !piezo.is_uniform() {
            refine_for_electrodes(
                &stator_basis,
                n_waves,
                s,
                &mut stator,
                &mut stator_matrices,
                &mut modulus,
            )?;
        }
        check_drive_frequencies(scenario, &stator_matrices)?;
        let rotor_matrices = matrices::beam_matrices(&rotor_basis, &rotor, s);

        let rotor_rigid_mass_kg = rotor_rigid_mass_kg(&p, geometry.ring_fraction);
        let model_preload_n = scenario.preload.force_n * geometry.ring_fraction;
        let static_state = preloaded_equilibrium(
            &stator_basis,
            &rotor_basis,
            &stator_matrices,
            &rotor_matrices,
            &layer,
            s,
            model_preload_n,
        )?;
        check_layer_compression(&static_state, scenario.preload.force_n, p.layer_height_m)?;

        let mut model = Self {
            scenario: scenario.clone(),
            parameters: ResolvedParameters::default(),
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
            calibration: modulus.calibration,
            static_state,
        };
        let derivation = Derivation {
            motor: p,
            set,
            modulus,
            stator_total_height_m: stack.total_height_m,
            operating_mode_rad_s,
            layer: layer_derivation,
        };
        model.parameters = parameter_table::resolved_parameters(&model, &derivation);
        apply_modal_damping(
            &scenario.damping,
            n_waves,
            &mut model.stator_matrices,
            &mut model.rotor_matrices,
            &mut model.parameters,
        );
        apply_imperfection(
            &scenario.imperfection,
            n_waves,
            &mut model.stator_matrices,
            &mut model.piezo,
            &mut model.parameters,
        )?;
        Ok(model)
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

/// What the build derived on the way that the model does not keep: its
/// parameter table reports it.
struct Derivation {
    motor: MotorParameters,
    /// The `[motor]` keys the scenario sets.
    set: Vec<&'static str>,
    modulus: StatorModulus,
    /// `H = h_s + h_p` (m).
    stator_total_height_m: f64,
    /// The free stator's operating mode the damping was set at (rad/s).
    operating_mode_rad_s: f64,
    layer: LayerDerivation,
}

/// A `[motor]` value's origin: the scenario's if it sets the key.
fn origin_of(set: &[&str], name: &str) -> Origin {
    if set.contains(&name) {
        Origin::Scenario
    } else {
        Origin::Preset
    }
}

/// The model strip: `n_waves` of the ring's `ring_waves` wavelengths at the
/// contact radius.
fn strip_geometry(m: &ModelSection, p: &MotorParameters) -> Geometry {
    let ring_waves = m.ring_waves as usize;
    let n_waves = m.n_waves as usize;
    let wavelength_m = 2.0 * PI * p.contact_radius_m / ring_waves as f64;
    Geometry {
        ring_waves,
        n_waves,
        contact_radius_m: p.contact_radius_m,
        strip_width_m: p.strip_width_m,
        wavelength_m,
        model_length_m: n_waves as f64 * wavelength_m,
        ring_fraction: n_waves as f64 / ring_waves as f64,
    }
}

/// The stator's and the rotor's Fourier bases on the strip (the rotor's
/// harmonics the stator's unless set).
fn fourier_bases(m: &ModelSection, geometry: &Geometry) -> (FourierBasis, FourierBasis) {
    let stator = FourierBasis::new(geometry.model_length_m, m.harmonics as usize);
    let rotor = FourierBasis::new(
        geometry.model_length_m,
        m.rotor_harmonics.unwrap_or(m.harmonics) as usize,
    );
    (stator, rotor)
}

/// `integral of z^2 dz` over `[a, b]`.
fn slab_moment(a: f64, b: f64) -> f64 {
    (b.powi(3) - a.powi(3)) / 3.0
}

/// The stator's section: substrate `h_s` over piezo `h_p` of equal
/// stiffness (seed 2.118), so the neutral axis is at mid-height of `H`.
struct StatorStack {
    /// `H = h_s + h_p` (m).
    total_height_m: f64,
    /// The surface above the neutral axis, `H / 2` (m).
    surface_offset_m: f64,
    mass_per_area_kg_m2: f64,
    rotary_inertia_kg: f64,
}

fn stator_stack(p: &MotorParameters, o: &OverridesSection) -> StatorStack {
    let h_total = p.stator_height_m + p.piezo_height_m;
    let z_top = 0.5 * h_total;
    let z_piezo_top = -0.5 * h_total + p.piezo_height_m;
    StatorStack {
        total_height_m: h_total,
        surface_offset_m: z_top,
        mass_per_area_kg_m2: o.stator_mass_per_area_kg_m2.unwrap_or(
            p.stator_density_kg_m3 * p.stator_height_m + p.piezo_density_kg_m3 * p.piezo_height_m,
        ),
        rotary_inertia_kg: o.stator_rotary_inertia_kg.unwrap_or(
            p.stator_density_kg_m3 * slab_moment(z_piezo_top, z_top)
                + p.piezo_density_kg_m3 * slab_moment(-z_top, z_piezo_top),
        ),
    }
}

/// The electrodes' coupling on the stator basis; the piezo layer is the
/// stack's bottom `h_p`.
fn piezo_coupling(
    p: &MotorParameters,
    stack: &StatorStack,
    electrode_shape: ElectrodeShape,
    n_waves: usize,
    basis: &FourierBasis,
) -> PiezoCoupling {
    let piezo_layer = piezo::PiezoLayer {
        h31_n_c: p.piezo_h31_n_c,
        beta33_m_f: p.piezo_beta33_m_f,
        height_m: p.piezo_height_m,
        mid_plane_m: -0.5 * stack.total_height_m + 0.5 * p.piezo_height_m,
        strip_width_m: p.strip_width_m,
    };
    let profiles = piezo::electrode_profiles(electrode_shape, n_waves, basis);
    piezo::build_coupling(&piezo_layer, profiles, basis)
}

/// The stator's Young's modulus and where it comes from.
struct StatorModulus {
    youngs_modulus_pa: f64,
    origin: Origin,
    /// Set when `[calibration]` chose the modulus.
    calibration: Option<Calibration>,
    /// `H^3 / 12`, the section's second moment of area per width (m^3).
    second_moment_m3: f64,
}

/// The preset's or scenario's modulus, or under calibration the `E_s` that
/// puts the free stator's operating mode (electrodes short-circuited, i.e.
/// with the correction) at the target.
fn stator_modulus(
    scenario: &Scenario,
    p: &MotorParameters,
    set: &[&str],
    stack: &StatorStack,
    piezo: &PiezoCoupling,
    k_op: f64,
) -> Result<StatorModulus, ModelError> {
    let i_section = stack.total_height_m.powi(3) / 12.0;
    let mut modulus = StatorModulus {
        youngs_modulus_pa: p.stator_youngs_modulus_pa,
        origin: origin_of(set, "stator_youngs_modulus_pa"),
        calibration: None,
        second_moment_m3: i_section,
    };
    let cal = &scenario.calibration;
    if !cal.enabled {
        return Ok(modulus);
    }
    if let Some(d) = scenario.overrides.stator_bending_stiffness_n_m {
        return Err(ScenarioError::new(format!(
            "overrides.stator_bending_stiffness_n_m = {d}: conflicts with calibration.enabled = true \
             (calibration adjusts the stator bending stiffness); set calibration.enabled = false or remove the override"
        )));
    }
    let omega = 2.0 * PI * cal.stator_frequency_hz;
    let modal_mass = stack.mass_per_area_kg_m2 + stack.rotary_inertia_kg * k_op * k_op;
    let needed = (omega * omega * modal_mass - p.stator_foundation_stiffness_n_m3) / k_op.powi(4)
        - piezo.bending_correction_n_m;
    if needed <= 0.0 {
        return Err(ScenarioError::field(
            "calibration.stator_frequency_hz",
            cal.stator_frequency_hz,
            "high enough that the stator needs a positive bending stiffness",
        ));
    }
    let calibrated = needed / i_section;
    modulus.calibration = Some(Calibration {
        target_hz: cal.stator_frequency_hz,
        youngs_modulus_before_pa: modulus.youngs_modulus_pa,
        youngs_modulus_after_pa: calibrated,
    });
    modulus.youngs_modulus_pa = calibrated;
    modulus.origin = Origin::Calibrated;
    Ok(modulus)
}

/// The stator beam, its viscous damping per area giving quality factor Q
/// at the operating mode; with that mode's angular frequency (rad/s).
fn stator_section(
    p: &MotorParameters,
    o: &OverridesSection,
    stack: &StatorStack,
    modulus: &StatorModulus,
    piezo: &PiezoCoupling,
    k_op: f64,
) -> (BeamSection, f64) {
    let stator_bending_d = o
        .stator_bending_stiffness_n_m
        .unwrap_or(modulus.youngs_modulus_pa * modulus.second_moment_m3);
    let (stator_mass, stator_rotary) = (stack.mass_per_area_kg_m2, stack.rotary_inertia_kg);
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
        contact_offset_m: stack.surface_offset_m,
    };
    (stator, omega_op)
}

/// The rotor: substrate `h_r` with the layer below it; neutral axis at the
/// substrate's mid-plane (`h_c << h_r`, seed 2.126).
fn rotor_section(p: &MotorParameters, o: &OverridesSection) -> BeamSection {
    let hr2 = 0.5 * p.rotor_height_m;
    let rotor_mass = o.rotor_mass_per_area_kg_m2.unwrap_or(
        p.rotor_density_kg_m3 * p.rotor_height_m + p.layer_density_kg_m3 * p.layer_height_m,
    );
    let rotor_rotary = o.rotor_rotary_inertia_kg.unwrap_or(
        p.rotor_density_kg_m3 * slab_moment(-hr2, hr2)
            + p.layer_density_kg_m3 * slab_moment(-hr2 - p.layer_height_m, -hr2),
    );
    BeamSection {
        mass_per_area_kg_m2: rotor_mass,
        rotary_inertia_kg: rotor_rotary,
        bending_stiffness_n_m: o
            .rotor_bending_stiffness_n_m
            .unwrap_or(p.rotor_youngs_modulus_pa * p.rotor_height_m.powi(3) / 12.0),
        foundation_stiffness_n_m3: p.rotor_foundation_stiffness_n_m3,
        foundation_damping_ns_m3: p.rotor_foundation_damping_ns_m3,
        contact_offset_m: hr2 + p.layer_height_m,
    }
}

/// The layer's normal stiffness before the interface's and the pressure the
/// interface's is taken at.
struct LayerDerivation {
    bulk_normal_stiffness_n_m3: f64,
    nominal_pressure_pa: f64,
}

/// The thin bonded layer, plane strain: constrained modulus in compression,
/// shear modulus in shear (seed 2.133-2.135 with S11 ~ 0).
fn contact_layer(
    p: &MotorParameters,
    o: &OverridesSection,
    preload_force_n: f64,
) -> (LayerProperties, LayerDerivation) {
    let nu = p.layer_poisson_ratio;
    let constrained = p.layer_youngs_modulus_pa * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu));
    let shear = p.layer_youngs_modulus_pa / (2.0 * (1.0 + nu));
    // A rough interface in series with the bulk layer: an exponential
    // asperity law's stiffness p / sigma*, taken at the nominal pressure.
    let bulk_normal_stiffness = constrained / p.layer_height_m;
    let nominal_pressure_pa = preload_force_n / (2.0 * PI * p.contact_radius_m * p.strip_width_m);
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
    let derivation = LayerDerivation {
        bulk_normal_stiffness_n_m3: bulk_normal_stiffness,
        nominal_pressure_pa,
    };
    (layer, derivation)
}

/// Non-uniform electrodes (segmented) make the stiffness correction
/// non-uniform: under calibration, `E_s` is refined by Newton steps on the
/// operating pair's mean omega^2, which is linear in the bending stiffness.
fn refine_for_electrodes(
    basis: &FourierBasis,
    n_waves: usize,
    width_m: f64,
    stator: &mut BeamSection,
    stator_matrices: &mut StructuralMatrices,
    modulus: &mut StatorModulus,
) -> Result<(), ModelError> {
    let Some(cal) = modulus.calibration.as_mut() else {
        return Ok(());
    };
    let unit = matrices::bending_unit(basis, width_m);
    let target = (2.0 * PI * cal.target_hz).powi(2);
    for _ in 0..8 {
        let pair = modes::harmonic_pair(
            &stator_matrices.stiffness,
            &stator_matrices.mass,
            basis,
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
    modulus.youngs_modulus_pa = stator.bending_stiffness_n_m / modulus.second_moment_m3;
    cal.youngs_modulus_after_pa = modulus.youngs_modulus_pa;
    Ok(())
}

/// Equivalent mass of the rotor's rigid tangential motion for the model
/// strip, `(J_rotor + J_attached) / r^2 * ring_fraction` (kg).
fn rotor_rigid_mass_kg(p: &MotorParameters, ring_fraction: f64) -> f64 {
    (p.rotor_moment_of_inertia_kg_m2 + p.attached_inertia_kg_m2)
        / (p.contact_radius_m * p.contact_radius_m)
        * ring_fraction
}

/// The static equilibrium under the strip's preload.
fn preloaded_equilibrium(
    stator_basis: &FourierBasis,
    rotor_basis: &FourierBasis,
    stator_matrices: &StructuralMatrices,
    rotor_matrices: &StructuralMatrices,
    layer: &LayerProperties,
    width_m: f64,
    model_preload_n: f64,
) -> Result<StaticEquilibrium, ModelError> {
    matrices::static_equilibrium(
        stator_basis,
        rotor_basis,
        stator_matrices,
        rotor_matrices,
        layer,
        width_m,
        model_preload_n,
    )
    .ok_or_else(|| {
        ScenarioError::new(
            "the static equilibrium under the preload has no finite solution: the stiffnesses (stator foundation, contact layer, rotor and its disc spring) are singular or overflow together; check the [motor] and [overrides] values",
        )
    })
}

/// The Kelvin-Voigt layer is linear only for compressions well below its
/// height; one beyond it is outside the model.
fn check_layer_compression(
    static_state: &StaticEquilibrium,
    preload_force_n: f64,
    layer_height_m: f64,
) -> Result<(), ModelError> {
    if static_state.layer_compression_m >= layer_height_m {
        let limit = preload_force_n * layer_height_m / static_state.layer_compression_m;
        return Err(ScenarioError::field(
            "preload.force_n",
            preload_force_n,
            &format!(
                "below {limit:.4e} N: this preload compresses the {:e} m contact layer by {:.3e} m, beyond its height",
                layer_height_m, static_state.layer_compression_m
            ),
        ));
    }
    Ok(())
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
