//! Probe of the multirate step of docs/speed.md ("The explicit MRI-GARK step
//! written for this split"): how many slow steps the structure needs when the
//! layer points' shear is integrated inside each slow stage, and how close the
//! result stays to a DOP853 reference.
//!
//! The slow method is MRI-GARK-ERK33a (Sandu 2019; the coefficients of
//! SUNDIALS' `arkode_mri_tables.def`): the structure follows its closed-form
//! path in each stage, and the points' shear is integrated along it by an
//! adaptive DOPRI5 over the shear components only. Every inner evaluation is
//! the full layer evaluation (global zone search): the probe measures step
//! counts and accuracy, not the cost a per-point inner solver would have. The
//! energy accumulators ride with the structure, so the balance is not
//! checked here.
//!
//! Run: `cargo run --release --example multirate_probe -- [duration_s] [rtol]`
//! (defaults 3e-4 s and 1e-7, on the dragging benchmark `usr60-dragging`).
//! Settings: `USM_PROBE_ACCUMULATORS=1` puts the energy accumulators in the
//! slow norm, `USM_PROBE_SHEAR_NORM=1` re-solves the points along the
//! embedding's path and puts their shear in it, `USM_PROBE_HMAX=f` caps the
//! slow step at `f` of the sample spacing, `USM_PROBE_INNER=f` sets the inner
//! tolerance to `f` of the slow one, `USM_PROBE_ROTOR_HARMONICS=N` keeps N
//! rotor harmonics.

use std::time::Instant;

use usm::integrate::{Integrator, Method, OdeSystem, Settings, Tolerance};
use usm::model::Model;
use usm::scenario::Scenario;
use usm::sim::system::{drive_from_scenario, Layout};
use usm::sim::{integrator_settings, MotorSystem, RunOptions};

/// An explicit MRI-GARK method: stage abscissae `c` (the last is 1, the
/// step's end) and the coupling polynomials `omega_ij(tau) = w0[i][j] +
/// w1[i][j] tau`; row `c.len()` is the embedding, which starts from the
/// stage before the last.
struct Coupling {
    name: &'static str,
    order: f64,
    c: &'static [f64],
    w0: &'static [&'static [f64]],
    w1: &'static [&'static [f64]],
}

/// ERK33a and ERK45a of Sandu (SIAM J. Numer. Anal. 57, 2019), as tabulated
/// in SUNDIALS' `arkode_mri_tables.def` (ERK45a with the corrected embedding).
const ERK33A: Coupling = Coupling {
    name: "mri-gark-erk33a",
    order: 3.0,
    c: &[0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0],
    w0: &[
        &[],
        &[1.0 / 3.0],
        &[-1.0 / 3.0, 2.0 / 3.0],
        &[0.0, -2.0 / 3.0, 1.0],
        &[1.0 / 12.0, -1.0 / 3.0, 7.0 / 12.0],
    ],
    w1: &[&[], &[], &[], &[0.5, 0.0, -0.5], &[]],
};

const ERK45A: Coupling = Coupling {
    name: "mri-gark-erk45a",
    order: 4.0,
    c: &[0.0, 0.2, 0.4, 0.6, 0.8, 1.0],
    w0: &[
        &[],
        &[0.2],
        &[-53.0 / 16.0, 281.0 / 80.0],
        &[
            -36562993.0 / 71394880.0,
            34903117.0 / 17848720.0,
            -88770499.0 / 71394880.0,
        ],
        &[
            -7631593.0 / 71394880.0,
            -166232021.0 / 35697440.0,
            6068517.0 / 1519040.0,
            8644289.0 / 8924360.0,
        ],
        &[
            277061.0 / 303808.0,
            -209323.0 / 1139280.0,
            -1360217.0 / 1139280.0,
            -148789.0 / 56964.0,
            147889.0 / 45120.0,
        ],
        &[
            -88227.0 / 47470.0,
            756870829.0 / 340217490.0,
            -713704111.0 / 1360869960.0,
            -31967827.0 / 340217490.0,
            129673.0 / 286680.0,
        ],
    ],
    w1: &[
        &[],
        &[],
        &[503.0 / 80.0, -503.0 / 80.0],
        &[
            -1365537.0 / 35697440.0,
            4963773.0 / 7139488.0,
            -1465833.0 / 2231090.0,
        ],
        &[
            66974357.0 / 35697440.0,
            21445367.0 / 7139488.0,
            -3.0,
            -8388609.0 / 4462180.0,
        ],
        &[-18227.0 / 7520.0, 2.0, 1.0, 5.0, -41933.0 / 7520.0],
        &[6213.0 / 1880.0, -6213.0 / 1880.0],
    ],
};

