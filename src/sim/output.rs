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
pub(super) fn open_recorder(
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
pub(super) fn write_log(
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

pub(super) struct Channels {
    stator: ChannelId,
    rotor_modes: ChannelId,
    rotor: ChannelId,
    electrical: ChannelId,
    probes: ChannelId,
    contact: ChannelId,
    energy: ChannelId,
    pub(super) events: ChannelId,
    pub(super) checkpoint: ChannelId,
    /// `foxglove.Log`: the topology events and the run's end, for Foxglove's Log panel.
    pub(super) log: ChannelId,
    /// `foxglove.SceneUpdate`, when `output.scene_every_samples` is set.
    scene: Option<ChannelId>,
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

fn add_channels(rec: &mut Recorder, scene: bool, powers: bool) -> Result<Channels, String> {
    let e = |e: crate::record::RecordError| e.to_string();
    let harmonic_power = if powers {
        let body = object_schema(
            "usm.BodyHarmonicPower",
            &[
                ("normal_elastic_w", "array"),
                ("normal_viscous_w", "array"),
                ("tangential_w", "array"),
                ("damping_w", "array"),
                ("energy_j", "array"),
            ],
        );
        Some(
            rec.add_channel(
                "/harmonic_power",
                "usm.HarmonicPower",
                &json!({"title": "usm.HarmonicPower", "type": "object",
                        "properties": {"stator": body, "rotor": body}}),
            )
            .map_err(e)?,
        )
    } else {
        None
    };
    let schema = |text: &str| -> serde_json::Value {
        serde_json::from_str(text).expect("embedded Foxglove schema is JSON")
    };
    let log = rec
        .add_channel(
            "/log",
            "foxglove.Log",
            &schema(crate::record::FOXGLOVE_LOG_SCHEMA),
        )
        .map_err(e)?;
    let scene = if scene {
        Some(
            rec.add_channel(
                "/scene",
                "foxglove.SceneUpdate",
                &schema(crate::record::FOXGLOVE_SCENE_UPDATE_SCHEMA),
            )
            .map_err(e)?,
        )
    } else {
        None
    };
    let num = "number";
    let arr = "array";
    Ok(Channels {
        stator: rec
            .add_channel(
                "/stator/modes",
                "usm.StatorModes",
                &object_schema(
                    "usm.StatorModes",
                    &[
                        ("q_m", arr),
                        ("v_m_s", arr),
                        ("harmonic_amplitude_m", arr),
                        ("operating_cos_m", num),
                        ("operating_sin_m", num),
                        ("operating_amplitude_m", num),
                    ],
                ),
            )
            .map_err(e)?,
        rotor_modes: rec
            .add_channel(
                "/rotor/modes",
                "usm.RotorModes",
                &object_schema(
                    "usm.RotorModes",
                    &[("q_m", arr), ("v_m_s", arr), ("harmonic_amplitude_m", arr)],
                ),
            )
            .map_err(e)?,
        rotor: rec
            .add_channel(
                "/rotor/state",
                "usm.Rotor",
                &object_schema(
                    "usm.Rotor",
                    &[
                        ("angle_deg", num),
                        ("speed_rpm", num),
                        ("torque_nm", num),
                        ("load_torque_nm", num),
                        ("speed_bound_rpm", num),
                        ("flexible_speed_bound_rpm", num),
                    ],
                ),
            )
            .map_err(e)?,
        electrical: rec
            .add_channel(
                "/electrical",
                "usm.Electrical",
                &object_schema(
                    "usm.Electrical",
                    &[
                        ("voltage_a_v", num),
                        ("voltage_b_v", num),
                        ("current_a_a", num),
                        ("current_b_a", num),
                        ("input_power_w", num),
                        ("output_power_w", num),
                        ("stator_damping_w", num),
                        ("rotor_damping_w", num),
                        ("slip_w", num),
                        ("layer_viscous_w", num),
                        ("frequency_hz", num),
                    ],
                ),
            )
            .map_err(e)?,
        probes: rec
            .add_channel(
                "/probes",
                "usm.Probes",
                &object_schema(
                    "usm.Probes",
                    &[
                        ("positions_m", arr),
                        ("stator_displacement_m", arr),
                        ("stator_velocity_m_s", arr),
                        ("rotor_displacement_m", arr),
                        ("rotor_velocity_m_s", arr),
                    ],
                ),
            )
            .map_err(e)?,
        contact: rec
            .add_channel(
                "/contact",
                "usm.Contact",
                &object_schema(
                    "usm.Contact",
                    &[
                        ("zones", "integer"),
                        ("contact_fraction", num),
                        ("stick_fraction", num),
                        ("normal_force_n", num),
                        ("tangential_force_n", num),
                        ("zone_starts_m", arr),
                        ("zone_ends_m", arr),
                    ],
                ),
            )
            .map_err(e)?,
        energy: rec
            .add_channel(
                "/energy",
                "usm.Energy",
                &object_schema(
                    "usm.Energy",
                    &ENERGY_NAMES
                        .iter()
                        .map(|n| (*n, "number"))
                        .chain([
                            ("stored_j", "number"),
                            ("rig_work_j", "number"),
                            ("supplied_j", "number"),
                            ("balance_residual_j", "number"),
                        ])
                        .collect::<Vec<_>>(),
                ),
            )
            .map_err(e)?,
        events: rec
            .add_channel(
                "/events",
                "usm.Event",
                &object_schema(
                    "usm.Event",
                    &[
                        ("kind", "string"),
                        ("time_s", num),
                        ("located_within_s", num),
                        ("zones_before", "integer"),
                        ("zones_after", "integer"),
                        ("location_m", num),
                        ("location_wavelengths", num),
                    ],
                ),
            )
            .map_err(e)?,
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
            .map_err(e)?,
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
    let SampleTrack {
        scratch,
        tail,
        tail_from_s,
        stored0_j: stored0,
        prev_states,
    } = track;
    let (tail_from_s, stored0) = (*tail_from_s, *stored0);
    let e = |e: crate::record::RecordError| e.to_string();
    let time_ns = (t * 1e9).round() as u64;
    if let Some(channel) = ch.harmonic_power {
        // Full-ring values, as the other topics.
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
        .map_err(e)?;
    }
    let d = system.evaluate(t, y, scratch);
    if let Some(scene) = ch.scene {
        let out = &system.model.scenario.output;
        let every = out.scene_every_samples.unwrap_or(1).max(1) as u64;
        let grid = system.model.scenario.excitation.frequency_hz * out.samples_per_period as f64;
        if ((t * grid).round() as u64) % every == 0 {
            write_scene(rec, scene, system, time_ns, y)?;
        }
    }
    let model = system.model;
    let l = system.layout;
    let frac = model.geometry.ring_fraction;
    let n = model.geometry.n_waves;
    let qs = &y[l.qs()];
    let speed_rpm = -d.rotor_speed_m_s / system.radius_m * 60.0 / (2.0 * std::f64::consts::PI);
    let torque_nm = -d.rigid_force_n * system.torque_per_model_force_m;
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
    .map_err(e)?;
    rec.write_json(
        ch.rotor_modes,
        time_ns,
        &json!({"q_m": &y[l.qr()], "v_m_s": &y[l.vr()],
                "harmonic_amplitude_m": harmonic_amplitudes(&y[l.qr()])}),
    )
    .map_err(e)?;
    let bounds = system.speed_bounds_rpm(t, y);
    let load_torque = match &system.load {
        super::system::Load::Torque(s) => s.value(t),
        super::system::Load::Speed(_) => torque_nm,
    };
    rec.write_json(
        ch.rotor,
        time_ns,
        &json!({
            "angle_deg": (-y[l.c()] / system.radius_m).to_degrees(),
            "speed_rpm": speed_rpm, "torque_nm": torque_nm, "load_torque_nm": load_torque,
            "speed_bound_rpm": bounds.0, "flexible_speed_bound_rpm": bounds.1,
        }),
    )
    .map_err(e)?;
    let p = d.powers;
    let p_out = p[7] / frac;
    rec.write_json(
        ch.electrical,
        time_ns,
        &json!({
            "voltage_a_v": d.voltages.a_v, "voltage_b_v": d.voltages.b_v,
            "current_a_a": d.current_a / frac, "current_b_a": d.current_b / frac,
            "input_power_w": p[0] / frac, "output_power_w": p_out,
            "stator_damping_w": p[1] / frac, "rotor_damping_w": p[2] / frac,
            "slip_w": p[3] / frac, "layer_viscous_w": (p[4] + p[5]) / frac,
            "frequency_hz": d.voltages.frequency_hz,
        }),
    )
    .map_err(e)?;
    // Virtual vibrometer: two laboratory points a quarter wavelength apart (seed Fig. 4.2).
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
            "stator_displacement_m": probe(sb, qs), "stator_velocity_m_s": probe(sb, &y[l.vs()]),
            "rotor_displacement_m": probe(rb, &y[l.qr()]), "rotor_velocity_m_s": probe(rb, &y[l.vr()]),
        }),
    )
    .map_err(e)?;
    let ws = &system.ws;
    let zones = ws.zones.len();
    // Points whose contact/stick state differs from the previous sample.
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
        ch.contact,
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
    .map_err(e)?;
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
    rec.write_json(ch.energy, time_ns, &serde_json::Value::Object(energy))
        .map_err(e)?;
    if t >= tail_from_s {
        tail.push((t, speed_rpm, torque_nm, p[0] / frac, p_out));
    }
    let scale = energy_supplied_scale(acc);
    // Below a picojoule supplied (the first steps) the ratio means nothing.
    let rel = if scale > 1e-12 { residual / scale } else { 0.0 };
    Ok((rel, speed_rpm))
}
