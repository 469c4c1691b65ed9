//! Reading the recorded run: the numeric columns of the analysis window,
//! the run's status and the operating harmonic of its scenario.

use std::ops::ControlFlow;
use std::path::Path;

use serde::Deserialize;

use super::AnalysisOptions;
use crate::record::{for_each_message, McapSummary, RecordError};

#[derive(Deserialize)]
struct ModesMsg {
    q_m: Vec<f64>,
}

#[derive(Deserialize, Default, Clone, Debug)]
pub(super) struct BodyPowersMsg {
    pub normal_elastic_w: Vec<f64>,
    pub normal_viscous_w: Vec<f64>,
    pub tangential_w: Vec<f64>,
    pub damping_w: Vec<f64>,
    pub energy_j: Vec<f64>,
}

#[derive(Deserialize, Debug)]
pub(super) struct HarmonicPowerMsg {
    pub stator: BodyPowersMsg,
    pub rotor: BodyPowersMsg,
}

#[derive(Deserialize)]
struct RotorMsg {
    speed_rpm: f64,
    torque_nm: f64,
}

#[derive(Deserialize)]
struct ElectricalMsg {
    voltage_a_v: f64,
    voltage_b_v: f64,
    current_a_a: f64,
    current_b_a: f64,
    output_power_w: f64,
    frequency_hz: f64,
}

#[derive(Deserialize)]
struct ProbesMsg {
    stator_displacement_m: Vec<f64>,
}

/// The numeric columns of the window, one row per sample time.
#[derive(Debug, Default)]
pub(super) struct Columns {
    pub stator_t: Vec<f64>,
    pub stator: Vec<Vec<f64>>,
    pub rotor: Vec<Vec<f64>>,
    pub rotor_t: Vec<f64>,
    pub speed: Vec<f64>,
    pub torque: Vec<f64>,
    pub elec_t: Vec<f64>,
    pub va: Vec<f64>,
    pub vb: Vec<f64>,
    pub ia: Vec<f64>,
    pub ib: Vec<f64>,
    pub p_out: Vec<f64>,
    pub freq: Vec<f64>,
    pub probe_t: Vec<f64>,
    pub probe: Vec<f64>,
    pub rotor_modes_t: Vec<f64>,
    pub power_t: Vec<f64>,
    pub powers: Vec<HarmonicPowerMsg>,
}

/// The recorded run over the analysis window.
pub(super) struct Recording {
    /// The run's status from the file's summary (`truncated` without one).
    pub status: String,
    /// Set when the file ends early: what was read, and where it ended.
    pub truncated: Option<String>,
    pub operating_harmonic: usize,
    pub columns: Columns,
}

/// Reads the window of `o` from `path`; the stator modes, the rotor state
/// and the electrical signals must all be there.
pub(super) fn read_recording(path: &Path, o: &AnalysisOptions) -> Result<Recording, String> {
    let summary = McapSummary::read(path);
    let status = match &summary {
        Ok(s) => s
            .run_status()
            .map(|r| r.as_str().to_string())
            .unwrap_or_else(|| "unknown".into()),
        Err(RecordError::Io { .. }) => {
            return Err(summary.err().map(|e| e.to_string()).unwrap_or_default())
        }
        Err(_) => "truncated".into(),
    };
    let n_op = operating_harmonic(path)?;
    let from_ns = o.from_s.map_or(0, |t| (t.max(0.0) * 1e9).round() as u64);
    let to_ns = o
        .to_s
        .map_or(u64::MAX, |t| (t.max(0.0) * 1e9).round() as u64);
    let (c, mut truncated) = read_columns(path, from_ns, to_ns)?;
    // A file the writer never finished (killed between chunks) ends cleanly
    // but has no summary section.
    if truncated.is_none() {
        if let Ok(s) = &summary {
            if matches!(s.source, crate::record::SummarySource::Scan { .. }) {
                truncated = Some(format!(
                    "the writer did not finish the file (killed?); analysed the {} samples up to t = {:.6} ms",
                    c.stator_t.len(),
                    c.stator_t.last().copied().unwrap_or(0.0) * 1e3
                ));
            }
        }
    }
    for (topic, t) in [
        ("/stator/modes", &c.stator_t),
        ("/rotor/state", &c.rotor_t),
        ("/electrical", &c.elec_t),
    ] {
        if t.is_empty() {
            return Err(format!(
                "{}: no {topic} messages in the window: usm analyze needs /stator/modes, /rotor/state and /electrical",
                path.display()
            ));
        }
    }
    Ok(Recording {
        status,
        truncated,
        operating_harmonic: n_op,
        columns: c,
    })
}

