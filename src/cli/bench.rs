//! `usm bench`: throughput of the transient on the dragging quadrant, one
//! scheme or two compared in one process.

use crate::model::Model;
use crate::scenario::{FrictionLawName, IntegrationMethod, LayerPressure, Scenario};
use crate::sim::RunSummary;

/// The benchmark's targets (motor ms per wall second, both laws; ratio to the
/// scheme of usm 0.1-0.3; peak memory).
pub const TARGET_MS_PER_S: f64 = 2.0;
pub const TARGET_RATIO: f64 = 50.0;
pub const TARGET_PEAK_MB: f64 = 100.0;

/// What one benchmark run measured.
pub struct BenchRun {
    pub scheme: IntegrationMethod,
    pub summary: RunSummary,
    /// Means over the last 20 % of the window, from the recorded file.
    pub mean_torque_nm: f64,
    pub mean_operating_amplitude_m: f64,
    pub mean_current_amplitude_a: f64,
}

impl BenchRun {
    pub fn ms_per_wall_s(&self) -> f64 {
        self.summary.simulated_s * 1e3 / self.summary.wall_s
    }
}

pub fn scheme_name(s: IntegrationMethod) -> &'static str {
    match s {
        IntegrationMethod::Dopri5 => "dopri5",
        IntegrationMethod::Dop853 => "dop853",
        IntegrationMethod::Ark548 => "ark548",
    }
}

pub fn parse_scheme(s: &str) -> Result<IntegrationMethod, String> {
    match s {
        "dopri5" => Ok(IntegrationMethod::Dopri5),
        "dop853" => Ok(IntegrationMethod::Dop853),
        "ark548" => Ok(IntegrationMethod::Ark548),
        other => Err(format!(
            "--scheme = {other}: must be dopri5, dop853 or ark548"
        )),
    }
}

pub fn parse_layer_pressure(s: &str) -> Result<LayerPressure, String> {
    match s {
        "cell" => Ok(LayerPressure::Cell),
        "point" => Ok(LayerPressure::Point),
        other => Err(format!("--layer-pressure = {other}: must be cell or point")),
    }
}

pub fn parse_law(s: &str) -> Result<FrictionLawName, String> {
    match s {
        "smoothed" => Ok(FrictionLawName::Smoothed),
        "coulomb" => Ok(FrictionLawName::Coulomb),
        "slip" => Ok(FrictionLawName::Slip),
        other => Err(format!(
            "--law = {other}: must be smoothed, coulomb or slip"
        )),
    }
}

/// The benchmark scenario: the built-in `usr60-dragging` with the law.
pub fn scenario(law: FrictionLawName) -> Result<Scenario, String> {
    let mut sc = Scenario::from_toml_str(
        include_str!("../../scenarios/usr60-dragging.toml"),
        "built-in usr60-dragging",
    )
    .map_err(|e| e.to_string())?;
    sc.friction.law = law;
    Ok(sc)
}

/// The layer's discretization of a benchmark run: the points per
/// wavelength (`None`: the scenario's) and the pressure they see.
#[derive(Debug, Clone, Copy, Default)]
pub struct LayerSetting {
    pub points_per_wave: Option<u32>,
    pub pressure: LayerPressure,
}

/// Runs the benchmark scenario with one scheme and reads back the window means.
pub fn run_one(
    law: FrictionLawName,
    scheme: IntegrationMethod,
    duration_s: f64,
    relative_tolerance: Option<f64>,
) -> Result<BenchRun, String> {
    run_with_points(
        law,
        scheme,
        duration_s,
        relative_tolerance,
        LayerSetting::default(),
    )
}