/// `(w0, w1)` of row `i` at stage `j` (zero beyond the row).
fn weights(m: &Coupling, i: usize, j: usize) -> (f64, f64) {
    (
        m.w0[i].get(j).copied().unwrap_or(0.0),
        m.w1[i].get(j).copied().unwrap_or(0.0),
    )
}

/// The points' shear inside one slow stage: the structure on its path
/// `Y(tau) = Y0 + H sum_j (W0_ij tau + W1_ij tau^2 / 2) F_j`.
struct StageShear<'s, 'm> {
    system: &'s mut MotorSystem<'m>,
    slow: &'s [usize],
    shear: std::ops::Range<usize>,
    y0: &'s [f64],
    slopes: &'s [Vec<f64>],
    method: &'s Coupling,
    row: usize,
    t0: f64,
    length_s: f64,
    step_s: f64,
    y: &'s mut [f64],
    dydt: &'s mut [f64],
}

impl StageShear<'_, '_> {
    /// The structure at `t` on the stage's path, with the shear `u`.
    fn fill(&mut self, t: f64, u: &[f64]) {
        let tau = (t - self.t0) / self.length_s;
        for &k in self.slow {
            let mut v = self.y0[k];
            for (j, f) in self.slopes.iter().enumerate() {
                let (w0, w1) = weights(self.method, self.row, j);
                let w = w0 * tau + 0.5 * w1 * tau * tau;
                if w != 0.0 {
                    v += self.step_s * w * f[k];
                }
            }
            self.y[k] = v;
        }
        self.y[self.shear.clone()].copy_from_slice(u);
    }
}

impl OdeSystem for StageShear<'_, '_> {
    fn dim(&self) -> usize {
        self.shear.len()
    }

    fn rhs(&mut self, t: f64, u: &[f64], du: &mut [f64]) {
        self.fill(t, u);
        self.system.evaluate(t, self.y, self.dydt);
        du.copy_from_slice(&self.dydt[self.shear.clone()]);
    }
}

/// A probe setting from the environment (see the header), or its default.
fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The stage solves of one slow method: the partition, the inner
/// integrator and its buffers, reused from stage to stage.
struct StageSolver<'a> {
    slow: &'a [usize],
    shear: std::ops::Range<usize>,
    method: &'a Coupling,
    inner: Integrator,
    /// The state at the end of the last stage solved.
    buffer: Vec<f64>,
    dydt: Vec<f64>,
    u_end: Vec<f64>,
}

impl StageSolver<'_> {
    /// Integrates the points' shear over `[t0, t0 + length_s]` along row
    /// `row`'s path from `start` and leaves the stage's end in `buffer`.
    /// Returns the inner trial steps.
    #[allow(clippy::too_many_arguments)]
    fn solve(
        &mut self,
        system: &mut MotorSystem,
        start: &[f64],
        slopes: &[Vec<f64>],
        row: usize,
        t0: f64,
        length_s: f64,
        step_s: f64,
    ) -> u64 {
        self.buffer.copy_from_slice(start);
        let mut stage = StageShear {
            system,
            slow: self.slow,
            shear: self.shear.clone(),
            y0: start,
            slopes,
            method: self.method,
            row,
            t0,
            length_s,
            step_s,
            y: &mut self.buffer,
            dydt: &mut self.dydt,
        };
        let stats = self
            .inner
            .integrate(
                &mut stage,
                t0,
                &start[self.shear.clone()],
                t0 + length_s,
                &mut (),
            )
            .unwrap();
        self.u_end.copy_from_slice(self.inner.state());
        stage.fill(t0 + length_s, &self.u_end);
        stats.accepted_steps + stats.rejected_steps
    }
}

