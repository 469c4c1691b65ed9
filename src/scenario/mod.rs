//! Scenario files (TOML): schema, reading with precise errors, validation.
//!
//! A scenario names a preset (`usr60`, the default) and overrides any value
//! of it. Unknown keys are errors. Every error is one line that names the
//! field, the value and what is allowed.

pub mod motor;
pub mod schedule;

use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};

pub use motor::{
    MotorParameters, MotorSection, OverridesSection, ParamSpec, Rule, MOTOR_PARAMETERS,
    OVERRIDE_PARAMETERS,
};

/// An invalid or unreadable scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// The whole message, one line.
    pub message: String,
}

impl ScenarioError {
    pub fn new(message: impl Into<String>) -> Self {
        Self {
            message: message.into(),
        }
    }

    /// `field = value: must be allowed`.
    pub fn field(field: &str, value: impl fmt::Display, allowed: &str) -> Self {
        Self::new(format!("{field} = {value}: must be {allowed}"))
    }
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ScenarioError {}

/// `[calibration]`: put the free stator's operating mode at a frequency.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationSection {
    /// Adjust the stator Young's modulus so that the free stator's operating
    /// mode (short-circuited electrodes) sits at `stator_frequency_hz`.
    pub enabled: bool,
    /// Target frequency; the USR60 stator's measured resonance (Fig. 4.4).
    pub stator_frequency_hz: f64,
}

impl Default for CalibrationSection {
    fn default() -> Self {
        Self {
            enabled: true,
            stator_frequency_hz: 38_700.0,
        }
    }
}

/// Shape of the electrode potential along the circumference.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ElectrodeShape {
    /// `sin(n k x)` for A and `cos(n k x)` for B over the whole model (seed eq. 2.82).
    #[default]
    Sinusoidal,
    /// The USR60's half-wavelength segments of alternating polarisation: A
    /// over four wavelengths, B over four more after a quarter-wavelength gap,
    /// three quarters of a wavelength without electrode (Fig. 1.10). Full ring only.
    Segmented,
}

/// `[model]`: discretisation.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    /// Waves on the full ring (USR60: 9).
    pub ring_waves: u32,
    /// Waves over the model length: the model is `n_waves / ring_waves` of the ring.
    pub n_waves: u32,
    /// Fourier harmonics `N` of the stator field (basis: 1, cos, sin of j = 1..N).
    pub harmonics: u32,
    /// Harmonics of the rotor field; the stator's when omitted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_harmonics: Option<u32>,
    pub electrode_shape: ElectrodeShape,
    /// The rotor lifted off the stator: no contact, the stator vibrates
    /// freely under the drive (the free stator of seed Figs. 4.5-4.6 and
    /// `usm modes` block e) and the rotor stays at rest. Transient only.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub free_stator: bool,
}

impl Default for ModelSection {
    fn default() -> Self {
        Self {
            ring_waves: 9,
            n_waves: 3,
            harmonics: 15,
            rotor_harmonics: None,
            electrode_shape: ElectrodeShape::Sinusoidal,
            free_stator: false,
        }
    }
}

/// Drive waveform.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Waveform {
    #[default]
    Sine,
    /// Band-limited square wave of the same amplitude, phase and frequency:
    /// the odd harmonics up to `square_harmonics`, amplitudes `4/(pi n)`.
    Square,
}

/// `[excitation]`: `V_A = voltage_a_v sin(Omega t)`, `V_B = voltage_b_v cos(Omega t + phase)`,
/// or their band-limited square waves.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ExcitationSection {
    pub frequency_hz: f64,
    pub voltage_a_v: f64,
    pub voltage_b_v: f64,
    pub phase_deg: f64,
    /// Phase `Omega t` at t = 0 (the switch-on instant).
    pub start_phase_deg: f64,
    pub waveform: Waveform,
    /// Highest odd harmonic of the square wave (odd, >= 1); ignored for `sine`.
    pub square_harmonics: u32,
}

impl Default for ExcitationSection {
    fn default() -> Self {
        Self {
            frequency_hz: 41_000.0,
            voltage_a_v: 100.0,
            voltage_b_v: 100.0,
            phase_deg: 0.0,
            start_phase_deg: 0.0,
            waveform: Waveform::Sine,
            square_harmonics: 9,
        }
    }
}

/// `[preload]`: axial force pressing the rotor on the stator.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PreloadSection {
    /// Force carried by the contact at static equilibrium, full ring (Fig. 4.11: 250 N).
    pub force_n: f64,
}

impl Default for PreloadSection {
    fn default() -> Self {
        Self { force_n: 250.0 }
    }
}

/// How the rotor is loaded.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum LoadMode {
    /// Rotor with its inertia against a load torque.
    #[default]
    Torque,
    /// Rotor speed prescribed (speed-controlled test rig); torque is the output.
    Speed,
}