/// [`run_one`] with `points_per_wave` layer points per wavelength (the
/// scenario's default where `None`).
pub fn run_with_points(
    law: FrictionLawName,
    scheme: IntegrationMethod,
    duration_s: f64,
    relative_tolerance: Option<f64>,
    layer: LayerSetting,
) -> Result<BenchRun, String> {
    let LayerSetting {
        points_per_wave,
        pressure,
    } = layer;
    let mut sc = scenario(law)?;
    sc.simulation.scheme = scheme;
    sc.simulation.layer_pressure = pressure;
    if let Some(rtol) = relative_tolerance {
        sc.simulation.relative_tolerance = rtol;
    }
    let model = Model::build(&sc).map_err(|e| e.to_string())?;
    let mut options = crate::sim::RunOptions::from_model(&model);
    options.duration_s = duration_s;
    options.show_progress = false;
    options.profile_rhs = true;
    if let Some(per_wave) = points_per_wave {
        options.layer_points = per_wave as usize * model.geometry.n_waves;
    }
    let path = std::env::temp_dir().join(format!(
        "usm-bench-{}-{}-{}.mcap",
        std::process::id(),
        scheme_name(scheme),
        options.layer_points
    ));
    let summary = crate::sim::run(&model, &options, &path)?;
    let window = crate::analysis::AnalysisOptions {
        from_s: Some(0.8 * duration_s),
        ..Default::default()
    };
    let report = crate::analysis::analyze(&path, &window);
    let _ = std::fs::remove_file(&path);
    let report = report?;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let current = mean(
        &report
            .electrodes
            .iter()
            .map(|e| e.current_amplitude_a)
            .collect::<Vec<_>>(),
    );
    Ok(BenchRun {
        scheme,
        mean_torque_nm: report.mean_torque_nm,
        mean_operating_amplitude_m: mean(&report.envelope_m),
        mean_current_amplitude_a: current,
        summary,
    })
}

