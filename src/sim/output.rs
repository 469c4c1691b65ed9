//! The run's MCAP output: the channels and their schemas, one sample on
//! every topic, the located topology events, the scene, log lines and
//! checkpoints. The run loop ([`super::run`]) decides when; this module
//! decides what is written.

use std::path::Path;

use serde_json::json;

use super::run::{Checkpoint, RunOptions};
use super::system::{energy_balance_residual, energy_supplied_scale, MotorSystem, ENERGY_NAMES};
use super::topology::{classify, ZoneSet};
use crate::integrate::{Integrator, Observer, SignatureChange};
use crate::model::{FourierBasis, Model};
use crate::record::{ChannelId, Recorder, RecorderOptions};

/// What the samples carry from one to the next: the window of the summary's
/// means, the energy balance's reference, the points' last contact states.
pub(super) struct SampleTrack {
    /// The rhs's output for a sample's evaluation.
    pub(super) scratch: Vec<f64>,
    /// `(t, speed rpm, torque N m, input W, output W)` of the samples from `tail_from_s` on.
    pub(super) tail: Vec<(f64, f64, f64, f64, f64)>,
    pub(super) tail_from_s: f64,
    /// Stored energy at the original start (the balance's reference).
    pub(super) stored0_j: f64,
    /// Per-point contact state of the last sample (for `/contact.point_switches`).
    pub(super) prev_states: Vec<u8>,
}

/// Creates `output` (and its folder) with every channel, the run's metadata
/// and the attachments a replay needs: the scenario, the warm start's
/// checkpoint, the resolved parameters.
pub(crate) fn open_recorder(
    model: &Model,
    options: &RunOptions,
    output: &Path,
) -> Result<(Recorder, Channels), String> {
    if let Some(dir) = output.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        }
    }
    let mut rec =
        Recorder::create(output, RecorderOptions::default()).map_err(|e| e.to_string())?;
    let ch = add_channels(
        &mut rec,
        model.scenario.output.scene_every_samples.is_some(),
        model.scenario.output.harmonic_powers,
    )?;
    let mut meta = std::collections::BTreeMap::new();
    meta.insert(
        "usm_version".to_string(),
        env!("CARGO_PKG_VERSION").to_string(),
    );
    meta.insert(
        "scenario".to_string(),
        model.scenario.name.clone().unwrap_or_default(),
    );
    meta.insert("engine".to_string(), options.engine.name().to_string());
    meta.insert("layer_points".to_string(), options.layer_points.to_string());
    if let Some(c) = &options.warm_start {
        meta.insert("warm_start_s".to_string(), format!("{:e}", c.t_s));
    }
    meta.insert(
        "duration_s".to_string(),
        format!("{:e}", options.duration_s),
    );
    meta.insert(
        "samples_per_period".to_string(),
        options.samples_per_period.to_string(),
    );
    rec.add_metadata("usm", meta).map_err(|e| e.to_string())?;
    rec.add_attachment(
        "scenario.toml",
        "application/toml",
        model.scenario.to_toml_string().as_bytes(),
    )
    .map_err(|e| e.to_string())?;
    if let Some(c) = &options.warm_start {
        let json = serde_json::to_string(c).expect("serialises");
        rec.add_attachment("warm_start.json", "application/json", json.as_bytes())
            .map_err(|e| e.to_string())?;
    }
    rec.add_attachment(
        "parameters.json",
        "application/json",
        serde_json::to_string_pretty(&model.parameters)
            .expect("serialises")
            .as_bytes(),
    )
    .map_err(|e| e.to_string())?;
    Ok((rec, ch))
}

/// Buffers the sampled states of one segment (the system is borrowed by the integrator).
pub(super) struct SampleBuffer {
    pub(super) times: Vec<f64>,
    pub(super) states: Vec<f64>,
    /// Located topology changes: `(t_before, t)` and the two states, flat.
    pub(super) change_times: Vec<(f64, f64)>,
    pub(super) change_states: Vec<f64>,
}

impl Observer for SampleBuffer {
    fn on_sample(&mut self, t: f64, y: &[f64]) {
        self.times.push(t);
        self.states.extend_from_slice(y);
    }

    fn on_signature_change(&mut self, c: &SignatureChange<'_>) {
        self.change_times.push((c.t_before, c.t));
        self.change_states.extend_from_slice(c.state_before);
        self.change_states.extend_from_slice(c.state_after);
    }
}