/// `[load]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LoadSection {
    pub mode: LoadMode,
    /// Load torque opposing the motor's driving direction (torque mode).
    pub torque_nm: f64,
    /// Prescribed speed, positive in the direction the forward wave drives (speed mode).
    pub speed_rpm: f64,
}

/// Friction law name.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum FrictionLawName {
    /// Switched stick/slip with static and kinetic coefficients.
    #[default]
    Coulomb,
    /// Seed law 2: `(2/pi)(mu0 + a v^2) atan(alpha v)`.
    Smoothed,
    /// Pure slip, `mu sign(v)` of the surfaces' relative speed.
    Slip,
}

/// `[friction]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionSection {
    pub law: FrictionLawName,
    /// Coulomb static coefficient.
    pub mu_static: f64,
    /// Coulomb kinetic coefficient, and the `slip` law's coefficient.
    pub mu_kinetic: f64,
    /// Smoothed law: coefficient `mu0`.
    pub mu0: f64,
    /// Smoothed law: velocity coefficient `a` in s^2/m^2.
    pub a_s2_m2: f64,
    /// Smoothed law: slope `alpha` in s/m.
    pub alpha_s_m: f64,
}

impl Default for FrictionSection {
    fn default() -> Self {
        Self {
            law: FrictionLawName::Coulomb,
            mu_static: 0.2,
            mu_kinetic: 0.2,
            mu0: 0.2,
            a_s2_m2: 0.0,
            alpha_s_m: 200.0,
        }
    }
}

/// `[simulation]`: the transient run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSection {
    pub duration_s: f64,
    pub relative_tolerance: f64,
    pub absolute_tolerance: f64,
    /// Time-stepping scheme (`docs/speed.md` has the measurements):
    /// "dopri5" (Dormand-Prince 5(4), every state explicit: the default),
    /// "dop853" (8th order, the scheme of usm 0.1-0.3, kept for comparison)
    /// or "ark548" (additive Kennedy-Carpenter 5(4): the structure explicit,
    /// each layer point's shear diagonally implicit; for stiff layers,
    /// relaxation times well below the step). `method` is accepted as an
    /// older name of the key.
    #[serde(alias = "method")]
    pub scheme: IntegrationMethod,
    /// Bound on the energy balance residual relative to the energy supplied:
    /// past it the summary warns, `run_status` records when, and
    /// `usm run --strict` stops the run there.
    pub balance_tolerance: f64,
    /// Runaway protection: stop cleanly (file complete, reason recorded)
    /// after this much wall time or this many integrator steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_wall_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u64>,
    /// Material points of the layer per wavelength (default 64). The
    /// tangential resultant converges at first order in their spacing
    /// (0.87 % of the speed at 128 under 0.1 N m, `tests/steady_transient.rs`);
    /// `usm run --layer-points` overrides the total.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub layer_points_per_wave: Option<u32>,
    /// The pressure each layer point's friction sees: `"cell"` (the default)
    /// averages it over the point's cell with a hat weight, so a point
    /// meets a zone's entry over its cell's crossing time and the layer
    /// converges at first order in the spacing; `"point"` takes the
    /// pressure at the point itself, so the point meets the entry at its own
    /// crossing, a located event (`docs/speed.md`: 0.17 % of the dragging
    /// torque at 32 points per wavelength, at the cell averages' steps at 64).
    #[serde(default, skip_serializing_if = "LayerPressure::is_cell")]
    pub layer_pressure: LayerPressure,
    /// The transient engine: `"material_point"` (the default: every carrier
    /// period and every layer point resolved) or `"envelope"` (the operating
    /// wave's slow flow in the wave frame, the seed's layer without time
    /// derivatives: `docs/envelope.md`); `usm run --engine` overrides it.
    #[serde(default, skip_serializing_if = "SimulationEngine::is_material_point")]
    pub engine: SimulationEngine,
}

/// `simulation.engine`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum SimulationEngine {
    #[default]
    #[value(name = "material_point")]
    MaterialPoint,
    Envelope,
}

impl SimulationEngine {
    /// The default, which a written scenario leaves out.
    pub fn is_material_point(&self) -> bool {
        *self == SimulationEngine::MaterialPoint
    }

    /// The name `simulation.engine` gives the choice.
    pub fn name(&self) -> &'static str {
        match self {
            SimulationEngine::MaterialPoint => "material_point",
            SimulationEngine::Envelope => "envelope",
        }
    }
}

/// `simulation.layer_pressure`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum LayerPressure {
    #[default]
    Cell,
    Point,
}