/// Peak resident memory of this process (MB), from /proc.
pub fn peak_memory_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("VmHWM"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// The per-run block of the report.
pub fn describe(r: &BenchRun) -> String {
    let s = &r.summary;
    let l = s.step_limiters;
    let pct = |c: u64| 100.0 * c as f64 / l.total().max(1) as f64;
    let mut out = String::new();
    out += &format!("scheme {}\n", scheme_name(r.scheme));
    out += &format!("  motor time            {:10.3} ms\n", s.simulated_s * 1e3);
    out += &format!("  wall time             {:10.3} s\n", s.wall_s);
    out += &format!("  motor ms per wall s   {:10.4}\n", r.ms_per_wall_s());
    out += &format!(
        "  rhs evaluations / s   {:10.0}   ({:.1} us each)\n",
        s.rhs_evaluations as f64 / s.wall_s,
        1e6 * s.wall_s / s.rhs_evaluations.max(1) as f64
    );
    out += &format!(
        "  steps                 {:10} accepted, {} rejected, {} rhs evaluations\n",
        s.accepted_steps, s.rejected_steps, s.rhs_evaluations
    );
    out += &format!("  topology events       {:10}\n", s.topology_events);
    out += &format!("  point switch events   {:10}\n", s.point_switch_events);
    out += &format!(
        "  energy balance        {:10.2e} (worst sample {:.2e}) of the energy supplied\n",
        s.energy_balance_residual, s.energy_balance_worst
    );
    out += &format!(
        "  last 20 %: torque {:.6} N m, operating amplitude {:.6} um, current amplitude {:.6} mA\n",
        r.mean_torque_nm,
        r.mean_operating_amplitude_m * 1e6,
        r.mean_current_amplitude_a * 1e3
    );
    let p = &s.rhs_profile;
    out += &format!(
        "  rhs stages            {:10} evaluations timed, {:.1} % of the wall time (per evaluation, share of the staged rhs):\n",
        p.evaluations,
        100.0 * p.total_s() / s.wall_s.max(f64::MIN_POSITIVE)
    );
    out += &p.to_text();
    out += &format!(
        "  step set by           {:5.1} % layer shear, {:.1} % energy accumulators, {:.1} % structure, {:.1} % rotor rigid motion (share of trial steps whose largest weighted error lay there)\n",
        pct(l.layer_shear),
        pct(l.energy),
        pct(l.structure),
        pct(l.rotor_rigid)
    );
    out
}

/// Relative deviation of `b` from `a`.
pub fn deviation(a: f64, b: f64) -> f64 {
    (b - a).abs() / a.abs().max(f64::MIN_POSITIVE)
}

/// The comparison block: throughputs, ratio, deviations of the window
/// means, and the benchmark's targets met or missed.
pub fn compare(reference: &BenchRun, candidate: &BenchRun) -> String {
    let ratio = candidate.ms_per_wall_s() / reference.ms_per_wall_s();
    let mut out = String::new();
    out += &format!(
        "compare {} (reference) with {}:\n",
        scheme_name(reference.scheme),
        scheme_name(candidate.scheme)
    );
    out += &format!(
        "  throughput            {:.4} -> {:.4} motor ms per wall s, ratio {:.2}\n",
        reference.ms_per_wall_s(),
        candidate.ms_per_wall_s(),
        ratio
    );
    out += &format!(
        "  deviation, last 20 %: torque {:.2e}, operating amplitude {:.2e}, current amplitude {:.2e} (relative)\n",
        deviation(reference.mean_torque_nm, candidate.mean_torque_nm),
        deviation(
            reference.mean_operating_amplitude_m,
            candidate.mean_operating_amplitude_m
        ),
        deviation(
            reference.mean_current_amplitude_a,
            candidate.mean_current_amplitude_a
        )
    );
    let verdict = |ok: bool| if ok { "met" } else { "MISSED" };
    out += &format!(
        "  target {TARGET_MS_PER_S} motor ms per wall s: {} ({:.4}, {:.1}x short)\n",
        verdict(candidate.ms_per_wall_s() >= TARGET_MS_PER_S),
        candidate.ms_per_wall_s(),
        (TARGET_MS_PER_S / candidate.ms_per_wall_s()).max(1.0)
    );
    out += &format!(
        "  target {TARGET_RATIO}x the reference: {} ({ratio:.2}x)\n",
        verdict(ratio >= TARGET_RATIO)
    );
    out
}

/// Motor time over which the targets are measured (the dragging benchmark's
/// window), and the reference the candidate's window means are held to.
pub const TARGETS_DURATION_S: f64 = 1e-3;
pub const REFERENCE_RTOL: f64 = 1e-9;
/// Throughput targets (motor ms per wall s), smoothed and Coulomb.
pub const TARGET_SMOOTHED_MS_PER_S: f64 = 2.0;
pub const TARGET_COULOMB_MS_PER_S: f64 = 1.5;
/// Largest relative deviation of a window mean from the reference.
pub const TARGET_MEAN_DEVIATION: f64 = 2e-3;
/// Largest energy-balance residual (of the energy supplied).
pub const TARGET_BALANCE: f64 = 1e-6;
/// Wall time of the README's first command (the default 10 ms run).
pub const TARGET_DEFAULT_RUN_S: f64 = 10.0;
/// Cost of one right-hand side, its stages as `usm bench` times them (us).
pub const TARGET_RHS_US: f64 = 30.0;

/// One line of the targets table.
pub struct TargetLine {
    pub name: String,
    pub measured: String,
    pub target: String,
    pub met: Option<bool>,
}

impl TargetLine {
    fn new(name: &str, measured: String, target: String, met: Option<bool>) -> Self {
        Self {
            name: name.to_string(),
            measured,
            target,
            met,
        }
    }
}

/// The candidate's largest relative deviation from the reference over the
/// three window means (torque, operating amplitude, current amplitude).
pub fn largest_deviation(reference: &BenchRun, candidate: &BenchRun) -> f64 {
    [
        deviation(reference.mean_torque_nm, candidate.mean_torque_nm),
        deviation(
            reference.mean_operating_amplitude_m,
            candidate.mean_operating_amplitude_m,
        ),
        deviation(
            reference.mean_current_amplitude_a,
            candidate.mean_current_amplitude_a,
        ),
    ]
    .into_iter()
    .fold(0.0, f64::max)
}

/// The lines of one friction law: throughput, accuracy against the
/// reference, energy balance.
pub fn law_lines(
    law: &str,
    throughput_target: f64,
    reference: &BenchRun,
    candidate: &BenchRun,
) -> Vec<TargetLine> {
    let ms = candidate.ms_per_wall_s();
    let dev = largest_deviation(reference, candidate);
    let balance = candidate.summary.energy_balance_residual.abs();
    // The layer's staged time per rhs: the event functions' point-state
    // evaluations (switched Coulomb) count against the rhs they serve.
    let profile = &candidate.summary.rhs_profile;
    let rhs = candidate.summary.rhs_evaluations.max(1) as f64;
    let staged_us = 1e6 * profile.total_s() / rhs;
    let per_rhs = profile.evaluations as f64 / rhs;
    let wall_us = 1e6 * candidate.summary.wall_s / rhs;
    vec![
        TargetLine::new(
            &format!("right-hand side, {law}"),
            format!(
                "{staged_us:.1} us per rhs, its stages summed over {per_rhs:.2} layer evaluations ({wall_us:.1} us of wall time per rhs with the integrator)"
            ),
            format!("<= {TARGET_RHS_US} us"),
            Some(staged_us <= TARGET_RHS_US),
        ),
        TargetLine::new(
            &format!("throughput, {law}"),
            format!("{ms:.3} motor ms per wall s"),
            format!(">= {throughput_target}"),
            Some(ms >= throughput_target),
        ),
        TargetLine::new(
            &format!("window means vs dop853 at rtol {REFERENCE_RTOL:.0e}, {law}"),
            format!("{dev:.2e} (largest of torque, amplitude, current)"),
            format!("<= {TARGET_MEAN_DEVIATION:.0e}"),
            Some(dev <= TARGET_MEAN_DEVIATION),
        ),
        TargetLine::new(
            &format!("energy balance, {law}"),
            format!("{balance:.2e} of the energy supplied"),
            format!("<= {TARGET_BALANCE:.0e}"),
            Some(balance <= TARGET_BALANCE),
        ),
    ]
}

/// The envelope engine's speed target (motor ms per wall second on the
/// default start-up).
pub const TARGET_ENVELOPE_MS_PER_S: f64 = 100.0;

/// `usm bench --engine envelope`: the default start-up (10 ms, or
/// `duration_s`) with the envelope engine, as the library runs it (no file)
/// and as `usm run --engine envelope` records it; the throughput against
/// its target and where the cost goes.
pub fn envelope_bench(duration_s: Option<f64>) -> Result<String, String> {
    let sc = Scenario::default_run();
    let model = Model::build(&sc).map_err(|e| e.to_string())?;
    let mut options = crate::envelope::EnvelopeOptions::from_model(&model);
    options.relative_tolerance = sc.simulation.relative_tolerance;
    if let Some(d) = duration_s {
        options.duration_s = d;
    }
    let wall = std::time::Instant::now();
    let run = crate::envelope::run(&model, &options)?;
    let slow_s = wall.elapsed().as_secs_f64();
    let mut run_options = crate::sim::RunOptions::from_model(&model);
    run_options.show_progress = false;
    run_options.duration_s = options.duration_s;
    run_options.engine = crate::scenario::SimulationEngine::Envelope;
    let path = std::env::temp_dir().join(format!("usm-bench-envelope-{}.mcap", std::process::id()));
    let recorded = crate::sim::run(&model, &run_options, &path);
    let _ = std::fs::remove_file(&path);
    let recorded = recorded?;
    let ms = options.duration_s * 1e3;
    let throughput = ms / slow_s;
    let last = run.samples.last().map_or(f64::NAN, |s| s.speed_rpm);
    let mut out = format!(
        "usm bench --engine envelope: {} (the README's start-up), {ms:.1} ms, rtol {:e}\n",
        sc.name.clone().unwrap_or_default(),
        options.relative_tolerance
    );
    out += &format!(
        "  slow flow     {:8.3} s wall, {throughput:8.2} motor ms / wall s; {} accepted + {} rejected steps, {} rhs, {} contact solves ({:.1} per rhs, {:.3} ms each at most), {} Jacobians; {last:.2} rpm at the end\n",
        slow_s,
        run.accepted_steps,
        run.rejected_steps,
        run.rhs_evaluations,
        run.contact_evaluations,
        run.contact_evaluations as f64 / run.rhs_evaluations.max(1) as f64,
        slow_s * 1e3 / run.contact_evaluations.max(1) as f64,
        run.jacobians
    );
    out += &format!(
        "  step set by   the operating pair {}, the rotor's position {}, its speed {} (trial steps)\n",
        run.step_set_by[0], run.step_set_by[1], run.step_set_by[2]
    );
    out += &format!(
        "  usm run       {:8.3} s wall, {:8.2} motor ms / wall s; {} samples written\n",
        recorded.wall_s,
        ms / recorded.wall_s,
        recorded.samples
    );
    let met = throughput >= TARGET_ENVELOPE_MS_PER_S;
    out += &format!(
        "  target        >= {TARGET_ENVELOPE_MS_PER_S} motor ms / wall s on the start-up: {} ({throughput:.2})\n",
        if met { "met" } else { "missed" }
    );
    Ok(out)
}

/// Runs the README's first command (`usm run`: the built-in default, 10 ms)
/// without progress output and returns its wall time.
pub fn default_run_wall_s() -> Result<f64, String> {
    let sc = Scenario::default_run();
    let model = Model::build(&sc).map_err(|e| e.to_string())?;
    let mut options = crate::sim::RunOptions::from_model(&model);
    options.show_progress = false;
    let path = std::env::temp_dir().join(format!("usm-bench-default-{}.mcap", std::process::id()));
    let summary = crate::sim::run(&model, &options, &path);
    let _ = std::fs::remove_file(&path);
    Ok(summary?.wall_s)
}

/// The point spacings of the convergence study (points per wavelength), its
/// reference, and the least error ratio per doubling that second order in
/// the spacing gives with margin (`2^2 = 4`).
pub const CONVERGENCE_POINTS_PER_WAVE: [u32; 3] = [32, 64, 128];
pub const CONVERGENCE_REFERENCE_POINTS_PER_WAVE: u32 = 1024;
pub const TARGET_CONVERGENCE_RATIO: f64 = 3.5;

/// The window-mean torque at each spacing of the convergence study and at
/// its reference.
pub struct ConvergenceStudy {
    pub runs: Vec<(u32, BenchRun)>,
    pub reference: BenchRun,
}

impl ConvergenceStudy {
    /// Error of each run's window-mean torque against the reference (N m).
    pub fn errors_nm(&self) -> Vec<f64> {
        let reference = self.reference.mean_torque_nm;
        self.runs
            .iter()
            .map(|(_, r)| (r.mean_torque_nm - reference).abs())
            .collect()
    }

    /// The error's ratio at each doubling of the point count.
    pub fn ratios(&self) -> Vec<f64> {
        self.errors_nm().windows(2).map(|e| e[0] / e[1]).collect()
    }

    /// The table of the study: points, torque, error, ratio, wall time.
    pub fn to_text(&self) -> String {
        let errors = self.errors_nm();
        let ratios = self.ratios();
        let reference = &self.reference;
        let mut out = String::from(
            "convergence in the point spacing (window-mean torque, last 20 %)\n  points per wavelength   torque (N m)   error vs reference (N m)   error ratio   wall (s)\n",
        );
        for (k, (per_wave, run)) in self.runs.iter().enumerate() {
            let ratio = match k.checked_sub(1).map(|j| ratios[j]) {
                Some(r) => format!("{r:.2}"),
                None => "-".to_string(),
            };
            let relative = format!(
                "{:.4} ({:.1} %)",
                errors[k],
                100.0 * errors[k] / reference.mean_torque_nm.abs()
            );
            out += &format!(
                "  {per_wave:>21}   {:>12.6}   {relative:>24}   {ratio:>11}   {:>8.1}\n",
                run.mean_torque_nm, run.summary.wall_s
            );
        }
        out += &format!(
            "  {:>21}   {:>12.6}   {:>24}   {:>11}   {:>8.1}   (reference)\n",
            CONVERGENCE_REFERENCE_POINTS_PER_WAVE,
            reference.mean_torque_nm,
            "-",
            "-",
            reference.summary.wall_s
        );
        out
    }

    /// The target line: every doubling's error ratio at least
    /// [`TARGET_CONVERGENCE_RATIO`].
    pub fn target_line(&self) -> TargetLine {
        let ratios = self.ratios();
        let listed: Vec<String> = ratios.iter().map(|r| format!("{r:.2}")).collect();
        TargetLine::new(
            "second order in the point spacing",
            format!(
                "error ratios {} per doubling (32, 64, 128 points per wavelength against {})",
                listed.join(", "),
                CONVERGENCE_REFERENCE_POINTS_PER_WAVE
            ),
            format!(">= {TARGET_CONVERGENCE_RATIO}x per doubling"),
            Some(ratios.iter().all(|&r| r >= TARGET_CONVERGENCE_RATIO)),
        )
    }
}

/// Runs the convergence study: the benchmark at each spacing of
/// [`CONVERGENCE_POINTS_PER_WAVE`] and at the reference spacing, the same
/// scheme and tolerance.
pub fn convergence(
    law: FrictionLawName,
    scheme: IntegrationMethod,
    duration_s: f64,
    pressure: LayerPressure,
    progress: &mut dyn FnMut(u32),
) -> Result<ConvergenceStudy, String> {
    let layer = |per_wave| LayerSetting {
        points_per_wave: Some(per_wave),
        pressure,
    };
    let mut runs = Vec::new();
    for per_wave in CONVERGENCE_POINTS_PER_WAVE {
        progress(per_wave);
        runs.push((
            per_wave,
            run_with_points(law, scheme, duration_s, None, layer(per_wave))?,
        ));
    }
    progress(CONVERGENCE_REFERENCE_POINTS_PER_WAVE);
    let reference = run_with_points(
        law,
        scheme,
        duration_s,
        None,
        layer(CONVERGENCE_REFERENCE_POINTS_PER_WAVE),
    )?;
    Ok(ConvergenceStudy { runs, reference })
}

/// The targets table: each measured value, its target, met or MISSED
/// (`-` where `usm bench` does not measure it and names what does).
pub fn targets_table(lines: &[TargetLine]) -> String {
    let width = lines.iter().map(|l| l.name.len()).max().unwrap_or(0);
    let mut out = String::from("targets\n");
    for l in lines {
        let verdict = match l.met {
            Some(true) => "met",
            Some(false) => "MISSED",
            None => "-",
        };
        out += &format!(
            "  {:width$}  {:7}  {}  (target {})\n",
            l.name, verdict, l.measured, l.target
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run of one wall second with 1,000 timed layer evaluations whose
    /// stages sum to `rhs_us` each.
    fn bench_run(ms_per_s: f64, torque_nm: f64, balance: f64, rhs_us: f64) -> BenchRun {
        let mut rhs_profile = crate::sim::profile::RhsProfile {
            enabled: true,
            evaluations: 1000,
            ..Default::default()
        };
        rhs_profile.stage_s[0] = 1000.0 * rhs_us * 1e-6;
        BenchRun {
            scheme: IntegrationMethod::Dopri5,
            summary: RunSummary {
                simulated_s: 1e-3 * ms_per_s,
                wall_s: 1.0,
                energy_balance_residual: balance,
                rhs_evaluations: 1000,
                rhs_profile,
                ..Default::default()
            },
            mean_torque_nm: torque_nm,
            mean_operating_amplitude_m: 3e-6,
            mean_current_amplitude_a: 0.15,
        }
    }

    #[test]
    fn each_target_is_met_exactly_up_to_its_bound() {
        let reference = bench_run(0.05, -0.25, 1e-10, 90.0);
        // 2.0 ms/s, torque off by 1e-3 of the reference, balance 1e-7, a
        // 30 us rhs: all met.
        let good = bench_run(2.0, -0.25 * (1.0 + 1e-3), -1e-7, 30.0);
        let lines = law_lines("smoothed", TARGET_SMOOTHED_MS_PER_S, &reference, &good);
        assert_eq!(lines.len(), 4);
        assert!(
            lines.iter().all(|l| l.met == Some(true)),
            "{:?}",
            lines.iter().map(|l| &l.measured).collect::<Vec<_>>()
        );
        assert!((largest_deviation(&reference, &good) - 1e-3).abs() < 1e-12);
        // Each just past its bound: all missed.
        let bad = bench_run(1.99, -0.25 * (1.0 + 2.1e-3), 1.1e-6, 30.1);
        let lines = law_lines("smoothed", TARGET_SMOOTHED_MS_PER_S, &reference, &bad);
        assert!(lines.iter().all(|l| l.met == Some(false)));
        let table = targets_table(&lines);
        assert_eq!(table.matches("MISSED").count(), 4, "{table}");
    }

    /// A study whose torque is `T* + C h^order` in the spacing `h`.
    fn study_of_order(order: i32) -> ConvergenceStudy {
        let torque = |per_wave: u32| -0.25 + 0.5 * (1.0 / per_wave as f64).powi(order);
        ConvergenceStudy {
            runs: CONVERGENCE_POINTS_PER_WAVE
                .iter()
                .map(|&n| (n, bench_run(1.0, torque(n), 1e-8, 20.0)))
                .collect(),
            reference: bench_run(
                1.0,
                torque(CONVERGENCE_REFERENCE_POINTS_PER_WAVE),
                1e-8,
                20.0,
            ),
        }
    }

    #[test]
    fn convergence_ratios_tell_second_from_first_order() {
        // Second order: e_k = C (h_k^2 - h_ref^2), h_ref = h_32 / 32, so 32 -> 64
        // gives (1 - 1/1024) / (1/4 - 1/1024) and 64 -> 128 (1/4 - 1/1024) / (1/16 - 1/1024).
        let second = study_of_order(2);
        let ratios = second.ratios();
        let want = [
            (1.0 - 1.0 / 1024.0) / (0.25 - 1.0 / 1024.0),
            (0.25 - 1.0 / 1024.0) / (1.0 / 16.0 - 1.0 / 1024.0),
        ];
        for (r, w) in ratios.iter().zip(want) {
            assert!((r - w).abs() < 1e-9 * w, "{r} vs {w}");
        }
        assert_eq!(second.target_line().met, Some(true));
        // First order: (1 - 1/32) / (1/2 - 1/32) = 2.07 and (1/2 - 1/32) / (1/4 - 1/32) = 2.14: missed.
        let first = study_of_order(1);
        assert!(first.ratios().iter().all(|&r| r < 2.3));
        assert_eq!(first.target_line().met, Some(false));
        assert!(first.to_text().contains("(reference)"));
    }
}