struct Outcome {
    y: Vec<f64>,
    accepted: u64,
    rejected: u64,
    inner_steps: u64,
    wall_s: f64,
}

fn multirate(model: &Model, options: &RunOptions, t_end: f64, method: &Coupling) -> Outcome {
    let (excitation, load) = drive_from_scenario(&model.scenario);
    let mut system = MotorSystem::new(model, excitation, load, options.layer_points).unwrap();
    let layout = system.layout;
    let settings = integrator_settings(model, &layout, options);
    let (Tolerance::PerComponent(rtol), Tolerance::PerComponent(atol)) =
        (&settings.rtol, &settings.atol)
    else {
        unreachable!("the run's tolerances are per component")
    };
    let shear = layout.shear();
    let slow: Vec<usize> = (0..layout.dim()).filter(|k| !shear.contains(k)).collect();
    // The error norm: the structure and rotor (`USM_PROBE_ACCUMULATORS=1`
    // adds the energy accumulators).
    let with_energy = std::env::var("USM_PROBE_ACCUMULATORS").is_ok_and(|v| v == "1");
    let with_shear = std::env::var("USM_PROBE_SHEAR_NORM").is_ok_and(|v| v == "1");
    let controlled: Vec<usize> = slow
        .iter()
        .copied()
        .filter(|k| with_energy || !layout.energy().contains(k))
        .chain(shear.clone().filter(|_| with_shear))
        .collect();
    let period = 1.0 / model.scenario.excitation.frequency_hz;
    let h_max = env_f64("USM_PROBE_HMAX", 1.0) * period / options.samples_per_period as f64;
    let mut inner_settings = Settings::new(Method::Dopri5);
    inner_settings.rtol = Tolerance::Scalar(env_f64("USM_PROBE_INNER", 0.1) * options.rtol);
    inner_settings.atol = Tolerance::Scalar(atol[shear.start]);
    let inner = Integrator::new(inner_settings);

    let wall = Instant::now();
    let mut y = system.initial_state();
    let (mut t, mut h) = (0.0, 0.1 * h_max);
    let (mut accepted, mut rejected, mut inner_steps) = (0, 0, 0);
    let s = method.c.len();
    let mut slopes = vec![vec![0.0; layout.dim()]; s - 1];
    let mut stage_y = vec![vec![0.0; layout.dim()]; s - 1];
    let (mut y_new, mut y_embedded) = (vec![0.0; layout.dim()], vec![0.0; layout.dim()]);
    let mut dydt = vec![0.0; layout.dim()];
    let mut stages = StageSolver {
        slow: &slow,
        shear: shear.clone(),
        method,
        inner,
        buffer: vec![0.0; layout.dim()],
        dydt: vec![0.0; layout.dim()],
        u_end: vec![0.0; shear.len()],
    };
    let mut dominance = vec![0u64; layout.dim()];
    while t < t_end {
        h = h.min(t_end - t).min(h_max);
        system.evaluate(t, &y, &mut dydt);
        slopes[0].copy_from_slice(&dydt);
        stage_y[0].copy_from_slice(&y);
        // Stages 1..s-1; the last is the step's end.
        let c = method.c;
        for i in 1..s {
            let (t0, length_s) = (t + c[i - 1] * h, (c[i] - c[i - 1]) * h);
            let (done, rest) = stage_y.split_at_mut(i);
            inner_steps +=
                stages.solve(&mut system, &done[i - 1], &slopes[..i], i, t0, length_s, h);
            // The stage value: the next stage's start, or the step's end.
            let z = if i < s - 1 { &mut rest[0] } else { &mut y_new };
            z.copy_from_slice(&stages.buffer);
            if i < s - 1 {
                system.evaluate(t0 + length_s, z, &mut dydt);
                slopes[i].copy_from_slice(&dydt);
            }
        }
        // The embedding's slow part: row s from the stage before the last.
        for &k in &slow {
            let mut v = stage_y[s - 2][k];
            for (j, f) in slopes.iter().enumerate() {
                let (w0, w1) = weights(method, s, j);
                v += h * (w0 + 0.5 * w1) * f[k];
            }
            y_embedded[k] = v;
        }
        // With `USM_PROBE_SHEAR_NORM=1` the points are re-solved along the
        // embedding's path too, so the norm sees the coupling error.
        if with_shear {
            let (t0, length_s) = (t + c[s - 2] * h, (c[s - 1] - c[s - 2]) * h);
            inner_steps += stages.solve(&mut system, &stage_y[s - 2], &slopes, s, t0, length_s, h);
            y_embedded[shear.clone()].copy_from_slice(&stages.buffer[shear.clone()]);
        }
        let weighted = |k: usize| {
            let scale = atol[k] + rtol[k] * y[k].abs().max(y_new[k].abs());
            ((y_new[k] - y_embedded[k]) / scale).powi(2)
        };
        let err =
            (controlled.iter().map(|&k| weighted(k)).sum::<f64>() / controlled.len() as f64).sqrt();
        if let Some(&k) = controlled
            .iter()
            .max_by(|&&a, &&b| weighted(a).total_cmp(&weighted(b)))
        {
            dominance[k] += 1;
        }
        // The embedding's order sets the exponent.
        let factor = (0.9 * err.powf(-1.0 / method.order)).clamp(0.2, 5.0);
        if err <= 1.0 {
            t += h;
            y.copy_from_slice(&y_new);
            accepted += 1;
        } else {
            rejected += 1;
        }
        h *= factor;
    }
    report_dominance(method.name, &layout, &dominance);
    Outcome {
        y,
        accepted,
        rejected,
        inner_steps,
        wall_s: wall.elapsed().as_secs_f64(),
    }
}

