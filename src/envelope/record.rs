//! `usm run --engine envelope`: the envelope engine's run written as the
//! material-point engine's MCAP file.
//!
//! Every lab-frame topic (`/stator/modes`, `/rotor/modes`, `/rotor/state`,
//! `/electrical`, `/probes`, `/contact`, `/energy`, `/log`) is written on the
//! same sample grid from the fields [`super::lab`] reconstructs, so
//! `usm analyze`, `usm plot` and the Foxglove layout read it unchanged.
//! `/envelope` adds the slow state at every step end.

use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::Instant;

use serde_json::json;

use super::lab::{lab_fields, wave_shift_m, weight, LabFields, Pattern};
use super::{averaging_warning, Engine, EnvelopeOptions, SampleBuffer, StepEnd, AVERAGING_WARNING};
use crate::model::{FourierBasis, Model};
use crate::record::{ChannelId, Recorder, RunStatus};
use crate::sim::output::{
    open_recorder, record_error, usm_channel, write_electrical, write_log, write_modes,
    write_probes, write_rotor, write_scene_if_due, Channels,
};
use crate::sim::run::{
    balance_metadata, progress_bar, RunOptions, RunSummary, StepLimiters, INTERRUPTED,
};
use crate::sim::system::{
    drive_from_scenario, energy_balance_residual, energy_supplied_scale, quadratic_form, rig_work,
    Diagnostics, Load, MotorSystem, ENERGY_NAMES,
};

const NUM: &str = "number";
const ARR: &str = "array";
const INT: &str = "integer";

/// `/envelope`: the slow state and the averaging's own error estimate at
/// every step end.
pub const ENVELOPE_FIELDS: &[(&str, &str)] = &[
    ("frequency_hz", NUM),
    ("operating_cos_m", NUM),
    ("operating_sin_m", NUM),
    ("operating_amplitude_m", NUM),
    ("operating_phase_deg", NUM),
    ("slow_rate_1_s", NUM),
    ("averaging_error", NUM),
    ("speed_rpm", NUM),
    ("torque_nm", NUM),
    ("stator_harmonic_amplitude_m", ARR),
    ("rotor_harmonic_amplitude_m", ARR),
    ("quasi_static_residual", NUM),
    ("contact_solves", INT),
];

/// The lab-frame start of a material-point checkpoint: its fields and
/// rotor, at its time and drive phase (the drive goes on with that phase).
fn lab_start_of(
    system: &mut MotorSystem,
    c: &crate::sim::run::Checkpoint,
) -> Result<super::LabStart, String> {
    let l = system.layout;
    let y = &c.integrator.y;
    if y.len() != l.dim() {
        return Err(format!(
            "the checkpoint holds {} state variables, this model has {}",
            y.len(),
            l.dim()
        ));
    }
    let phase_here = system.excitation.at(c.t_s).phase_rad;
    system.excitation.start_phase_rad += c.drive_phase_rad - phase_here;
    Ok(super::LabStart {
        t_s: c.t_s,
        phase_rad: c.drive_phase_rad,
        stator_q_m: y[l.qs()].to_vec(),
        rotor_q_m: y[l.qr()].to_vec(),
        rotor_position_m: y[l.c()],
        rotor_speed_m_s: y[l.cd()],
    })
}

/// What the samples carry from one to the next.
struct Tally {
    /// The works of [`ENERGY_NAMES`] (model strip), by the trapezoidal rule
    /// over the samples.
    works_j: [f64; ENERGY_NAMES.len()],
    last_powers: Option<(f64, [f64; ENERGY_NAMES.len()])>,
    stored0_j: f64,
    /// `(t, speed rpm, torque N m, input W, output W)` from `tail_from_s` on.
    tail: Vec<(f64, f64, f64, f64, f64)>,
    tail_from_s: f64,
    samples: u64,
    last_balance: f64,
    worst_balance: f64,
    balance_exceeded_at: Option<f64>,
    worst_averaging: f64,
    averaging_warned: bool,
    last_sample_s: f64,
}

