//! What a point's run leaves: its row ([`PointResult`]), its file under the
//! key of its inputs (`points/<key>.json`), and the lookup that lets an
//! interrupted study resume.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Engine, Inputs, Protocol, StudyPoint};

/// FNV-1a, 64 bit: stable across platforms and versions of Rust.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The key of a point: its resolved scenario and this usm version.
pub fn point_key(toml: &str) -> String {
    key_of(toml.to_string())
}

/// The key of a speed-cycle point: its resolved scenario, the key of the
/// point it warm-starts from (none for the first) and this usm version, so
/// a changed earlier point makes every later one new.
pub fn cycle_point_key(toml: &str, protocol: Protocol, predecessor: Option<&str>) -> String {
    key_of(format!(
        "{toml}\n{} after {}",
        protocol.name(),
        predecessor.unwrap_or("the base's start")
    ))
}

fn key_of(mut text: String) -> String {
    text.push_str("\nusm ");
    text.push_str(env!("CARGO_PKG_VERSION"));
    format!("{:016x}", fnv1a64(text.as_bytes()))
}

/// A point's results (the row of the summary). Fields a point's engine
/// does not give are `None`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    pub index: usize,
    pub key: String,
    pub inputs: Inputs,
    /// "ok" or "failed".
    pub status: String,
    pub error: Option<String>,
    pub speed_rpm: Option<f64>,
    pub speed_std_rpm: Option<f64>,
    pub torque_nm: Option<f64>,
    pub torque_std_nm: Option<f64>,
    pub operating_amplitude_m: Option<f64>,
    pub current_amplitude_a: Option<f64>,
    pub input_power_w: Option<f64>,
    pub output_power_w: Option<f64>,
    pub efficiency: Option<f64>,
    pub stable: Option<bool>,
    pub largest_growth_rate_per_s: Option<f64>,
    /// Steady: the fraction of the wavelength in contact (the Floquet
    /// analysis finds the sub-harmonic pairs stable above about 0.4,
    /// docs/instabilities.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact_fraction: Option<f64>,
    /// Transient: start of the window the means are taken over (s).
    pub window_from_s: Option<f64>,
    /// speed_cycle: "down" or "up" (the row's index is its place in the cycle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    /// Cycles: the chain of the row (`Summary::chains`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chain: Option<usize>,
    /// speed_cycle: end of the averaging window (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_to_s: Option<f64>,
    /// speed_cycle: reactive power of the two electrodes (var).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reactive_power_var: Option<f64>,
    /// speed_cycle: the analysis' beating verdict and modulation depth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beating_verdict: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beating_depth: Option<f64>,
    /// speed_cycle: harmonics that grow and are not of the driven family.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub growing_harmonics: Option<usize>,
    /// speed_cycle: the strongest squeal component, if any (source,
    /// frequency, level re its source's main peak).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub squeal_source: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub squeal_hz: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub squeal_db: Option<f64>,
    /// Transient: whether speed, torque and operating amplitude all settled
    /// by the analysis' criterion (`usm analyze`: the per-period means stay
    /// within its band to the end) over the whole point, and how long after
    /// the point's start the last of them did (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settled: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_time_s: Option<f64>,
    /// Electrode A's fundamental admittance `|I1|/|V1|` (S) and its phase
    /// (deg, seed 2.98), with B driven as the scenario says: every steady
    /// point and the transient's cycles (in the summary CSV for the
    /// resonance protocols).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub admittance_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub admittance_phase_deg: Option<f64>,
    /// Steady cycles: Newton from the previous point's state found no state
    /// here, so the point was solved as a single point (cold): the state
    /// left the branch it was on, as a quasi-static sweep jumps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jumped: Option<bool>,
}

/// What `points/<key>.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PointFile {
    pub usm_version: String,
    pub engine: Engine,
    pub wall_s: f64,
    pub result: PointResult,
    pub scenario_toml: String,
    /// Steady cycles: the point's state (the solver's unknowns), which the
    /// next point of the cycle starts its Newton iteration from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steady_unknowns: Option<Vec<f64>>,
}

impl PointFile {
    /// The file of a point that failed or could not run, with why (not
    /// stored: nothing ran).
    pub fn not_run(engine: Engine, p: &StudyPoint, e: String) -> Self {
        Self {
            usm_version: env!("CARGO_PKG_VERSION").into(),
            engine,
            wall_s: 0.0,
            result: PointResult::failed(p, e),
            scenario_toml: p.toml.clone(),
            steady_unknowns: None,
        }
    }
}

impl PointResult {
    pub(super) fn empty(p: &StudyPoint) -> Self {
        Self {
            index: p.index,
            key: p.key.clone(),
            inputs: p.inputs.clone(),
            status: "ok".into(),
            error: None,
            speed_rpm: None,
            speed_std_rpm: None,
            torque_nm: None,
            torque_std_nm: None,
            operating_amplitude_m: None,
            current_amplitude_a: None,
            input_power_w: None,
            output_power_w: None,
            efficiency: None,
            stable: None,
            largest_growth_rate_per_s: None,
            contact_fraction: None,
            window_from_s: None,
            path: p.path.clone(),
            chain: p.chain,
            window_to_s: None,
            reactive_power_var: None,
            beating_verdict: None,
            beating_depth: None,
            growing_harmonics: None,
            squeal_source: None,
            squeal_hz: None,
            squeal_db: None,
            admittance_s: None,
            admittance_phase_deg: None,
            settled: None,
            settle_time_s: None,
            jumped: None,
        }
    }

    /// The row of a point that failed (or could not run) with why.
    pub fn failed(p: &StudyPoint, e: String) -> Self {
        Self {
            status: "failed".into(),
            error: Some(e),
            ..Self::empty(p)
        }
    }
}

/// Where a point's files go.
pub fn point_json(out: &Path, p: &StudyPoint) -> PathBuf {
    out.join("points").join(format!("{}.json", p.key))
}

pub fn point_mcap(out: &Path, p: &StudyPoint) -> PathBuf {
    out.join("points").join(format!("{}.mcap", p.key))
}

/// The stored result of a point, if it exists and is for the same inputs.
pub fn stored(out: &Path, p: &StudyPoint) -> Option<PointFile> {
    let text = std::fs::read_to_string(point_json(out, p)).ok()?;
    let f: PointFile = serde_json::from_str(&text).ok()?;
    (f.scenario_toml == p.toml && f.usm_version == env!("CARGO_PKG_VERSION")).then_some(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv_reference_values() {
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
    }
}