impl SampleBuffer {
    pub(super) fn clear(&mut self) {
        self.times.clear();
        self.states.clear();
        self.change_times.clear();
        self.change_states.clear();
    }
}

/// Classifies the located topology changes of one segment and writes one
/// `/events` message per elementary change; returns how many.
pub(super) fn write_topology_events(
    rec: &mut Recorder,
    channel: ChannelId,
    log: ChannelId,
    system: &mut MotorSystem,
    buffer: &SampleBuffer,
    range: std::ops::Range<usize>,
) -> Result<u64, String> {
    let dim = system.layout.dim();
    let length = system.model.geometry.model_length_m;
    let lambda = system.model.geometry.wavelength_m;
    let mut written = 0;
    for k in range {
        let (t0, t1) = buffer.change_times[k];
        let base = 2 * k * dim;
        let (z0, full0) = system.zones_at(t0, &buffer.change_states[base..base + dim]);
        let (z1, full1) = system.zones_at(t1, &buffer.change_states[base + dim..base + 2 * dim]);
        let events = classify(
            ZoneSet {
                zones: &z0,
                full_contact: full0,
            },
            ZoneSet {
                zones: &z1,
                full_contact: full1,
            },
            length,
        );
        for ev in events {
            rec.write_json(
                channel,
                (t1 * 1e9).round() as u64,
                &json!({
                    "kind": ev.kind.as_str(),
                    "time_s": t1,
                    "located_within_s": t1 - t0,
                    "zones_before": z0.len(),
                    "zones_after": z1.len(),
                    "location_m": ev.location_m,
                    "location_wavelengths": ev.location_m / lambda,
                }),
            )
            .map_err(|e| e.to_string())?;
            let ns = (t1 * 1e9).round() as u64;
            let text = format!(
                "zone {} at {:.3} mm ({:.3} wavelengths): {} -> {} zones",
                ev.kind.as_str(),
                ev.location_m * 1e3,
                ev.location_m / lambda,
                z0.len(),
                z1.len()
            );
            write_log(rec, log, ns, 2, &text)?;
            written += 1;
        }
    }
    Ok(written)
}

/// `/scene`: the unrolled stator surface and rotor face over the model
/// length, displacements magnified (`output.scene_magnification`, default
/// 1000, in the entities' metadata). The rotor face is drawn at
/// `w_r - precompression`, so it overlaps the stator line where the layer is
/// compressed; its vertices are coloured by the nearest layer point's state
/// (grey free, green stick, red slip) from the evaluation just made.
fn write_scene(
    rec: &mut Recorder,
    channel: ChannelId,
    system: &MotorSystem,
    ns: u64,
    y: &[f64],
) -> Result<(), String> {
    let model = system.model;
    let l = system.layout;
    let mag = model.scenario.output.scene_magnification.unwrap_or(1000.0);
    let length = model.geometry.model_length_m;
    let n = 64 * model.geometry.n_waves;
    let c = y[l.c()];
    let delta = length / system.layer.points as f64;
    let states = &system.ws.point_state;
    let mut stator = Vec::with_capacity(n + 1);
    let mut rotor = Vec::with_capacity(n + 1);
    let mut colours = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let x = k as f64 * length / n as f64;
        let ws = model.stator_basis.value(&y[l.qs()], x);
        let wr = model.rotor_basis.value(&y[l.qr()], x) - system.layer.precompression_m;
        stator.push(scene::Point {
            x,
            y: 0.0,
            z: mag * ws,
        });
        rotor.push(scene::Point {
            x,
            y: 0.0,
            z: mag * wr,
        });
        let i = (((x - c) / delta).floor() as i64).rem_euclid(states.len().max(1) as i64) as usize;
        colours.push(match states.get(i) {
            Some(1) => scene::Colour::rgb(0.1, 0.7, 0.2),
            Some(2) => scene::Colour::rgb(0.9, 0.15, 0.1),
            _ => scene::Colour::rgb(0.6, 0.6, 0.6),
        });
    }
    let magnification = format!("{mag}");
    let metadata = [
        scene::KeyValue {
            key: "magnification",
            value: &magnification,
        },
        scene::KeyValue {
            key: "x",
            value: "position along the unrolled ring (m)",
        },
        scene::KeyValue {
            key: "z",
            value: "displacement times magnification (m)",
        },
    ];
    let entity = |id, points, color, colors| scene::Entity {
        arrows: &[],
        cubes: &[],
        cylinders: &[],
        frame_id: "ring",
        frame_locked: false,
        id,
        lifetime: scene::Duration { nsec: 0, sec: 0 },
        lines: [scene::Line {
            color,
            colors,
            indices: &[],
            points,
            pose: scene::Pose::IDENTITY,
            scale_invariant: true,
            thickness: 3.0,
            kind: 0,
        }],
        metadata: &metadata,
        models: &[],
        spheres: &[],
        texts: &[],
        timestamp: scene::Duration {
            nsec: ns % 1_000_000_000,
            sec: ns / 1_000_000_000,
        },
        triangles: &[],
    };
    let update = scene::Update {
        deletions: &[],
        entities: [
            entity(
                "stator surface",
                &stator,
                scene::Colour::rgb(0.2, 0.3, 0.9),
                &[],
            ),
            entity(
                "rotor face",
                &rotor,
                scene::Colour::rgb(0.6, 0.6, 0.6),
                &colours,
            ),
        ],
    };
    rec.write_json(channel, ns, &update)
        .map_err(|e| e.to_string())
}