/// The run: its file, the helpers of the material-point model it shares,
/// the engine and the last step end.
struct EnvelopeRecorder<'m> {
    model: &'m Model,
    rec: Recorder,
    ch: Channels,
    envelope: ChannelId,
    system: MotorSystem<'m>,
    y_lab: Vec<f64>,
    /// `y_lab` with the pattern's travel as the velocities (the averaged energy).
    y_avg: Vec<f64>,
    operating: [usize; 2],
    tally: Tally,
}

/// Runs `model`'s scenario with the envelope engine into `output`. The
/// MCAP file is always finished (completed, failed with the reason, or
/// interrupted).
pub fn run(model: &Model, options: &RunOptions, output: &Path) -> Result<RunSummary, String> {
    let wall = Instant::now();
    let (mut rec, ch) = open_recorder(model, options, output)?;
    let envelope = usm_channel(&mut rec, "/envelope", "usm.Envelope", ENVELOPE_FIELDS)?;
    let (excitation, load) = drive_from_scenario(&model.scenario);
    let mut system = MotorSystem::new(model, excitation, load, options.layer_points)
        .map_err(|e| e.to_string())?;
    let period_s = 1.0 / model.scenario.excitation.frequency_hz;
    let mut engine_options = EnvelopeOptions {
        duration_s: options.duration_s,
        sample_interval_s: period_s / options.samples_per_period as f64,
        relative_tolerance: options.rtol,
        ..EnvelopeOptions::from_model(model)
    };
    let mut start_s = 0.0;
    if let Some(c) = &options.warm_start {
        engine_options.start = Some(lab_start_of(&mut system, c)?);
        start_s = c.t_s;
    }
    let n = model.geometry.n_waves;
    let mut out = EnvelopeRecorder {
        model,
        rec,
        ch,
        envelope,
        y_lab: vec![0.0; system.layout.dim()],
        y_avg: vec![0.0; system.layout.dim()],
        system,
        operating: [FourierBasis::cos_index(n), FourierBasis::sin_index(n)],
        tally: Tally {
            works_j: [0.0; ENERGY_NAMES.len()],
            last_powers: None,
            stored0_j: f64::NAN,
            tail: Vec::new(),
            tail_from_s: start_s + 0.8 * options.duration_s,
            samples: 0,
            last_balance: 0.0,
            worst_balance: 0.0,
            balance_exceeded_at: None,
            worst_averaging: 0.0,
            averaging_warned: false,
            last_sample_s: f64::NEG_INFINITY,
        },
    };
    let progress = progress_bar(options);
    let (status, t_end, steps) = match Engine::new(model, &engine_options) {
        Ok(mut engine) => {
            let mut last = None;
            let result = out.integrate(&mut engine, &wall, progress.as_ref(), &mut last);
            // The solver's last contact is the last step end's unless a step failed.
            let failed = matches!(result, Ok(RunStatus::Failed { .. }) | Err(_));
            if let (Some(end), false) = (&last, failed) {
                out.write_checkpoint(&engine, end)?;
            }
            let stats = engine.cost().2.clone();
            let t = engine.time();
            (result, t, stats)
        }
        Err(e) => (Ok(RunStatus::Failed { reason: e }), 0.0, Default::default()),
    };
    if let Some(pb) = &progress {
        pb.finish_and_clear();
    }
    let status = status?;
    out.finish(status, t_end, &steps, &wall, output)
}