impl LayerPressure {
    /// The default, which a written scenario leaves out.
    pub fn is_cell(&self) -> bool {
        *self == LayerPressure::Cell
    }
}

/// The name `simulation.layer_pressure` gives the choice.
pub fn layer_pressure_name(p: LayerPressure) -> &'static str {
    match p {
        LayerPressure::Cell => "cell",
        LayerPressure::Point => "point",
    }
}

/// Longest run a scenario may ask for, in excitation periods (at the usual
/// 0.1 ms of motor time per wall second, 1e7 periods of 41 kHz take 70 hours).
pub const MAX_PERIODS: f64 = 1e7;

/// `simulation.scheme`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum IntegrationMethod {
    #[default]
    Dopri5,
    Dop853,
    Ark548,
}

impl Default for SimulationSection {
    fn default() -> Self {
        Self {
            duration_s: 5.0e-3,
            relative_tolerance: 1.0e-7,
            absolute_tolerance: 1.0e-13,
            scheme: IntegrationMethod::Dopri5,
            balance_tolerance: 1.0e-6,
            max_wall_s: None,
            max_steps: None,
            layer_points_per_wave: None,
            layer_pressure: LayerPressure::Cell,
            engine: SimulationEngine::MaterialPoint,
        }
    }
}

/// `[output]`: what is written where.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    pub path: String,
    /// Samples per excitation period.
    pub samples_per_period: u32,
    /// Motor time between checkpoints (`/checkpoint`: the complete state a
    /// warm start, `usm run --from`, resumes from); a run always writes one at
    /// its end. Checkpoint times end integration segments.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_every_s: Option<f64>,
    /// Write `/scene` (`foxglove.SceneUpdate`: the unrolled stator and rotor
    /// surfaces, displacement magnified, the rotor face coloured by each
    /// layer point's contact state) every this many samples; off when unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scene_every_samples: Option<u32>,
    /// Displacement magnification of `/scene`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scene_magnification: Option<f64>,
    /// Write `/harmonic_power` every sample: per stator and rotor harmonic
    /// the power fed by the contact's normal elastic and viscous pressure
    /// and its tangential stress, the damping's, and the harmonic's energy
    /// (the ledger of a growing harmonic; `usm analyze` splits its growth
    /// rate by it).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub harmonic_powers: bool,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self {
            path: "outputs/run.mcap".to_string(),
            samples_per_period: 32,
            checkpoint_every_s: None,
            scene_every_samples: None,
            scene_magnification: None,
            harmonic_powers: false,
        }
    }
}

/// `[initial]`: the state the run starts from, as a deviation from the static
/// preloaded equilibrium (default: rest). A seeded random perturbation puts
/// `perturbation_m` on every stator and rotor harmonic but the operating one,
/// each with a random spatial phase; explicit entries add to it. So an
/// instability grows from a stated level, not from round-off.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct InitialSection {
    /// Seed of the random perturbation (ChaCha8, stable across platforms).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Amplitude of each perturbed harmonic (m); needs `seed`.
    pub perturbation_m: f64,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub stator: Vec<InitialMode>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub rotor: Vec<InitialMode>,
    /// Initial rotor speed (rpm, motor convention as `[load] speed_rpm`);
    /// used in torque mode (speed mode prescribes the speed).
    #[serde(skip_serializing_if = "is_zero")]
    pub rotor_speed_rpm: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl InitialSection {
    pub fn is_rest(&self) -> bool {
        *self == Self::default()
    }
}

/// `[[initial.stator]]`, `[[initial.rotor]]`: modal displacement and
/// velocity of one harmonic, `w = cos_m cos(j k x) + sin_m sin(j k x)`
/// (harmonic 0: the constant mode `w = cos_m`, its `sin` entries zero).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct InitialMode {
    pub harmonic: u32,
    pub cos_m: f64,
    pub sin_m: f64,
    pub cos_velocity_m_s: f64,
    pub sin_velocity_m_s: f64,
}

/// `[imperfection]`: departures of the real motor from the ideal ring
/// (seed Sections 1.1 and 4.4).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ImperfectionSection {
    /// Split of the operating pair (Hz): the free stator's cos mode at
    /// `f + split/2`, its sin mode at `f - split/2` (electrodes short-circuited).
    pub frequency_split_hz: f64,
    /// Spatial phase error of electrode B in degrees of the operating wave:
    /// its pattern is shifted by `error / (n k)` along the ring.
    pub electrode_phase_error_deg: f64,
}

impl ImperfectionSection {
    pub fn is_ideal(&self) -> bool {
        *self == Self::default()
    }
}