/// Which components set the slow step: the five largest shares.
fn report_dominance(method_name: &str, layout: &Layout, dominance: &[u64]) {
    let mut ranked: Vec<(usize, u64)> = dominance.iter().copied().enumerate().collect();
    ranked.sort_by_key(|r| std::cmp::Reverse(r.1));
    let total: u64 = dominance.iter().sum();
    let name = |k: usize| {
        let (qs, qr, vs, vr) = (layout.qs(), layout.qr(), layout.vs(), layout.vr());
        if qs.contains(&k) {
            format!("stator q[{}]", k - qs.start)
        } else if qr.contains(&k) {
            format!("rotor q[{}]", k - qr.start)
        } else if vs.contains(&k) {
            format!("stator v[{}]", k - vs.start)
        } else if vr.contains(&k) {
            format!("rotor v[{}]", k - vr.start)
        } else if layout.energy().contains(&k) {
            format!("accumulator {}", k - layout.energy().start)
        } else {
            format!("rigid rotor {k}")
        }
    };
    let shares: Vec<String> = ranked
        .iter()
        .take(5)
        .filter(|r| r.1 > 0)
        .map(|&(k, n)| format!("{} {:.0} %", name(k), 100.0 * n as f64 / total as f64))
        .collect();
    eprintln!("{}: slow step set by {}", method_name, shares.join(", "));
}