impl EnvelopeRecorder<'_> {
    /// Steps the engine to its end, writing every sample; returns how the run ended.
    fn integrate(
        &mut self,
        engine: &mut Engine,
        wall: &Instant,
        progress: Option<&indicatif::ProgressBar>,
        last_end: &mut Option<StepEnd>,
    ) -> Result<RunStatus, String> {
        let mut last = match engine.start() {
            Ok(s) => s,
            Err(reason) => return Ok(RunStatus::Failed { reason }),
        };
        *last_end = Some(last.clone());
        // The start is the file's first sample, on the sample grid or not (a
        // warm start's restart state, as the material-point engine's).
        self.write_sample(&last, &last, last.t_s, &last.y.clone())?;
        if let Some(note) = super::perturbation_note(self.model) {
            eprintln!("note: {note}");
            write_log(&mut self.rec, self.ch.log, 0, 2, &note)?;
        }
        self.write_envelope(&last)?;
        let mut buffer = SampleBuffer::default();
        let sim = &self.model.scenario.simulation;
        while !engine.finished() {
            let t = engine.time();
            if INTERRUPTED.load(Ordering::SeqCst) {
                return Ok(RunStatus::Interrupted {
                    reason: format!("interrupted (SIGINT) at t = {t:.6e} s"),
                });
            }
            if let Some(w) = sim.max_wall_s.filter(|&w| wall.elapsed().as_secs_f64() > w) {
                return Ok(RunStatus::Interrupted {
                    reason: format!("simulation.max_wall_s = {w} reached at t = {t:.6e} s"),
                });
            }
            let stats = engine.cost().2;
            let steps = stats.accepted_steps + stats.rejected_steps;
            if let Some(m) = sim.max_steps.filter(|&m| steps > m) {
                return Ok(RunStatus::Interrupted {
                    reason: format!(
                        "simulation.max_steps = {m} reached ({steps} steps) at t = {t:.6e} s"
                    ),
                });
            }
            let next = match engine.step(&mut buffer) {
                Ok(s) => s,
                Err(reason) => {
                    // The samples the failed step passed are not written: they
                    // lie beyond the last good step end.
                    return Ok(RunStatus::Failed { reason });
                }
            };
            let dim = next.y.len();
            for (k, &ts) in buffer.times.iter().enumerate() {
                if ts <= self.tally.last_sample_s {
                    continue;
                }
                let y = buffer.states[k * dim..(k + 1) * dim].to_vec();
                self.write_sample(&last, &next, ts, &y)?;
            }
            buffer.times.clear();
            buffer.states.clear();
            self.write_envelope(&next)?;
            *last_end = Some(next.clone());
            last = next;
            if let Some(pb) = progress {
                pb.set_position((last.t_s * 1e6).round() as u64);
                pb.set_message(format!("{:.1} rpm", last.speed_rpm()));
            }
            let _ = self.rec.flush();
        }
        // The end as the last sample, on the grid or not (a continuation's
        // first sample is this state).
        if last.t_s > self.tally.last_sample_s {
            self.write_sample(&last, &last, last.t_s, &last.y.clone())?;
        }
        Ok(RunStatus::Completed)
    }

    /// `/envelope` at a step end; warns once past [`AVERAGING_WARNING`].
    fn write_envelope(&mut self, end: &StepEnd) -> Result<(), String> {
        let time_ns = (end.t_s * 1e9).round() as u64;
        let r = &end.state.report;
        let amplitude = end.y[0].hypot(end.y[1]);
        let rate = end.dydt[0].hypot(end.dydt[1]);
        let amplitudes = |h: &[crate::steady::HarmonicAmplitude]| -> Vec<f64> {
            h.iter().map(|a| a.amplitude_m).collect()
        };
        self.rec
            .write_json(
                self.envelope,
                time_ns,
                &json!({
                    "frequency_hz": r.frequency_hz,
                    "operating_cos_m": end.y[0], "operating_sin_m": end.y[1],
                    "operating_amplitude_m": amplitude,
                    "operating_phase_deg": r.operating_phase_deg,
                    "slow_rate_1_s": if amplitude > 0.0 { rate / amplitude } else { 0.0 },
                    "averaging_error": end.averaging_error,
                    "speed_rpm": r.speed_rpm, "torque_nm": r.torque_nm,
                    "stator_harmonic_amplitude_m": amplitudes(&r.stator_harmonics),
                    "rotor_harmonic_amplitude_m": amplitudes(&r.rotor_harmonics),
                    "quasi_static_residual": r.residual,
                    "contact_solves": end.contact_solves,
                }),
            )
            .map_err(record_error)?;
        self.tally.worst_averaging = self.tally.worst_averaging.max(end.averaging_error);
        if end.averaging_error > AVERAGING_WARNING && !self.tally.averaging_warned {
            self.tally.averaging_warned = true;
            let text = averaging_warning(end.averaging_error, end.t_s);
            eprintln!("warning: {text}");
            write_log(&mut self.rec, self.ch.log, time_ns, 3, &text)?;
        }
        Ok(())
    }

    /// The lab fields at `t` between the step ends `a` and `b`, into `self.y_lab`.
    fn lab_state(&mut self, a: &StepEnd, b: &StepEnd, t: f64, y: &[f64]) -> LabFields {
        let model = self.model;
        let v = self.system.excitation.at(t);
        let direction = b.state.wave_direction;
        let wave_speed = direction * 2.0 * std::f64::consts::PI * v.frequency_hz
            / model.geometry.operating_wave_number();
        let prescribed = match &self.system.load {
            Load::Speed(s) => self.system.speed_m_s_from_rpm(s.value(t)),
            Load::Torque(_) => f64::NAN,
        };
        let pattern = Pattern::between(a, b, t, y, self.operating);
        let lab = lab_fields(
            model,
            &pattern,
            y,
            prescribed,
            v.phase_rad,
            direction,
            wave_speed,
        );
        let l = self.system.layout;
        self.y_lab.iter_mut().for_each(|x| *x = 0.0);
        self.y_lab[l.qs()].copy_from_slice(&lab.stator_q_m);
        self.y_lab[l.vs()].copy_from_slice(&lab.stator_v_m_s);
        self.y_lab[l.qr()].copy_from_slice(&lab.rotor_q_m);
        self.y_lab[l.vr()].copy_from_slice(&lab.rotor_v_m_s);
        self.y_lab[l.c()] = lab.rotor_position_m;
        self.y_lab[l.cd()] = lab.rotor_speed_m_s;
        lab
    }

    /// One sample on every lab-frame topic.
    fn write_sample(&mut self, a: &StepEnd, b: &StepEnd, t: f64, y: &[f64]) -> Result<(), String> {
        let lab = self.lab_state(a, b, t, y);
        let time_ns = (t * 1e9).round() as u64;
        let w = weight(a, b, t);
        let lerp = |p: f64, q: f64| p + w * (q - p);
        let nearer = if w < 0.5 { a } else { b };
        let system = &self.system;
        let model = self.model;
        let frac = model.geometry.ring_fraction;
        let volts = system.excitation.at(t);
        let (ia, ib) = system.currents(&volts, &lab.stator_v_m_s);
        let cd = lab.rotor_speed_m_s;
        let rigid_force_n = lerp(a.contact.rotor_rigid_force_n, b.contact.rotor_rigid_force_n);
        let external_force = match &system.load {
            Load::Torque(s) => s.value(t) / system.torque_per_model_force_m,
            Load::Speed(s) => {
                model.rotor_rigid_mass_kg * system.speed_m_s_from_rpm(s.rate(t)) - rigid_force_n
            }
        };
        let powers = [
            volts.a_v * ia + volts.b_v * ib,
            quadratic_form(&model.stator_matrices.damping, &lab.stator_v_m_s),
            quadratic_form(&model.rotor_matrices.damping, &lab.rotor_v_m_s),
            lerp(a.contact.slip_loss_w, b.contact.slip_loss_w),
            // The wave-frame layer reports its viscous loss whole (normal and shear).
            lerp(
                a.contact.viscous_loss_zone_w + a.contact.viscous_loss_free_w,
                b.contact.viscous_loss_zone_w + b.contact.viscous_loss_free_w,
            ),
            0.0,
            0.0,
            -external_force * cd,
            system.preload_force(t) * lab.rotor_v_m_s[0],
        ];
        let d = Diagnostics {
            voltages: volts,
            current_a: ia,
            current_b: ib,
            rotor_speed_m_s: cd,
            rigid_force_n,
            powers,
        };
        let speed_rpm = -cd / system.radius_m * 60.0 / (2.0 * std::f64::consts::PI);
        let torque_nm = -rigid_force_n * system.torque_per_model_force_m;
        let (rec, ch, y_lab) = (&mut self.rec, &self.ch, &self.y_lab);
        write_modes(rec, ch, system, y_lab, time_ns)?;
        write_rotor(rec, ch, system, t, y_lab, time_ns, (speed_rpm, torque_nm))?;
        write_electrical(rec, ch, &d, frac, time_ns)?;
        write_probes(rec, ch, system, y_lab, time_ns)?;
        self.write_contact(nearer, (a, b, w), volts.phase_rad, time_ns)?;
        if self.ch.scene.is_some() {
            self.mark_points(nearer, volts.phase_rad);
            write_scene_if_due(&mut self.rec, &self.ch, &self.system, t, &self.y_lab)?;
        }
        self.write_energy(t, powers, &lab, time_ns)?;
        if t >= self.tally.tail_from_s {
            self.tally
                .tail
                .push((t, speed_rpm, torque_nm, powers[0] / frac, powers[7] / frac));
        }
        self.tally.samples += 1;
        self.tally.last_sample_s = t;
        Ok(())
    }

    /// `/contact`: the zones of the nearer step end, moved with the wave to
    /// the lab frame; the resultants interpolated.
    fn write_contact(
        &mut self,
        nearer: &StepEnd,
        (a, b, w): (&StepEnd, &StepEnd, f64),
        phase_rad: f64,
        time_ns: u64,
    ) -> Result<(), String> {
        let model = self.model;
        let frac = model.geometry.ring_fraction;
        let length = model.geometry.model_length_m;
        let shift = wave_shift_m(model, nearer.state.wave_direction, phase_rad);
        let lab = |x: f64| (x + shift).rem_euclid(length);
        let zones = &nearer.state.report.zones;
        let lerp = |p: f64, q: f64| p + w * (q - p);
        let (ca, cb) = (&a.contact, &b.contact);
        self.rec
            .write_json(
                self.ch.contact,
                time_ns,
                &json!({
                    "zones": zones.len(),
                    "contact_fraction": nearer.contact.contact_fraction,
                    "stick_fraction": nearer.contact.stick_fraction,
                    "normal_force_n": lerp(ca.normal_resultant_n, cb.normal_resultant_n) / frac,
                    "tangential_force_n": lerp(ca.tangential_resultant_n, cb.tangential_resultant_n) / frac,
                    "zone_starts_m": zones.iter().map(|z| lab(z.entry_x_m)).collect::<Vec<_>>(),
                    "zone_ends_m": zones.iter().map(|z| lab(z.exit_x_m)).collect::<Vec<_>>(),
                    "point_switches": 0,
                }),
            )
            .map_err(record_error)
    }

    /// `/checkpoint` at the step end `end`, in the material-point engine's
    /// form (`usm run --from` continues it with that engine): the lab fields,
    /// each layer point's shear from the wave-frame layer at its position
    /// (the point at lab `x` sits at `x - shift` in the wave frame),
    /// the energy accounts restarted there (the balance's reference is this
    /// state). Models whose points carry contact modes (the switched Coulomb
    /// law, point pressures) get none, and a note says so.
    fn write_checkpoint(&mut self, engine: &Engine, end: &StepEnd) -> Result<(), String> {
        let time_ns = (end.t_s * 1e9).round() as u64;
        if self.system.layout.modes > 0 {
            let note = "no /checkpoint: the layer points carry contact modes (the switched Coulomb law or point pressures), which the envelope's layer does not set";
            return write_log(&mut self.rec, self.ch.log, time_ns, 2, note);
        }
        let t = end.t_s;
        let model = self.model;
        let phase_rad = self.system.excitation.at(t).phase_rad;
        self.lab_state(end, end, t, &end.y);
        let l = self.system.layout;
        let shift = wave_shift_m(model, end.state.wave_direction, phase_rad);
        let c = self.y_lab[l.c()];
        let layer = &self.system.layer;
        let shear: Vec<f64> = (0..layer.points)
            .map(|i| engine.shear_at(layer.point_position(i, c) - shift))
            .collect();
        self.y_lab[l.shear()].copy_from_slice(&shear);
        for v in &mut self.y_lab[l.energy()] {
            *v = 0.0;
        }
        // The balance restarts here: the input's capacitor part is counted
        // from t = 0 in closed form, so its accumulator starts at minus that.
        let e0 = l.energy().start;
        self.y_lab[e0] = self.system.capacitor_energy(0.0) - self.system.capacitor_energy(t);
        self.system.start_accumulators(t, &mut self.y_lab);
        let stored0_j = self.system.stored_energy(t, &self.y_lab);
        self.mark_points(end, phase_rad);
        let period = 1.0 / model.scenario.excitation.frequency_hz;
        let dt = period / model.scenario.output.samples_per_period as f64;
        let checkpoint = crate::sim::run::Checkpoint {
            t_s: t,
            layer_points: self.system.layer.points,
            integrator: crate::integrate::ResumePoint {
                t,
                y: self.y_lab.clone(),
                h_next: None,
                next_sample: (t / dt + 1e-9).floor() as u64 + 1,
                quiet_until: t,
                quiet: Vec::new(),
                facold: 1e-4,
            },
            point_rates_m_s: vec![0.0; self.system.layer.points],
            point_states: self.system.ws.point_state.clone(),
            stored0_j,
            drive_phase_rad: phase_rad,
            scenario_toml: model.scenario.to_toml_string(),
        };
        let value = serde_json::to_value(&checkpoint).map_err(|e| e.to_string())?;
        self.rec
            .write_json(self.ch.checkpoint, time_ns, &value)
            .map_err(record_error)
    }

    /// The layer points' contact states for `/scene` from the wave-frame
    /// subzones of `end` (0 free, 1 stick, 2 slip, as the material points').
    fn mark_points(&mut self, end: &StepEnd, phase_rad: f64) {
        let model = self.model;
        let length = model.geometry.model_length_m;
        let shift = wave_shift_m(model, end.state.wave_direction, phase_rad);
        let points = self.system.layer.points;
        let delta = length / points as f64;
        // The points ride on the rotor: point i is at `c + i delta` in the lab.
        let c = self.y_lab[self.system.layout.c()];
        for (i, state) in self.system.ws.point_state.iter_mut().enumerate() {
            let x = (c + i as f64 * delta - shift).rem_euclid(length);
            *state = 0;
            for zone in &end.state.report.zones {
                for sub in &zone.subzones {
                    let inside = if sub.start_x_m <= sub.end_x_m {
                        x >= sub.start_x_m && x < sub.end_x_m
                    } else {
                        x >= sub.start_x_m || x < sub.end_x_m
                    };
                    if inside {
                        *state = if sub.kind == crate::contact::SubzoneKind::Stick {
                            1
                        } else {
                            2
                        };
                    }
                }
            }
        }
    }

    /// `/energy`: the works by the trapezoidal rule over the samples, the
    /// stored energy of the lab fields, the balance's residual.
    fn write_energy(
        &mut self,
        t: f64,
        powers: [f64; ENERGY_NAMES.len()],
        lab: &LabFields,
        time_ns: u64,
    ) -> Result<(), String> {
        // The averaged flow's stored energy: the kinetic energy of the
        // pattern's travel (the first-order flow drops the inertia of `Q'`).
        let l = self.system.layout;
        self.y_avg.copy_from_slice(&self.y_lab);
        self.y_avg[l.vs()].copy_from_slice(&lab.stator_travel_v_m_s);
        self.y_avg[l.vr()].copy_from_slice(&lab.rotor_travel_v_m_s);
        let stored_now = self.system.stored_energy(t, &self.y_avg);
        let tally = &mut self.tally;
        if let Some((t0, p0)) = tally.last_powers {
            for (k, acc) in tally.works_j.iter_mut().enumerate() {
                *acc += 0.5 * (p0[k] + powers[k]) * (t - t0);
            }
        }
        tally.last_powers = Some((t, powers));
        if tally.stored0_j.is_nan() {
            tally.stored0_j = stored_now;
        }
        let acc = &tally.works_j;
        let stored = stored_now - tally.stored0_j;
        let residual = energy_balance_residual(acc, stored);
        let scale = energy_supplied_scale(acc);
        let frac = self.model.geometry.ring_fraction;
        let mut energy = serde_json::Map::new();
        for (name, v) in ENERGY_NAMES.iter().zip(acc) {
            energy.insert(name.to_string(), json!(v / frac));
        }
        energy.insert("stored_j".into(), json!(stored / frac));
        energy.insert("rig_work_j".into(), json!(rig_work(acc) / frac));
        energy.insert("supplied_j".into(), json!(scale / frac));
        energy.insert("balance_residual_j".into(), json!(residual / frac));
        self.rec
            .write_json(self.ch.energy, time_ns, &serde_json::Value::Object(energy))
            .map_err(record_error)?;
        let rel = if scale > 1e-12 { residual / scale } else { 0.0 };
        tally.last_balance = rel;
        if rel.abs() > tally.worst_balance {
            tally.worst_balance = rel.abs();
        }
        let bound = self.model.scenario.simulation.balance_tolerance;
        if rel.abs() > bound && tally.balance_exceeded_at.is_none() {
            tally.balance_exceeded_at = Some(t);
        }
        Ok(())
    }

    /// The run's last log line, the finished file, the summary.
    fn finish(
        mut self,
        status: RunStatus,
        t: f64,
        stats: &crate::integrate::Stats,
        wall: &Instant,
        output: &Path,
    ) -> Result<RunSummary, String> {
        let end_text = match status.reason() {
            Some(r) => format!("envelope run {} at t = {t:.6e} s: {r}", status.as_str()),
            None => format!("envelope run {} at t = {t:.6e} s", status.as_str()),
        };
        let level = match &status {
            RunStatus::Completed => 2,
            RunStatus::Interrupted { .. } => 3,
            _ => 4,
        };
        let time_ns = (t * 1e9).round() as u64;
        write_log(&mut self.rec, self.ch.log, time_ns, level, &end_text)?;
        let tally = &self.tally;
        let balance_tolerance = self.model.scenario.simulation.balance_tolerance;
        let mut extra = balance_metadata(
            balance_tolerance,
            tally.worst_balance,
            tally.balance_exceeded_at,
        );
        extra.insert("engine".to_string(), "envelope".to_string());
        extra.insert(
            "averaging_error_worst".to_string(),
            format!("{:e}", tally.worst_averaging),
        );
        let reason = status.reason().map(str::to_string);
        let status_name = status.as_str().to_string();
        let finished = self
            .rec
            .finish_with(status, extra)
            .map_err(|e| format!("{}: {e}", output.display()))?;
        let tail = &tally.tail;
        let n = tail.len().max(1) as f64;
        let mean = |f: fn(&(f64, f64, f64, f64, f64)) -> f64| tail.iter().map(f).sum::<f64>() / n;
        let (p_in, p_out) = (mean(|s| s.3), mean(|s| s.4));
        Ok(RunSummary {
            engine: "envelope".into(),
            status: status_name,
            reason,
            simulated_s: t,
            wall_s: wall.elapsed().as_secs_f64(),
            mean_speed_rpm: mean(|s| s.1),
            mean_torque_nm: mean(|s| s.2),
            mean_input_power_w: p_in,
            mean_output_power_w: p_out,
            efficiency: if p_in > 0.0 { p_out / p_in } else { 0.0 },
            topology_events: 0,
            point_switch_events: 0,
            accepted_steps: stats.accepted_steps,
            rejected_steps: stats.rejected_steps,
            step_limiters: StepLimiters::default(),
            rhs_evaluations: stats.rhs_evaluations,
            energy_balance_residual: tally.last_balance,
            energy_balance_worst: tally.worst_balance,
            balance_tolerance,
            balance_exceeded_at_s: tally.balance_exceeded_at,
            samples: tally.samples,
            output: finished.path.display().to_string(),
            rhs_profile: Default::default(),
            averaging_error_worst: tally.worst_averaging,
        })
    }
}