fn decode_error(path: &Path, topic: &str, t: u64, e: serde_json::Error) -> String {
    format!(
        "{}: message on {topic} at t = {:.9} s does not have the fields usm analyze needs: {e}",
        path.display(),
        t as f64 * 1e-9
    )
}

/// Reads the window of `path` into columns; a file that ends early keeps
/// what it holds and says where it ended.
fn read_columns(
    path: &Path,
    from_ns: u64,
    to_ns: u64,
) -> Result<(Columns, Option<String>), String> {
    let mut c = Columns::default();
    let mut failure: Option<String> = None;
    let mut last_ns = 0u64;
    let result = for_each_message(path, None, |m| {
        if m.time_ns < from_ns || m.time_ns > to_ns {
            return ControlFlow::Continue(());
        }
        last_ns = last_ns.max(m.time_ns);
        let t = m.time_ns as f64 * 1e-9;
        let r: Result<(), serde_json::Error> = match m.topic {
            "/stator/modes" => m.json::<ModesMsg>().map(|v| {
                c.stator_t.push(t);
                c.stator.push(v.q_m);
            }),
            "/rotor/modes" => m.json::<ModesMsg>().map(|v| {
                c.rotor_modes_t.push(t);
                c.rotor.push(v.q_m);
            }),
            "/rotor/state" => m.json::<RotorMsg>().map(|v| {
                c.rotor_t.push(t);
                c.speed.push(v.speed_rpm);
                c.torque.push(v.torque_nm);
            }),
            "/electrical" => m.json::<ElectricalMsg>().map(|v| {
                c.elec_t.push(t);
                c.va.push(v.voltage_a_v);
                c.vb.push(v.voltage_b_v);
                c.ia.push(v.current_a_a);
                c.ib.push(v.current_b_a);
                c.p_out.push(v.output_power_w);
                c.freq.push(v.frequency_hz);
            }),
            "/harmonic_power" => m.json::<HarmonicPowerMsg>().map(|v| {
                c.power_t.push(t);
                c.powers.push(v);
            }),
            "/probes" => m.json::<ProbesMsg>().map(|v| {
                c.probe_t.push(t);
                c.probe
                    .push(v.stator_displacement_m.first().copied().unwrap_or(0.0));
            }),
            _ => Ok(()),
        };
        match r {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                failure = Some(decode_error(path, m.topic, m.time_ns, e));
                ControlFlow::Break(())
            }
        }
    });
    if let Some(f) = failure {
        return Err(f);
    }
    let truncated = match result {
        Ok(_) => None,
        Err(e @ RecordError::Io { .. }) | Err(e @ RecordError::Mcap { .. })
            if !c.stator_t.is_empty() =>
        {
            Some(format!(
                "the file ends early ({e}); analysed the {} complete samples up to t = {:.6} ms",
                c.stator_t.len(),
                last_ns as f64 * 1e-6
            ))
        }
        Err(e) => return Err(e.to_string()),
    };
    Ok((c, truncated))
}

/// Operating harmonic from the file's scenario attachment.
fn operating_harmonic(path: &Path) -> Result<usize, String> {
    let bytes = crate::record::read_attachment(path, "scenario.toml").map_err(|e| {
        format!(
            "{e}: usm analyze needs the run's scenario.toml attachment (the operating harmonic)"
        )
    })?;
    let text = String::from_utf8_lossy(&bytes);
    let sc = crate::scenario::Scenario::from_toml_str(&text, "scenario.toml attachment")
        .map_err(|e| e.to_string())?;
    Ok(sc.model.n_waves as usize)
}