fn single_rate(model: &Model, options: &RunOptions, t_end: f64, method: Method) -> Outcome {
    let (excitation, load) = drive_from_scenario(&model.scenario);
    let mut system = MotorSystem::new(model, excitation, load, options.layer_points).unwrap();
    let mut settings = integrator_settings(model, &system.layout, options);
    settings.method = method;
    settings.pause_after_accepted = 0;
    let mut integrator = Integrator::new(settings);
    let wall = Instant::now();
    let y0 = system.initial_state();
    let stats = integrator
        .integrate(&mut system, 0.0, &y0, t_end, &mut ())
        .unwrap();
    Outcome {
        y: integrator.state().to_vec(),
        accepted: stats.accepted_steps,
        rejected: stats.rejected_steps,
        inner_steps: 0,
        wall_s: wall.elapsed().as_secs_f64(),
    }
}

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("duration_s and rtol are numbers"))
        .collect();
    let t_end = args.first().copied().unwrap_or(3e-4);
    let rtol = args.get(1).copied().unwrap_or(1e-7);
    let mut sc = Scenario::from_toml_str(
        include_str!("../scenarios/usr60-dragging.toml"),
        "usr60-dragging",
    )
    .unwrap();
    // `USM_PROBE_ROTOR_HARMONICS=N` retains fewer rotor harmonics (the
    // highest retained rotor mode bounds the explicit slow step).
    if let Some(n) = std::env::var("USM_PROBE_ROTOR_HARMONICS")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        sc.model.rotor_harmonics = Some(n);
    }
    let model = Model::build(&sc).unwrap();
    let mut options = RunOptions::from_model(&model);
    options.rtol = rtol;
    let probes: Vec<(&str, Outcome)> = [ERK33A, ERK45A]
        .iter()
        .map(|m| (m.name, multirate(&model, &options, t_end, m)))
        .collect();
    let single = single_rate(&model, &options, t_end, Method::Dopri5);
    let mut reference_options = options.clone();
    reference_options.rtol = 1e-10;
    let reference = single_rate(&model, &reference_options, t_end, Method::Dop853);

    let (excitation, load) = drive_from_scenario(&model.scenario);
    let system = MotorSystem::new(&model, excitation, load, options.layer_points).unwrap();
    let l = system.layout;
    let deviation = |y: &[f64]| {
        let (a, a_ref) = (
            system.operating_amplitude(y),
            system.operating_amplitude(&reference.y),
        );
        // The stator's modal vector (displacements and velocities scaled by
        // the drive's angular frequency), relative.
        let omega = 2.0 * std::f64::consts::PI * model.scenario.excitation.frequency_hz;
        let stator = |y: &[f64], k: usize| {
            if l.vs().contains(&k) {
                y[k] / omega
            } else {
                y[k]
            }
        };
        let (mut diff, mut norm) = (0.0, 0.0);
        for k in l.qs().chain(l.vs()) {
            diff += (stator(y, k) - stator(&reference.y, k)).powi(2);
            norm += stator(&reference.y, k).powi(2);
        }
        let shear_ref = reference.y[l.shear()]
            .iter()
            .map(|u| u.abs())
            .fold(0.0, f64::max);
        let shear = y[l.shear()]
            .iter()
            .zip(&reference.y[l.shear()])
            .map(|(u, r)| (u - r).abs())
            .fold(0.0, f64::max);
        (
            (a / a_ref - 1.0).abs(),
            (diff / norm).sqrt(),
            shear / shear_ref,
        )
    };
    println!(
        "usr60-dragging, {} layer points, {:.1} us, rtol {rtol:e}",
        options.layer_points,
        t_end * 1e6
    );
    println!("scheme          steps (accepted / rejected)  inner steps  wall s  deviation from DOP853 at rtol 1e-10: operating amplitude, stator state, largest shear");
    let rows = [("dop853 1e-10", &reference), ("dopri5", &single)]
        .into_iter()
        .chain(probes.iter().map(|(n, o)| (*n, o)));
    for (name, o) in rows {
        let (da, dv, du) = deviation(&o.y);
        println!(
            "{name:<15} {:>10} / {:<10}  {:>11}  {:>6.2}  {da:.2e}, {dv:.2e}, {du:.2e}",
            o.accepted, o.rejected, o.inner_steps, o.wall_s
        );
    }
}