/// The `foxglove.SceneUpdate` of the ring, serialized without building a
/// JSON tree (thousands of small maps per message otherwise). Fields are in
/// alphabetical order, the order a JSON map writes its keys, so the bytes
/// are those of the map.
mod scene {
    use serde::Serialize;

    #[derive(Serialize)]
    pub struct Point {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }

    #[derive(Serialize, Clone, Copy)]
    pub struct Colour {
        a: f64,
        b: f64,
        g: f64,
        r: f64,
    }

    impl Colour {
        pub fn rgb(r: f64, g: f64, b: f64) -> Self {
            Colour { a: 1.0, b, g, r }
        }
    }

    #[derive(Serialize)]
    pub struct KeyValue<'a> {
        pub key: &'a str,
        pub value: &'a str,
    }

    #[derive(Serialize)]
    pub struct Duration {
        pub nsec: u64,
        pub sec: u64,
    }

    #[derive(Serialize)]
    pub struct Quaternion {
        w: f64,
        x: f64,
        y: f64,
        z: f64,
    }

    #[derive(Serialize)]
    pub struct Vector {
        x: f64,
        y: f64,
        z: f64,
    }

    #[derive(Serialize)]
    pub struct Pose {
        orientation: Quaternion,
        position: Vector,
    }

    impl Pose {
        pub const IDENTITY: Pose = Pose {
            orientation: Quaternion {
                w: 1.0,
                x: 0.0,
                y: 0.0,
                z: 0.0,
            },
            position: Vector {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            },
        };
    }

    #[derive(Serialize)]
    pub struct Line<'a> {
        pub color: Colour,
        pub colors: &'a [Colour],
        pub indices: &'a [u32],
        pub points: &'a [Point],
        pub pose: Pose,
        pub scale_invariant: bool,
        pub thickness: f64,
        #[serde(rename = "type")]
        pub kind: u8,
    }

    #[derive(Serialize)]
    pub struct Entity<'a> {
        pub arrows: &'a [u8],
        pub cubes: &'a [u8],
        pub cylinders: &'a [u8],
        pub frame_id: &'a str,
        pub frame_locked: bool,
        pub id: &'a str,
        pub lifetime: Duration,
        pub lines: [Line<'a>; 1],
        pub metadata: &'a [KeyValue<'a>],
        pub models: &'a [u8],
        pub spheres: &'a [u8],
        pub texts: &'a [u8],
        pub timestamp: Duration,
        pub triangles: &'a [u8],
    }

    #[derive(Serialize)]
    pub struct Update<'a> {
        pub deletions: &'a [u8],
        pub entities: [Entity<'a>; 2],
    }
}

/// One `foxglove.Log` message (level 2 INFO, 3 WARNING, 4 ERROR).
pub(crate) fn write_log(
    rec: &mut Recorder,
    log: ChannelId,
    ns: u64,
    level: u8,
    text: &str,
) -> Result<(), String> {
    rec.write_json(
        log,
        ns,
        &json!({
            "timestamp": crate::record::foxglove_time(ns),
            "level": level,
            "message": text,
            "name": "usm",
            "file": "",
            "line": 0,
        }),
    )
    .map_err(|e| e.to_string())
}