/// `[damping]`: modal damping of the stator's and rotor's harmonics added to
/// the viscous damping per area (the stator's set by
/// `stator_quality_factor` at the operating mode, the rotor's foundation
/// dashpot): harmonic `j` of a body gets `d_j = m_j omega_j / Q_j` on its cos
/// and sin coordinates, `m_j` and `omega_j` its uncoupled modal mass and
/// frequency (loss in the bodies and their mounts; the seed damps the rotor's
/// vibrations by layered springs, Section 4.4). None by default.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct DampingSection {
    /// Quality factor of every stator harmonic but the operating one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stator_quality_factor: Option<f64>,
    /// Quality factor of every rotor harmonic but the operating one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_quality_factor: Option<f64>,
    /// Per-harmonic quality factors (override the uniform value; the
    /// operating harmonic too).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub stator: Vec<HarmonicDamping>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub rotor: Vec<HarmonicDamping>,
}

impl DampingSection {
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }

    /// The quality factor of harmonic `j` (`None`: no added damping).
    pub fn quality_factor(&self, rotor: bool, j: u32, operating: u32) -> Option<f64> {
        let (uniform, list) = if rotor {
            (self.rotor_quality_factor, &self.rotor)
        } else {
            (self.stator_quality_factor, &self.stator)
        };
        list.iter()
            .find(|h| h.harmonic == j)
            .map(|h| h.quality_factor)
            .or(if j == operating { None } else { uniform })
    }
}

/// `[[damping.stator]]`, `[[damping.rotor]]`: one harmonic's quality factor.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HarmonicDamping {
    pub harmonic: u32,
    pub quality_factor: f64,
}

/// A quantity a schedule can change.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    FrequencyHz,
    VoltageAV,
    VoltageBV,
    PhaseDeg,
    LoadTorqueNm,
    SpeedRpm,
    /// Axial preload (N, full ring, > 0): the disc spring's far end moves so that
    /// the contact carries this force at rest.
    PreloadN,
}

/// `[[schedule]]`: from `time_s` on, `quantity` goes linearly to `value`
/// over `ramp_s` (0: a step). The frequency changes keep the phase continuous.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleEntry {
    pub time_s: f64,
    pub quantity: Quantity,
    pub value: f64,
    #[serde(default)]
    pub ramp_s: f64,
}

/// A whole scenario as read from TOML (all sections optional).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Preset the scenario starts from; `usr60` when omitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    #[serde(default)]
    pub motor: MotorSection,
    #[serde(default)]
    pub overrides: OverridesSection,
    #[serde(default)]
    pub calibration: CalibrationSection,
    #[serde(default)]
    pub model: ModelSection,
    #[serde(default)]
    pub excitation: ExcitationSection,
    #[serde(default)]
    pub preload: PreloadSection,
    #[serde(default)]
    pub load: LoadSection,
    #[serde(default)]
    pub friction: FrictionSection,
    #[serde(default)]
    pub simulation: SimulationSection,
    #[serde(default)]
    pub output: OutputSection,
    #[serde(default, skip_serializing_if = "InitialSection::is_rest")]
    pub initial: InitialSection,
    #[serde(default, skip_serializing_if = "ImperfectionSection::is_ideal")]
    pub imperfection: ImperfectionSection,
    #[serde(default, skip_serializing_if = "DampingSection::is_none")]
    pub damping: DampingSection,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub schedule: Vec<ScheduleEntry>,
}

/// Names of the built-in presets.
pub const PRESETS: &[&str] = &["usr60"];

impl Scenario {
    /// The built-in preset `name`.
    pub fn preset(name: &str) -> Result<Self, ScenarioError> {
        match name {
            "usr60" => Ok(Self {
                name: Some("usr60".into()),
                description: Some("Shinsei USR60 reference, seed Table 2.2".into()),
                preset: Some("usr60".into()),
                ..Self::default()
            }),
            other => Err(ScenarioError::field(
                "preset",
                format!("\"{other}\""),
                &format!("one of {PRESETS:?}"),
            )),
        }
    }

    /// The scenario `usm run` uses without a file: the calibrated rig's
    /// start-up (`scenarios/usr60-rig-startup.toml`, built in).
    pub fn default_run() -> Self {
        Self::from_toml_str(
            include_str!("../../scenarios/usr60-rig-startup.toml"),
            "built-in usr60-rig-startup",
        )
        .expect("built-in scenario is valid")
    }