pub(crate) struct Channels {
    stator: ChannelId,
    rotor_modes: ChannelId,
    rotor: ChannelId,
    electrical: ChannelId,
    probes: ChannelId,
    pub(crate) contact: ChannelId,
    pub(crate) energy: ChannelId,
    pub(super) events: ChannelId,
    pub(crate) checkpoint: ChannelId,
    /// `foxglove.Log`: the topology events and the run's end, for Foxglove's Log panel.
    pub(crate) log: ChannelId,
    /// `foxglove.SceneUpdate`, when `output.scene_every_samples` is set.
    pub(crate) scene: Option<ChannelId>,
    /// `usm.HarmonicPower`, when `output.harmonic_powers` is set.
    harmonic_power: Option<ChannelId>,
}

fn object_schema(title: &str, props: &[(&str, &str)]) -> serde_json::Value {
    let mut p = serde_json::Map::new();
    for (name, kind) in props {
        let v = match *kind {
            "array" => json!({"type": "array", "items": {"type": "number"}}),
            "string" => json!({"type": "string"}),
            "integer" => json!({"type": "integer"}),
            _ => json!({"type": "number"}),
        };
        p.insert(name.to_string(), v);
    }
    json!({"title": title, "type": "object", "properties": p})
}

const NUM: &str = "number";
const ARR: &str = "array";
const INT: &str = "integer";

/// The fields of each `usm` topic's JSON schema, with their JSON types.
const STATOR_MODES_FIELDS: &[(&str, &str)] = &[
    ("q_m", ARR),
    ("v_m_s", ARR),
    ("harmonic_amplitude_m", ARR),
    ("operating_cos_m", NUM),
    ("operating_sin_m", NUM),
    ("operating_amplitude_m", NUM),
];
const ROTOR_MODES_FIELDS: &[(&str, &str)] =
    &[("q_m", ARR), ("v_m_s", ARR), ("harmonic_amplitude_m", ARR)];
const ROTOR_FIELDS: &[(&str, &str)] = &[
    ("angle_deg", NUM),
    ("speed_rpm", NUM),
    ("torque_nm", NUM),
    ("load_torque_nm", NUM),
    ("speed_bound_rpm", NUM),
    ("flexible_speed_bound_rpm", NUM),
];
const ELECTRICAL_FIELDS: &[(&str, &str)] = &[
    ("voltage_a_v", NUM),
    ("voltage_b_v", NUM),
    ("current_a_a", NUM),
    ("current_b_a", NUM),
    ("input_power_w", NUM),
    ("output_power_w", NUM),
    ("stator_damping_w", NUM),
    ("rotor_damping_w", NUM),
    ("slip_w", NUM),
    ("layer_viscous_w", NUM),
    ("frequency_hz", NUM),
];
const PROBES_FIELDS: &[(&str, &str)] = &[
    ("positions_m", ARR),
    ("stator_displacement_m", ARR),
    ("stator_velocity_m_s", ARR),
    ("rotor_displacement_m", ARR),
    ("rotor_velocity_m_s", ARR),
];
const CONTACT_FIELDS: &[(&str, &str)] = &[
    ("zones", INT),
    ("contact_fraction", NUM),
    ("stick_fraction", NUM),
    ("normal_force_n", NUM),
    ("tangential_force_n", NUM),
    ("zone_starts_m", ARR),
    ("zone_ends_m", ARR),
    ("point_switches", INT),
];
const EVENT_FIELDS: &[(&str, &str)] = &[
    ("kind", "string"),
    ("time_s", NUM),
    ("located_within_s", NUM),
    ("zones_before", INT),
    ("zones_after", INT),
    ("location_m", NUM),
    ("location_wavelengths", NUM),
];
const BODY_HARMONIC_POWER_FIELDS: &[(&str, &str)] = &[
    ("normal_elastic_w", ARR),
    ("normal_viscous_w", ARR),
    ("tangential_w", ARR),
    ("damping_w", ARR),
    ("energy_j", ARR),
];