    /// Parses TOML text; `origin` names the source in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| toml_error(&e, text, origin))?;
        scenario
            .validate()
            .map_err(|e| ScenarioError::new(format!("{origin}: {e}")))?;
        Ok(scenario)
    }

    /// Reads and validates a scenario file.
    pub fn from_file(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            ScenarioError::new(format!("cannot read scenario file {}: {e}", path.display()))
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Reads `path`, or the `usr60` preset when `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, ScenarioError> {
        match path {
            Some(p) => Self::from_file(p),
            None => Self::preset("usr60"),
        }
    }

    /// The preset's motor parameters with this scenario's values applied.
    pub fn motor_parameters(&self) -> Result<(MotorParameters, Vec<&'static str>), ScenarioError> {
        let mut params = match self.preset.as_deref().unwrap_or("usr60") {
            "usr60" => MotorParameters::usr60(),
            other => {
                return Err(ScenarioError::field(
                    "preset",
                    format!("\"{other}\""),
                    &format!("one of {PRESETS:?}"),
                ))
            }
        };
        let set = params.overlay(&self.motor);
        Ok((params, set))
    }

    /// Excitation periods in `[0, duration_s]`, `integral of f dt` over the
    /// frequency schedule (exact: the schedule is piecewise linear).
    pub fn excitation_periods(&self, duration_s: f64) -> f64 {
        schedule::Signal::from_schedule(
            self.excitation.frequency_hz,
            Quantity::FrequencyHz,
            &self.schedule,
        )
        .integral(duration_s)
    }

    /// The run may hold at most [`MAX_PERIODS`] excitation periods, counted
    /// over the frequencies the schedule reaches.
    pub fn check_period_bound(&self, field: &str, duration_s: f64) -> Result<(), ScenarioError> {
        let periods = self.excitation_periods(duration_s);
        if periods > MAX_PERIODS {
            let (_, f_max) = self.frequency_signal().range();
            return Err(ScenarioError::field(
                field,
                format!("{duration_s:e}"),
                &format!(
                    "at most {MAX_PERIODS:e} excitation periods (this drive, up to {f_max:e} Hz, makes {periods:.4e})"
                ),
            ));
        }
        Ok(())
    }

    /// The drive frequency in time.
    pub fn frequency_signal(&self) -> schedule::Signal {
        schedule::Signal::from_schedule(
            self.excitation.frequency_hz,
            Quantity::FrequencyHz,
            &self.schedule,
        )
    }

    /// Every voltage amplitude the drive reaches stays within the piezo
    /// layer's field limit, `motor.piezo_max_field_v_m * motor.piezo_height_m`.
    fn check_drive_limits(&self) -> Result<(), ScenarioError> {
        let (p, _) = self.motor_parameters()?;
        let limit_v = p.piezo_max_field_v_m * p.piezo_height_m;
        let allowed = format!(
            "at most {limit_v} V (the piezo layer's field limit motor.piezo_max_field_v_m = {:e} V/m over motor.piezo_height_m = {:e} m)",
            p.piezo_max_field_v_m, p.piezo_height_m
        );
        let e = &self.excitation;
        for (field, v) in [
            ("excitation.voltage_a_v", e.voltage_a_v),
            ("excitation.voltage_b_v", e.voltage_b_v),
        ] {
            if v > limit_v {
                return Err(ScenarioError::field(field, v, &allowed));
            }
        }
        for (i, entry) in self.schedule.iter().enumerate() {
            let voltage = matches!(entry.quantity, Quantity::VoltageAV | Quantity::VoltageBV);
            if voltage && entry.value.abs() > limit_v {
                return Err(ScenarioError::field(
                    &format!("schedule[{i}].value"),
                    entry.value,
                    &allowed,
                ));
            }
        }
        Ok(())
    }

    /// Checks every value against its rule, section by section in this
    /// order; the first violation is returned.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let (_, _) = self.motor_parameters()?;
        validate_parameter_values("motor", &self.motor.set_values(), MOTOR_PARAMETERS)?;
        validate_parameter_values(
            "overrides",
            &self.overrides.set_values(),
            OVERRIDE_PARAMETERS,
        )?;
        check(
            "calibration.stator_frequency_hz",
            self.calibration.stator_frequency_hz,
            Rule::Positive,
        )?;
        validate_model(&self.model)?;
        validate_excitation(&self.excitation)?;
        check("preload.force_n", self.preload.force_n, Rule::Positive)?;
        check_finite("load.torque_nm", self.load.torque_nm)?;
        check_finite("load.speed_rpm", self.load.speed_rpm)?;
        validate_friction(&self.friction)?;
        validate_simulation(&self.simulation)?;
        validate_samples_per_period(&self.output)?;
        validate_schedule(&self.schedule, self.load.mode)?;
        self.check_drive_limits()?;
        self.check_period_bound("simulation.duration_s", self.simulation.duration_s)?;
        validate_initial_state(&self.initial)?;
        let n = self.model.harmonics;
        let nr = self.model.rotor_harmonics.unwrap_or(n);
        validate_damping(&self.damping, n, nr)?;
        validate_initial_modes(&self.initial, n, nr)?;
        validate_imperfection(&self.imperfection)?;
        validate_scene_and_path(&self.output)
    }

    /// The scenario as TOML text (for MCAP attachments and `replay`).
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("scenario serialises")
    }
}

/// `[motor]` or `[overrides]` (`section`): each value set against its spec's rule.
fn validate_parameter_values(
    section: &str,
    values: &[(&'static str, f64)],
    specs: &[ParamSpec],
) -> Result<(), ScenarioError> {
    for &(name, value) in values {
        let spec = specs.iter().find(|s| s.name == name).expect("declared");
        if let Some(allowed) = spec.rule.check(value) {
            return Err(ScenarioError::field(
                &format!("{section}.{name}"),
                value,
                allowed,
            ));
        }
    }
    Ok(())
}

/// `[model]`: a periodic sector of the ring whose basis holds the operating mode.
fn validate_model(m: &ModelSection) -> Result<(), ScenarioError> {
    if m.ring_waves < 1 {
        return Err(ScenarioError::field(
            "model.ring_waves",
            m.ring_waves,
            "an integer >= 1",
        ));
    }
    if m.n_waves < 1 || m.n_waves > m.ring_waves || m.ring_waves % m.n_waves != 0 {
        return Err(ScenarioError::field(
            "model.n_waves",
            m.n_waves,
            &format!(
                "an integer >= 1 that divides model.ring_waves = {} (the model must be a periodic sector of the ring)",
                m.ring_waves
            ),
        ));
    }
    if m.harmonics < m.n_waves {
        return Err(ScenarioError::field(
            "model.harmonics",
            m.harmonics,
            &format!(
                "an integer >= model.n_waves = {} (the basis must contain the operating mode)",
                m.n_waves
            ),
        ));
    }
    if m.harmonics > 200 {
        return Err(ScenarioError::field(
            "model.harmonics",
            m.harmonics,
            "<= 200",
        ));
    }
    if let Some(nr) = m.rotor_harmonics {
        if nr < m.n_waves || nr > 200 {
            return Err(ScenarioError::field(
                "model.rotor_harmonics",
                nr,
                &format!(
                    "an integer with model.n_waves = {} <= value <= 200",
                    m.n_waves
                ),
            ));
        }
    }
    if m.electrode_shape == ElectrodeShape::Segmented && m.n_waves != m.ring_waves {
        return Err(ScenarioError::field(
            "model.electrode_shape",
            "\"segmented\"",
            &format!(
                "\"sinusoidal\" unless the model is the full ring (model.n_waves = model.ring_waves = {})",
                m.ring_waves
            ),
        ));
    }
    Ok(())
}

/// `[excitation]` on its own (the drive's voltage limit is checked with the
/// schedule, later).
fn validate_excitation(e: &ExcitationSection) -> Result<(), ScenarioError> {
    check("excitation.frequency_hz", e.frequency_hz, Rule::Positive)?;
    check("excitation.voltage_a_v", e.voltage_a_v, Rule::NonNegative)?;
    check("excitation.voltage_b_v", e.voltage_b_v, Rule::NonNegative)?;
    check_finite("excitation.phase_deg", e.phase_deg)?;
    check_finite("excitation.start_phase_deg", e.start_phase_deg)?;
    if e.square_harmonics % 2 == 0 {
        return Err(ScenarioError::field(
            "excitation.square_harmonics",
            e.square_harmonics,
            "an odd integer >= 1 (the highest odd harmonic of the square wave)",
        ));
    }
    Ok(())
}

fn validate_friction(f: &FrictionSection) -> Result<(), ScenarioError> {
    check("friction.mu_static", f.mu_static, Rule::NonNegative)?;
    check("friction.mu_kinetic", f.mu_kinetic, Rule::NonNegative)?;
    if f.mu_kinetic > f.mu_static {
        return Err(ScenarioError::field(
            "friction.mu_kinetic",
            f.mu_kinetic,
            &format!("<= friction.mu_static = {}", f.mu_static),
        ));
    }
    check("friction.mu0", f.mu0, Rule::NonNegative)?;
    check("friction.a_s2_m2", f.a_s2_m2, Rule::NonNegative)?;
    check("friction.alpha_s_m", f.alpha_s_m, Rule::Positive)
}

fn validate_simulation(s: &SimulationSection) -> Result<(), ScenarioError> {
    check("simulation.duration_s", s.duration_s, Rule::Positive)?;
    check(
        "simulation.balance_tolerance",
        s.balance_tolerance,
        Rule::Positive,
    )?;
    if let Some(w) = s.max_wall_s {
        check("simulation.max_wall_s", w, Rule::Positive)?;
    }
    if let Some(p) = s.layer_points_per_wave {
        if p < 8 {
            return Err(ScenarioError::field(
                "simulation.layer_points_per_wave",
                p,
                "an integer >= 8",
            ));
        }
    }
    if s.max_steps == Some(0) {
        return Err(ScenarioError::field(
            "simulation.max_steps",
            0,
            "an integer >= 1",
        ));
    }
    check(
        "simulation.relative_tolerance",
        s.relative_tolerance,
        Rule::Positive,
    )?;
    check(
        "simulation.absolute_tolerance",
        s.absolute_tolerance,
        Rule::Positive,
    )?;
    if s.relative_tolerance >= 1e-2 {
        return Err(ScenarioError::field(
            "simulation.relative_tolerance",
            s.relative_tolerance,
            "< 1e-2",
        ));
    }
    Ok(())
}

/// `output.samples_per_period`, checked before the schedule (the rest of
/// `[output]` comes last).
fn validate_samples_per_period(o: &OutputSection) -> Result<(), ScenarioError> {
    if o.samples_per_period < 2 {
        return Err(ScenarioError::field(
            "output.samples_per_period",
            o.samples_per_period,
            "an integer >= 2",
        ));
    }
    Ok(())
}

/// `[[schedule]]`: times, values, and quantities the load mode can change.
fn validate_schedule(schedule: &[ScheduleEntry], load_mode: LoadMode) -> Result<(), ScenarioError> {
    for (i, e) in schedule.iter().enumerate() {
        check(
            &format!("schedule[{i}].time_s"),
            e.time_s,
            Rule::NonNegative,
        )?;
        check(
            &format!("schedule[{i}].ramp_s"),
            e.ramp_s,
            Rule::NonNegative,
        )?;
        check_finite(&format!("schedule[{i}].value"), e.value)?;
        let positive = match e.quantity {
            Quantity::FrequencyHz => Some("frequency_hz"),
            Quantity::PreloadN => Some("preload_n"),
            _ => None,
        };
        if let Some(name) = positive.filter(|_| e.value <= 0.0) {
            return Err(ScenarioError::field(
                &format!("schedule[{i}].value"),
                e.value,
                &format!("> 0 for {name}"),
            ));
        }
        let wrong_mode = match e.quantity {
            Quantity::LoadTorqueNm => load_mode != LoadMode::Torque,
            Quantity::SpeedRpm => load_mode != LoadMode::Speed,
            _ => false,
        };
        if wrong_mode {
            return Err(ScenarioError::field(
                &format!("schedule[{i}].quantity"),
                format!("{:?}", e.quantity),
                "a quantity of the load mode in [load] (load_torque_nm in torque mode, speed_rpm in speed mode)",
            ));
        }
    }
    Ok(())
}

/// `[initial]`'s speed and random perturbation (its modes come after `[damping]`).
fn validate_initial_state(init: &InitialSection) -> Result<(), ScenarioError> {
    if !init.rotor_speed_rpm.is_finite() {
        return Err(ScenarioError::field(
            "initial.rotor_speed_rpm",
            init.rotor_speed_rpm,
            "a finite speed (rpm)",
        ));
    }
    if !(init.perturbation_m.is_finite() && init.perturbation_m >= 0.0) {
        return Err(ScenarioError::field(
            "initial.perturbation_m",
            init.perturbation_m,
            "a finite amplitude >= 0 (m)",
        ));
    }
    if init.perturbation_m > 0.0 && init.seed.is_none() {
        return Err(ScenarioError::new(
            "initial.perturbation_m needs initial.seed (an integer >= 0) for its random phases",
        ));
    }
    Ok(())
}

/// `[damping]`: the uniform quality factors, then each body's list against
/// its `stator_harmonics` / `rotor_harmonics`.
fn validate_damping(
    d: &DampingSection,
    stator_harmonics: u32,
    rotor_harmonics: u32,
) -> Result<(), ScenarioError> {
    for (k, q) in [
        ("damping.stator_quality_factor", d.stator_quality_factor),
        ("damping.rotor_quality_factor", d.rotor_quality_factor),
    ] {
        if let Some(q) = q {
            if !(q.is_finite() && q > 0.0) {
                return Err(ScenarioError::field(k, q, "a finite quality factor > 0"));
            }
        }
    }
    for (body, list, max) in [
        ("stator", &d.stator, stator_harmonics),
        ("rotor", &d.rotor, rotor_harmonics),
    ] {
        for (i, h) in list.iter().enumerate() {
            let f = |k: &str| format!("damping.{body}[{i}].{k}");
            if h.harmonic < 1 || h.harmonic > max {
                return Err(ScenarioError::field(
                    &f("harmonic"),
                    h.harmonic,
                    &format!("an integer in 1..={max} (the {body}'s harmonics)"),
                ));
            }
            if list[..i].iter().any(|o| o.harmonic == h.harmonic) {
                return Err(ScenarioError::field(
                    &f("harmonic"),
                    h.harmonic,
                    "a harmonic not listed before",
                ));
            }
            if !(h.quality_factor.is_finite() && h.quality_factor > 0.0) {
                return Err(ScenarioError::field(
                    &f("quality_factor"),
                    h.quality_factor,
                    "a finite quality factor > 0",
                ));
            }
        }
    }
    Ok(())
}

/// `[[initial.stator]]`, `[[initial.rotor]]`: harmonics within each body's
/// basis, finite amplitudes, no sin part for the constant mode.
fn validate_initial_modes(
    init: &InitialSection,
    stator_harmonics: u32,
    rotor_harmonics: u32,
) -> Result<(), ScenarioError> {
    for (body, modes, max) in [
        ("stator", &init.stator, stator_harmonics),
        ("rotor", &init.rotor, rotor_harmonics),
    ] {
        for (i, m) in modes.iter().enumerate() {
            let f = |k: &str| format!("initial.{body}[{i}].{k}");
            if m.harmonic > max {
                return Err(ScenarioError::field(
                    &f("harmonic"),
                    m.harmonic,
                    &format!(
                        "an integer in 0..={max} (the {body}'s harmonics, 0 the constant mode)"
                    ),
                ));
            }
            if m.harmonic == 0 {
                for (k, v) in [("sin_m", m.sin_m), ("sin_velocity_m_s", m.sin_velocity_m_s)] {
                    if v != 0.0 {
                        return Err(ScenarioError::field(
                            &f(k),
                            v,
                            "0 for harmonic 0 (the constant mode has no sin part)",
                        ));
                    }
                }
            }
            for (k, v) in [
                ("cos_m", m.cos_m),
                ("sin_m", m.sin_m),
                ("cos_velocity_m_s", m.cos_velocity_m_s),
                ("sin_velocity_m_s", m.sin_velocity_m_s),
            ] {
                if !v.is_finite() {
                    return Err(ScenarioError::field(&f(k), v, "a finite number"));
                }
            }
        }
    }
    Ok(())
}

fn validate_imperfection(imp: &ImperfectionSection) -> Result<(), ScenarioError> {
    for (k, v) in [
        ("imperfection.frequency_split_hz", imp.frequency_split_hz),
        (
            "imperfection.electrode_phase_error_deg",
            imp.electrode_phase_error_deg,
        ),
    ] {
        if !v.is_finite() {
            return Err(ScenarioError::field(k, v, "a finite number"));
        }
    }
    Ok(())
}

/// The rest of `[output]`: the scene's sampling and scale, the checkpoints,
/// the path.
fn validate_scene_and_path(o: &OutputSection) -> Result<(), ScenarioError> {
    if o.scene_every_samples == Some(0) {
        return Err(ScenarioError::field(
            "output.scene_every_samples",
            0,
            "an integer >= 1 (samples between /scene messages)",
        ));
    }
    if let Some(m) = o.scene_magnification {
        if !(m.is_finite() && m > 0.0) {
            return Err(ScenarioError::field(
                "output.scene_magnification",
                m,
                "a finite factor > 0",
            ));
        }
    }
    if let Some(c) = o.checkpoint_every_s {
        if !(c.is_finite() && c > 0.0) {
            return Err(ScenarioError::field(
                "output.checkpoint_every_s",
                c,
                "a finite time > 0 (s)",
            ));
        }
    }
    if o.path.trim().is_empty() {
        return Err(ScenarioError::field("output.path", "\"\"", "a file path"));
    }
    Ok(())
}

fn check(field: &str, value: f64, rule: Rule) -> Result<(), ScenarioError> {
    match rule.check(value) {
        None => Ok(()),
        Some(allowed) => Err(ScenarioError::field(field, value, allowed)),
    }
}

fn check_finite(field: &str, value: f64) -> Result<(), ScenarioError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ScenarioError::field(field, value, "a finite number"))
    }
}

/// One line from a TOML/serde error: origin, line, message.
fn toml_error(e: &toml::de::Error, text: &str, origin: &str) -> ScenarioError {
    let line = e
        .span()
        .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
    let msg = e.message().replace('\n', " ");
    let key = e
        .span()
        .map(|s| {
            text[s.start.min(text.len())..s.end.min(text.len())]
                .trim()
                .to_string()
        })
        .filter(|k| !k.is_empty() && k.len() < 80 && !k.contains('\n'));
    let mut out = match line {
        Some(l) => format!("{origin}:{l}: {msg}"),
        None => format!("{origin}: {msg}"),
    };
    if let Some(k) = key {
        if !msg.contains(&k) {
            out.push_str(&format!(" (at `{k}`)"));
        }
    }
    ScenarioError::new(out)
}