/// Every `usm` topic of a run and its fields (the reference docs are tested against it).
pub fn topic_fields() -> Vec<(&'static str, Vec<&'static str>)> {
    let names = |f: &[(&'static str, &str)]| f.iter().map(|(n, _)| *n).collect::<Vec<_>>();
    let energy = ENERGY_NAMES
        .iter()
        .copied()
        .chain(["stored_j", "rig_work_j", "supplied_j", "balance_residual_j"])
        .collect();
    vec![
        ("/stator/modes", names(STATOR_MODES_FIELDS)),
        ("/rotor/modes", names(ROTOR_MODES_FIELDS)),
        ("/rotor/state", names(ROTOR_FIELDS)),
        ("/electrical", names(ELECTRICAL_FIELDS)),
        ("/probes", names(PROBES_FIELDS)),
        ("/contact", names(CONTACT_FIELDS)),
        ("/energy", energy),
        ("/events", names(EVENT_FIELDS)),
        ("/envelope", names(crate::envelope::record::ENVELOPE_FIELDS)),
    ]
}

/// A channel whose schema is `schema_name` with `fields`.
pub(crate) fn usm_channel(
    rec: &mut Recorder,
    topic: &str,
    schema_name: &str,
    fields: &[(&str, &str)],
) -> Result<ChannelId, String> {
    rec.add_channel(topic, schema_name, &object_schema(schema_name, fields))
        .map_err(record_error)
}

/// A channel with one of the embedded Foxglove schemas.
fn foxglove_channel(
    rec: &mut Recorder,
    topic: &str,
    schema_name: &str,
    schema_text: &str,
) -> Result<ChannelId, String> {
    let schema: serde_json::Value =
        serde_json::from_str(schema_text).expect("embedded Foxglove schema is JSON");
    rec.add_channel(topic, schema_name, &schema)
        .map_err(record_error)
}

/// Every channel of a run, added in a fixed order (their ids are part of
/// the file's bytes).
fn add_channels(rec: &mut Recorder, scene: bool, powers: bool) -> Result<Channels, String> {
    let harmonic_power = if powers {
        let body = object_schema("usm.BodyHarmonicPower", BODY_HARMONIC_POWER_FIELDS);
        Some(
            rec.add_channel(
                "/harmonic_power",
                "usm.HarmonicPower",
                &json!({"title": "usm.HarmonicPower", "type": "object",
                        "properties": {"stator": body, "rotor": body}}),
            )
            .map_err(record_error)?,
        )
    } else {
        None
    };
    let log = foxglove_channel(
        rec,
        "/log",
        "foxglove.Log",
        crate::record::FOXGLOVE_LOG_SCHEMA,
    )?;
    let scene = if scene {
        Some(foxglove_channel(
            rec,
            "/scene",
            "foxglove.SceneUpdate",
            crate::record::FOXGLOVE_SCENE_UPDATE_SCHEMA,
        )?)
    } else {
        None
    };
    let energy_fields: Vec<(&str, &str)> = ENERGY_NAMES
        .iter()
        .map(|n| (*n, NUM))
        .chain([
            ("stored_j", NUM),
            ("rig_work_j", NUM),
            ("supplied_j", NUM),
            ("balance_residual_j", NUM),
        ])
        .collect();
    Ok(Channels {
        stator: usm_channel(rec, "/stator/modes", "usm.StatorModes", STATOR_MODES_FIELDS)?,
        rotor_modes: usm_channel(rec, "/rotor/modes", "usm.RotorModes", ROTOR_MODES_FIELDS)?,
        rotor: usm_channel(rec, "/rotor/state", "usm.Rotor", ROTOR_FIELDS)?,
        electrical: usm_channel(rec, "/electrical", "usm.Electrical", ELECTRICAL_FIELDS)?,
        probes: usm_channel(rec, "/probes", "usm.Probes", PROBES_FIELDS)?,
        contact: usm_channel(rec, "/contact", "usm.Contact", CONTACT_FIELDS)?,
        energy: usm_channel(rec, "/energy", "usm.Energy", &energy_fields)?,
        events: usm_channel(rec, "/events", "usm.Event", EVENT_FIELDS)?,
        log,
        scene,
        harmonic_power,
        checkpoint: rec
            .add_channel(
                "/checkpoint",
                "usm.Checkpoint",
                &json!({
                    "title": "usm.Checkpoint",
                    "type": "object",
                    "description": "complete state for a warm start (usm run --from)",
                    "properties": {
                        "t_s": {"type": "number"},
                        "layer_points": {"type": "integer"},
                        "integrator": {"type": "object"},
                        "point_rates_m_s": {"type": "array", "items": {"type": "number"}},
                        "point_states": {"type": "array", "items": {"type": "integer"}},
                        "stored0_j": {"type": "number"},
                        "drive_phase_rad": {"type": "number"},
                        "scenario_toml": {"type": "string"}
                    }
                }),
            )
            .map_err(record_error)?,
    })
}

/// `[|q_0|, sqrt(cos_1^2 + sin_1^2), ...]`: the amplitude of every harmonic
/// (index = wavelengths over the model; 0 the axial mode).
fn harmonic_amplitudes(q: &[f64]) -> Vec<f64> {
    let mut a = vec![q[0].abs()];
    a.extend(q[1..].chunks_exact(2).map(|p| p[0].hypot(p[1])));
    a
}

/// Writes `/checkpoint` at `t`, the end of a segment.
#[allow(clippy::too_many_arguments)]
pub(super) fn write_checkpoint(
    rec: &mut Recorder,
    channel: ChannelId,
    integrator: &Integrator,
    system: &MotorSystem,
    t: f64,
    layer_points: usize,
    point_states: &[u8],
    stored0: f64,
    scenario_toml: &str,
) -> Result<(), String> {
    let Some(resume) = integrator.resume_point() else {
        return Ok(());
    };
    let c = Checkpoint {
        t_s: t,
        layer_points,
        integrator: resume,
        point_rates_m_s: system.warm_start_rates().to_vec(),
        point_states: point_states.to_vec(),
        stored0_j: stored0,
        drive_phase_rad: system.excitation.at(t).phase_rad,
        scenario_toml: scenario_toml.to_string(),
    };
    let value = serde_json::to_value(&c).map_err(|e| e.to_string())?;
    rec.write_json(channel, (t * 1e9).round() as u64, &value)
        .map_err(|e| e.to_string())
}

/// Writes one sample on every topic; returns the relative energy-balance
/// residual and the rotor speed in rpm.
pub(super) fn write_sample(
    rec: &mut Recorder,
    ch: &Channels,
    system: &mut MotorSystem,
    t: f64,
    y: &[f64],
    track: &mut SampleTrack,
) -> Result<(f64, f64), String> {
    let time_ns = (t * 1e9).round() as u64;
    if let Some(channel) = ch.harmonic_power {
        write_harmonic_power(rec, channel, system, t, y, time_ns)?;
    }
    let d = system.evaluate(t, y, &mut track.scratch);
    write_scene_if_due(rec, ch, system, t, y)?;
    let frac = system.model.geometry.ring_fraction;
    let speed_rpm = -d.rotor_speed_m_s / system.radius_m * 60.0 / (2.0 * std::f64::consts::PI);
    let torque_nm = -d.rigid_force_n * system.torque_per_model_force_m;
    write_modes(rec, ch, system, y, time_ns)?;
    write_rotor(rec, ch, system, t, y, time_ns, (speed_rpm, torque_nm))?;
    let p = d.powers;
    let p_out = p[7] / frac;
    write_electrical(rec, ch, &d, frac, time_ns)?;
    write_probes(rec, ch, system, y, time_ns)?;
    write_contact(rec, ch.contact, system, &mut track.prev_states, time_ns)?;
    let (residual, scale) = write_energy(rec, ch.energy, system, t, y, track.stored0_j, time_ns)?;
    if t >= track.tail_from_s {
        track
            .tail
            .push((t, speed_rpm, torque_nm, p[0] / frac, p_out));
    }
    // Below a picojoule supplied (the first steps) the ratio means nothing.
    let rel = if scale > 1e-12 { residual / scale } else { 0.0 };
    Ok((rel, speed_rpm))
}

/// `/scene` at every `output.scene_every_samples`-th sample, when set.
pub(crate) fn write_scene_if_due(
    rec: &mut Recorder,
    ch: &Channels,
    system: &MotorSystem,
    t: f64,
    y: &[f64],
) -> Result<(), String> {
    if let Some(scene) = ch.scene {
        let out = &system.model.scenario.output;
        let every = out.scene_every_samples.unwrap_or(1).max(1) as u64;
        let grid = system.model.scenario.excitation.frequency_hz * out.samples_per_period as f64;
        if ((t * grid).round() as u64) % every == 0 {
            write_scene(rec, scene, system, (t * 1e9).round() as u64, y)?;
        }
    }
    Ok(())
}

pub(crate) fn record_error(e: crate::record::RecordError) -> String {
    e.to_string()
}

/// `/harmonic_power`: the ledger of every harmonic, full-ring values as the other topics.
fn write_harmonic_power(
    rec: &mut Recorder,
    channel: ChannelId,
    system: &mut MotorSystem,
    t: f64,
    y: &[f64],
    time_ns: u64,
) -> Result<(), String> {
    let p = system.harmonic_powers(t, y);
    let frac = system.model.geometry.ring_fraction;
    let ring = |v: &[f64]| v.iter().map(|x| x / frac).collect::<Vec<_>>();
    let body = |b: &super::system::BodyHarmonicPowers| {
        json!({
            "normal_elastic_w": ring(&b.normal_elastic_w),
            "normal_viscous_w": ring(&b.normal_viscous_w),
            "tangential_w": ring(&b.tangential_w),
            "damping_w": ring(&b.damping_w),
            "energy_j": ring(&b.energy_j),
        })
    };
    rec.write_json(
        channel,
        time_ns,
        &json!({"stator": body(&p.stator), "rotor": body(&p.rotor)}),
    )
    .map_err(record_error)
}

/// `/stator/modes` and `/rotor/modes`: the modal coordinates and amplitudes.
pub(crate) fn write_modes(
    rec: &mut Recorder,
    ch: &Channels,
    system: &MotorSystem,
    y: &[f64],
    time_ns: u64,
) -> Result<(), String> {
    let l = system.layout;
    let n = system.model.geometry.n_waves;
    let qs = &y[l.qs()];
    rec.write_json(
        ch.stator,
        time_ns,
        &json!({
            "q_m": qs, "v_m_s": &y[l.vs()],
            "harmonic_amplitude_m": harmonic_amplitudes(qs),
            "operating_cos_m": qs[FourierBasis::cos_index(n)],
            "operating_sin_m": qs[FourierBasis::sin_index(n)],
            "operating_amplitude_m": system.operating_amplitude(y),
        }),
    )
    .map_err(record_error)?;
    rec.write_json(
        ch.rotor_modes,
        time_ns,
        &json!({"q_m": &y[l.qr()], "v_m_s": &y[l.vr()],
                "harmonic_amplitude_m": harmonic_amplitudes(&y[l.qr()])}),
    )
    .map_err(record_error)
}

/// `/rotor/state`: angle, speed, torques and the speed bounds.
pub(crate) fn write_rotor(
    rec: &mut Recorder,
    ch: &Channels,
    system: &MotorSystem,
    t: f64,
    y: &[f64],
    time_ns: u64,
    (speed_rpm, torque_nm): (f64, f64),
) -> Result<(), String> {
    let bounds = system.speed_bounds_rpm(t, y);
    let load_torque = match &system.load {
        super::system::Load::Torque(s) => s.value(t),
        super::system::Load::Speed(_) => torque_nm,
    };
    rec.write_json(
        ch.rotor,
        time_ns,
        &json!({
            "angle_deg": (-y[system.layout.c()] / system.radius_m).to_degrees(),
            "speed_rpm": speed_rpm, "torque_nm": torque_nm, "load_torque_nm": load_torque,
            "speed_bound_rpm": bounds.0, "flexible_speed_bound_rpm": bounds.1,
        }),
    )
    .map_err(record_error)
}

/// `/electrical`: voltages, currents and the powers (full ring).
pub(crate) fn write_electrical(
    rec: &mut Recorder,
    ch: &Channels,
    d: &super::system::Diagnostics,
    frac: f64,
    time_ns: u64,
) -> Result<(), String> {
    let p = d.powers;
    rec.write_json(
        ch.electrical,
        time_ns,
        &json!({
            "voltage_a_v": d.voltages.a_v, "voltage_b_v": d.voltages.b_v,
            "current_a_a": d.current_a / frac, "current_b_a": d.current_b / frac,
            "input_power_w": p[0] / frac, "output_power_w": p[7] / frac,
            "stator_damping_w": p[1] / frac, "rotor_damping_w": p[2] / frac,
            "slip_w": p[3] / frac, "layer_viscous_w": (p[4] + p[5]) / frac,
            "frequency_hz": d.voltages.frequency_hz,
        }),
    )
    .map_err(record_error)
}

/// `/probes`: a virtual vibrometer, two laboratory points a quarter
/// wavelength apart (seed Fig. 4.2).
pub(crate) fn write_probes(
    rec: &mut Recorder,
    ch: &Channels,
    system: &MotorSystem,
    y: &[f64],
    time_ns: u64,
) -> Result<(), String> {
    let model = system.model;
    let l = system.layout;
    let lambda = model.geometry.wavelength_m;
    let positions = [0.0, 0.25 * lambda];
    let sb = &model.stator_basis;
    let rb = &model.rotor_basis;
    let probe = |b: &FourierBasis, q: &[f64]| positions.map(|x| b.value(q, x));
    rec.write_json(
        ch.probes,
        time_ns,
        &json!({
            "positions_m": positions,
            "stator_displacement_m": probe(sb, &y[l.qs()]), "stator_velocity_m_s": probe(sb, &y[l.vs()]),
            "rotor_displacement_m": probe(rb, &y[l.qr()]), "rotor_velocity_m_s": probe(rb, &y[l.vr()]),
        }),
    )
    .map_err(record_error)
}

/// `/contact`: the zones, the contact and stick fractions, the resultants,
/// and how many points changed state since the previous sample.
fn write_contact(
    rec: &mut Recorder,
    channel: ChannelId,
    system: &MotorSystem,
    prev_states: &mut Vec<u8>,
    time_ns: u64,
) -> Result<(), String> {
    let model = system.model;
    let frac = model.geometry.ring_fraction;
    let ws = &system.ws;
    let zones = ws.zones.len();
    let switches = if prev_states.len() == ws.point_state.len() {
        prev_states
            .iter()
            .zip(&ws.point_state)
            .filter(|(a, b)| a != b)
            .count()
    } else {
        0
    };
    prev_states.clear();
    prev_states.extend_from_slice(&ws.point_state);
    let contact_len: f64 = ws.zones.iter().map(|z| z.end_m - z.start_m).sum();
    rec.write_json(
        channel,
        time_ns,
        &json!({
            "zones": zones,
            "contact_fraction": contact_len / model.geometry.model_length_m,
            "stick_fraction": if ws.contact_points > 0 { ws.stick_points as f64 / ws.contact_points as f64 } else { 0.0 },
            "normal_force_n": ws.normal_resultant_n / frac,
            "tangential_force_n": ws.tangential_resultant_n / frac,
            "zone_starts_m": ws.zones.iter().map(|z| z.start_m).collect::<Vec<_>>(),
            "zone_ends_m": ws.zones.iter().map(|z| z.end_m).collect::<Vec<_>>(),
            "point_switches": switches,
        }),
    )
    .map_err(record_error)
}

/// `/energy`: the accumulators, the stored energy since the start, the
/// rig's work, the energy supplied and the balance's residual. Returns the
/// residual and the energy supplied (model strip).
fn write_energy(
    rec: &mut Recorder,
    channel: ChannelId,
    system: &mut MotorSystem,
    t: f64,
    y: &[f64],
    stored0: f64,
    time_ns: u64,
) -> Result<(f64, f64), String> {
    let frac = system.model.geometry.ring_fraction;
    let (acc_buf, stored_now) = system.energy_account(t, y);
    let acc = &acc_buf[..];
    let stored = stored_now - stored0;
    let residual = energy_balance_residual(acc, stored);
    let mut energy = serde_json::Map::new();
    for (name, v) in ENERGY_NAMES.iter().zip(acc) {
        energy.insert(name.to_string(), json!(v / frac));
    }
    energy.insert("stored_j".into(), json!(stored / frac));
    energy.insert(
        "rig_work_j".into(),
        json!(super::system::rig_work(acc) / frac),
    );
    energy.insert(
        "supplied_j".into(),
        json!(energy_supplied_scale(acc) / frac),
    );
    energy.insert("balance_residual_j".into(), json!(residual / frac));
    rec.write_json(channel, time_ns, &serde_json::Value::Object(energy))
        .map_err(record_error)?;
    Ok((residual, energy_supplied_scale(acc)))
}
