//! Integrator tests against analytic solutions, using only the public API.

use std::f64::consts::PI;

use usm::integrate::{
    DenseStep, Direction, EventAction, EventReport, IntegrateError, Integrator, Method,
    NonFiniteKind, Observer, OdeSystem, Settings, Stats, Tolerance,
};

// ---------------------------------------------------------------- helpers

/// (time, fired indices, state before, state after)
type EventRecord = (f64, Vec<usize>, Vec<f64>, Vec<f64>);

/// Observer that records samples, events and dense-output checks.
#[derive(Default)]
struct Recorder {
    samples: Vec<(f64, Vec<f64>)>,
    events: Vec<EventRecord>,
    record_steps: bool,
    /// (t_start, t_end, state at t_end, state at midpoint)
    steps: Vec<(f64, f64, Vec<f64>, Vec<f64>)>,
}

impl Observer for Recorder {
    fn on_sample(&mut self, t: f64, y: &[f64]) {
        self.samples.push((t, y.to_vec()));
    }
    fn on_event(&mut self, e: &EventReport<'_>) {
        self.events.push((
            e.t,
            e.fired.to_vec(),
            e.state_before.to_vec(),
            e.state_after.to_vec(),
        ));
    }
    fn wants_steps(&self) -> bool {
        self.record_steps
    }
    fn on_step(&mut self, step: &DenseStep<'_>) {
        let mut end = vec![0.0; 2];
        let mut mid = vec![0.0; 2];
        step.eval(step.t_end(), &mut end);
        step.eval(0.5 * (step.t_start() + step.t_end()), &mut mid);
        self.steps.push((step.t_start(), step.t_end(), end, mid));
    }
}

fn settings(method: Method, tol: f64) -> Settings {
    Settings::new(method).with_tolerances(tol, tol)
}

// ---------------------------------------------------------------- harmonic oscillator

/// x'' = -x; optional event g = x.
struct Oscillator {
    direction: Direction,
    with_event: bool,
    stop_at_event: bool,
    project_on_surface: bool,
}

impl Oscillator {
    fn plain() -> Self {
        Oscillator {
            direction: Direction::Either,
            with_event: false,
            stop_at_event: false,
            project_on_surface: false,
        }
    }
    fn crossing(direction: Direction) -> Self {
        Oscillator {
            direction,
            with_event: true,
            ..Oscillator::plain()
        }
    }
}

impl OdeSystem for Oscillator {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) {
        dydt[0] = y[1];
        dydt[1] = -y[0];
    }
    fn event_count(&self) -> usize {
        usize::from(self.with_event)
    }
    fn events(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        g[0] = y[0];
    }
    fn event_direction(&self, _i: usize) -> Direction {
        self.direction
    }
    fn handle_event(&mut self, _t: f64, y: &mut [f64], _fired: &[usize]) -> EventAction {
        if self.project_on_surface {
            y[0] = 0.0;
        }
        if self.stop_at_event {
            EventAction::Stop
        } else {
            EventAction::Continue
        }
    }
}

fn check_oscillator(method: Method, tol: f64, state_tol: f64, dense_tol: f64) -> Stats {
    let t_end = 20.0 * PI; // 10 periods
    let mut integrator = Integrator::new(settings(method, tol).with_sampling_interval(0.0, 0.01));
    let mut rec = Recorder {
        record_steps: true,
        ..Recorder::default()
    };
    let stats = integrator
        .integrate(&mut Oscillator::plain(), 0.0, &[1.0, 0.0], t_end, &mut rec)
        .unwrap();
    assert_eq!(stats.t_final, t_end);
    let y = integrator.state();
    assert!(
        (y[0] - 1.0).abs() < state_tol && y[1].abs() < state_tol,
        "{y:?}"
    );

    assert!(rec.steps.len() as u64 == stats.accepted_steps);
    let mut worst_end: f64 = 0.0;
    let mut worst_mid: f64 = 0.0;
    for (t0, t1, end, mid) in &rec.steps {
        worst_end = worst_end.max((end[0] - t1.cos()).abs().max((end[1] + t1.sin()).abs()));
        let tm = 0.5 * (t0 + t1);
        worst_mid = worst_mid.max((mid[0] - tm.cos()).abs().max((mid[1] + tm.sin()).abs()));
    }
    assert!(worst_end < state_tol, "step-end error {worst_end:e}");
    assert!(worst_mid < dense_tol, "midpoint dense error {worst_mid:e}");

    // Samples: every grid point once, from the dense output.
    let expected_samples = (t_end / 0.01).floor() as usize + 1;
    assert_eq!(rec.samples.len(), expected_samples);
    let mut worst_sample: f64 = 0.0;
    for (k, (t, y)) in rec.samples.iter().enumerate() {
        assert_eq!(*t, k as f64 * 0.01);
        worst_sample = worst_sample.max((y[0] - t.cos()).abs().max((y[1] + t.sin()).abs()));
    }
    assert!(worst_sample < dense_tol, "sample error {worst_sample:e}");
    stats
}

#[test]
fn harmonic_oscillator_dopri5_matches_cos_sin() {
    let stats = check_oscillator(Method::Dopri5, 1e-10, 1e-8, 1e-7);
    assert!(stats.rejected_steps < stats.accepted_steps / 10);
    // 6 evaluations per step (FSAL) + start + initial-step guess + the
    // first-stage evaluation of each rejected attempt is reused.
    assert_eq!(
        stats.rhs_evaluations,
        6 * (stats.accepted_steps + stats.rejected_steps) + 2
    );
}

#[test]
fn harmonic_oscillator_dop853_matches_cos_sin() {
    let stats = check_oscillator(Method::Dop853, 1e-10, 1e-8, 1e-7);
    // 11 new stages + FSAL + 3 dense stages per accepted step.
    assert_eq!(
        stats.rhs_evaluations,
        15 * stats.accepted_steps + 11 * stats.rejected_steps + 2
    );
}

// ---------------------------------------------------------------- dry friction

#[derive(Clone, Copy, Debug, PartialEq)]
enum FrictionMode {
    SlipPositive,
    SlipNegative,
    Stick,
}

/// x'' + x + F sign(x') = 0 with stick when x' = 0 and |x| <= F.
struct DryFriction {
    force: f64,
    mode: FrictionMode,
}

impl OdeSystem for DryFriction {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) {
        match self.mode {
            FrictionMode::SlipPositive => {
                dydt[0] = y[1];
                dydt[1] = -y[0] - self.force;
            }
            FrictionMode::SlipNegative => {
                dydt[0] = y[1];
                dydt[1] = -y[0] + self.force;
            }
            FrictionMode::Stick => {
                dydt[0] = 0.0;
                dydt[1] = 0.0;
            }
        }
    }
    fn event_count(&self) -> usize {
        1
    }
    fn events(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        g[0] = match self.mode {
            FrictionMode::Stick => 1.0,
            _ => y[1],
        };
    }
    fn event_direction(&self, _i: usize) -> Direction {
        match self.mode {
            FrictionMode::SlipPositive => Direction::Falling,
            FrictionMode::SlipNegative => Direction::Rising,
            FrictionMode::Stick => Direction::Either,
        }
    }
    fn handle_event(&mut self, _t: f64, y: &mut [f64], _fired: &[usize]) -> EventAction {
        y[1] = 0.0;
        self.mode = if y[0].abs() <= self.force {
            FrictionMode::Stick
        } else if y[0] > 0.0 {
            FrictionMode::SlipNegative
        } else {
            FrictionMode::SlipPositive
        };
        EventAction::Continue
    }
}

fn check_dry_friction(method: Method) {
    // Half circles about x = -1 (v > 0) and x = +1 (v < 0): the first ends
    // at t1 = atan(6/13) with x = sqrt(205) - 1, every later one takes pi and
    // loses 2 in amplitude; the 8th ends at |x| = 15 - sqrt(205) <= 1: stick.
    let t1 = (6.0f64 / 13.0).atan();
    let amplitude = 205f64.sqrt();
    let mut system = DryFriction {
        force: 1.0,
        mode: FrictionMode::SlipPositive,
    };
    let mut integrator = Integrator::new(settings(method, 1e-12));
    let mut rec = Recorder::default();
    let stats = integrator
        .integrate(&mut system, 0.0, &[12.0, 6.0], 40.0, &mut rec)
        .unwrap();
    assert_eq!(rec.events.len(), 8);
    assert_eq!(stats.events, vec![8]);
    for (k, (t, fired, before, _after)) in rec.events.iter().enumerate() {
        let t_expected = t1 + k as f64 * PI;
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        let x_expected = sign * (amplitude - 1.0 - 2.0 * k as f64);
        assert_eq!(fired, &vec![0]);
        assert!((t - t_expected).abs() < 1e-8, "event {k}: t = {t}");
        assert!(
            (before[0] - x_expected).abs() < 1e-8,
            "event {k}: x = {}",
            before[0]
        );
    }
    let (t_stick, _, before, _) = &rec.events[7];
    assert!((t_stick - (t1 + 7.0 * PI)).abs() < 1e-8);
    assert!((before[0] - 0.682178936724).abs() < 1e-8);
    assert_eq!(system.mode, FrictionMode::Stick);
    let y = integrator.state();
    assert!((y[0] - 0.682178936724).abs() < 1e-8);
    assert_eq!(y[1], 0.0);
}

#[test]
fn dry_friction_sticks_after_eight_half_cycles_dopri5() {
    check_dry_friction(Method::Dopri5);
}

#[test]
fn dry_friction_sticks_after_eight_half_cycles_dop853() {
    check_dry_friction(Method::Dop853);
}

// ---------------------------------------------------------------- belt

#[derive(Clone, Copy, Debug, PartialEq)]
enum BeltMode {
    Stick,
    /// v < belt speed: kinetic friction pushes forward.
    SlipSlower,
    /// v > belt speed: kinetic friction pushes backward.
    SlipFaster,
}

const BELT_SPEED: f64 = 0.2;
const STATIC_FORCE: f64 = 1.0;
const KINETIC_FORCE: f64 = 0.8;
const EVENT_VELOCITY_MATCH: usize = 0;
const EVENT_STICK_LIMIT: usize = 1;
const EVENT_PEAK: usize = 2;

/// m = k = 1 on a belt; events: relative velocity zero, static limit, and
/// v falling through 0 (position peak, measurement only).
struct Belt {
    mode: BeltMode,
}

impl OdeSystem for Belt {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) {
        match self.mode {
            BeltMode::Stick => {
                dydt[0] = BELT_SPEED;
                dydt[1] = 0.0;
            }
            BeltMode::SlipSlower => {
                dydt[0] = y[1];
                dydt[1] = -y[0] + KINETIC_FORCE;
            }
            BeltMode::SlipFaster => {
                dydt[0] = y[1];
                dydt[1] = -y[0] - KINETIC_FORCE;
            }
        }
    }
    fn event_count(&self) -> usize {
        3
    }
    fn events(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        let stick = self.mode == BeltMode::Stick;
        g[EVENT_VELOCITY_MATCH] = if stick { 1.0 } else { y[1] - BELT_SPEED };
        g[EVENT_STICK_LIMIT] = if stick {
            STATIC_FORCE - y[0].abs()
        } else {
            1.0
        };
        g[EVENT_PEAK] = y[1];
    }
    fn event_direction(&self, i: usize) -> Direction {
        match (i, self.mode) {
            (EVENT_VELOCITY_MATCH, BeltMode::SlipSlower) => Direction::Rising,
            (EVENT_VELOCITY_MATCH, _) => Direction::Falling,
            _ => Direction::Falling,
        }
    }
    fn handle_event(&mut self, _t: f64, y: &mut [f64], fired: &[usize]) -> EventAction {
        if fired.contains(&EVENT_VELOCITY_MATCH) || fired.contains(&EVENT_STICK_LIMIT) {
            y[1] = BELT_SPEED;
            self.mode = if y[0].abs() < STATIC_FORCE && fired.contains(&EVENT_VELOCITY_MATCH) {
                BeltMode::Stick
            } else if y[0] > 0.0 {
                BeltMode::SlipSlower
            } else {
                BeltMode::SlipFaster
            };
        }
        EventAction::Continue
    }
}

#[derive(Default)]
struct BeltLog {
    slip_starts: Vec<f64>,
    stick_starts: Vec<(f64, f64)>,
    peaks: Vec<f64>,
    samples: Vec<(f64, f64, f64)>,
}

impl Observer for BeltLog {
    fn on_sample(&mut self, t: f64, y: &[f64]) {
        self.samples.push((t, y[0], y[1]));
    }
    fn on_event(&mut self, e: &EventReport<'_>) {
        if e.fired.contains(&EVENT_STICK_LIMIT) {
            self.slip_starts.push(e.t);
        }
        if e.fired.contains(&EVENT_VELOCITY_MATCH) {
            self.stick_starts.push((e.t, e.state_before[0]));
        }
        if e.fired.contains(&EVENT_PEAK) {
            self.peaks.push(e.state_before[0]);
        }
    }
}

fn run_belt(method: Method) -> (BeltLog, Stats) {
    let mut system = Belt {
        mode: BeltMode::SlipSlower,
    };
    let mut integrator = Integrator::new(settings(method, 1e-12).with_sampling_interval(0.0, 0.05));
    let mut log = BeltLog::default();
    let stats = integrator
        .integrate(&mut system, 0.0, &[0.0, 0.0], 40.0, &mut log)
        .unwrap();
    (log, stats)
}

#[test]
fn belt_settles_on_the_analytic_stick_slip_orbit() {
    // From rest: slip on a circle of radius 0.8 about the kinetic equilibrium
    // x = 0.8 until v = 0.2, i.e. t = asin(1/4), x = 0.8 - 0.2 sqrt(15); stick
    // there. Stick (v = 0.2) until the spring force reaches the static limit
    // at x = 1. Slip then starts at (1, 0.2): a circle of radius sqrt(0.08)
    // about x = 0.8; v is back at 0.2 after 3 pi / 2 at x = 0.6 (|x| < 1:
    // stick), and sticking from 0.6 to 1 takes 2. Period 2 + 3 pi / 2; the
    // amplitude about the kinetic equilibrium (peak x - 0.8) is sqrt(0.08).
    for method in [Method::Dopri5, Method::Dop853] {
        let (log, stats) = run_belt(method);
        let (t_first, x_first) = log.stick_starts[0];
        assert!((t_first - 0.25f64.asin()).abs() < 1e-8);
        assert!((x_first - (0.8 - 0.2 * 15f64.sqrt())).abs() < 1e-8);
        let first_slip = (1.0 - x_first) / BELT_SPEED + t_first;
        assert!((log.slip_starts[0] - first_slip).abs() < 1e-8);

        let period = 2.0 + 1.5 * PI;
        assert!(log.slip_starts.len() >= 5);
        for w in log.slip_starts.windows(2) {
            assert!(
                (w[1] - w[0] - period).abs() < 1e-8,
                "period {}",
                w[1] - w[0]
            );
        }
        for &(_, x) in &log.stick_starts[1..] {
            assert!((x - 0.6).abs() < 1e-8, "stick start {x}");
        }
        // Peaks: the transient one (0.8 + 0.8 would need v = 0 in slip; it
        // never happens before the first stick), then one per cycle.
        assert_eq!(log.peaks.len(), log.slip_starts.len());
        for &x in &log.peaks {
            assert!((x - 0.8 - 0.08f64.sqrt()).abs() < 1e-8, "peak {x}");
        }
        // On the orbit the slip phase stays on its circle (dense samples).
        for &(t, x, v) in &log.samples {
            let in_slip = log
                .slip_starts
                .iter()
                .any(|&s| t > s + 1e-6 && t < s + 1.5 * PI - 1e-6);
            if in_slip {
                let radius = ((x - 0.8).powi(2) + v * v).sqrt();
                assert!(
                    (radius - 0.08f64.sqrt()).abs() < 1e-8,
                    "radius {radius} at {t}"
                );
            }
        }
        assert_eq!(
            stats.events[EVENT_STICK_LIMIT] as usize,
            log.slip_starts.len()
        );
    }
}

#[test]
fn runs_are_bit_identical() {
    let (a, sa) = run_belt(Method::Dopri5);
    let (b, sb) = run_belt(Method::Dopri5);
    assert_eq!(sa, sb);
    assert_eq!(a.samples.len(), b.samples.len());
    for (p, q) in a.samples.iter().zip(&b.samples) {
        assert_eq!(p.1.to_bits(), q.1.to_bits());
        assert_eq!(p.2.to_bits(), q.2.to_bits());
    }
    assert_eq!(a.slip_starts, b.slip_starts);
}

// ---------------------------------------------------------------- roots inside one step

/// y' = 1 (so y = t and every step is exact) with a chosen event function of y.
struct Clock {
    event: fn(f64) -> f64,
    direction: Direction,
}

impl OdeSystem for Clock {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, _y: &[f64], dydt: &mut [f64]) {
        dydt[0] = 1.0;
    }
    fn event_count(&self) -> usize {
        1
    }
    fn events(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        g[0] = (self.event)(y[0]);
    }
    fn event_direction(&self, _i: usize) -> Direction {
        self.direction
    }
}

fn large_step_settings(subintervals: usize) -> Settings {
    let mut s = settings(Method::Dopri5, 1e-10);
    s.h_init = Some(1.0);
    s.h_max = 1.0;
    s.event_subintervals = subintervals;
    s
}

fn clock_events(
    event: fn(f64) -> f64,
    direction: Direction,
    settings: Settings,
    t_end: f64,
) -> Vec<f64> {
    let mut rec = Recorder::default();
    let mut integrator = Integrator::new(settings);
    let mut system = Clock { event, direction };
    integrator
        .integrate(&mut system, 0.0, &[0.0], t_end, &mut rec)
        .unwrap();
    rec.events.iter().map(|e| e.0).collect()
}

#[test]
fn two_roots_inside_one_step_are_both_found() {
    // g > 0 at both ends of the first step [0, 1]; the roots sit in different
    // sub-intervals of it.
    let parabola = |y: f64| (y - 0.3) * (y - 0.6);
    let times = clock_events(parabola, Direction::Either, large_step_settings(4), 2.0);
    assert_eq!(times.len(), 2);
    assert!((times[0] - 0.3).abs() < 1e-10);
    assert!((times[1] - 0.6).abs() < 1e-10);

    // Only the rising root, found inside the very first step.
    let times = clock_events(parabola, Direction::Rising, large_step_settings(4), 2.0);
    assert_eq!(times.len(), 1);
    assert!((times[0] - 0.6).abs() < 1e-10);

    // Checking the step ends only would miss both.
    let times = clock_events(parabola, Direction::Either, large_step_settings(1), 2.0);
    assert!(times.is_empty());
}

#[test]
fn high_frequency_sine_roots_with_forced_large_steps() {
    // Roots every pi/20 = 0.157; steps of 1 with 16 sub-intervals of 0.0625.
    let sine = |y: f64| (20.0 * y).sin();
    let times = clock_events(sine, Direction::Either, large_step_settings(16), 10.0);
    assert_eq!(times.len(), 63);
    for (k, t) in times.iter().enumerate() {
        let expected = (k + 1) as f64 * PI / 20.0;
        assert!((t - expected).abs() < 1e-10, "root {k}: {t} vs {expected}");
    }
}

// ---------------------------------------------------------------- restart on a surface

fn oscillator_event_times(system: &mut Oscillator, t0: f64, y0: &[f64], t_end: f64) -> Vec<f64> {
    let mut rec = Recorder::default();
    let mut integrator = Integrator::new(settings(Method::Dopri5, 1e-11));
    let stats = integrator
        .integrate(system, t0, y0, t_end, &mut rec)
        .unwrap();
    assert_eq!(stats.total_events() as usize, rec.events.len());
    rec.events.iter().map(|e| e.0).collect()
}

#[test]
fn restart_on_switching_surface_does_not_retrigger() {
    // x = sin t starts exactly on the surface x = 0.
    let times = oscillator_event_times(
        &mut Oscillator::crossing(Direction::Either),
        0.0,
        &[0.0, 1.0],
        10.0,
    );
    assert_eq!(times.len(), 3);
    for (k, t) in times.iter().enumerate() {
        assert!((t - (k + 1) as f64 * PI).abs() < 1e-9);
    }

    // Numerically zero but on the "wrong" side: sin(pi) = 1.2e-16 > 0 while
    // x is decreasing, so it crosses 1e-16 after the start. Must not fire.
    let times = oscillator_event_times(
        &mut Oscillator::crossing(Direction::Either),
        PI,
        &[PI.sin(), PI.cos()],
        PI + 10.0,
    );
    assert_eq!(times.len(), 3);
    for (k, t) in times.iter().enumerate() {
        assert!((t - (k + 2) as f64 * PI).abs() < 1e-9);
    }

    // Restarting after every event exactly on the surface (handler projects
    // x = 0) still gives one firing per crossing.
    let mut system = Oscillator {
        project_on_surface: true,
        ..Oscillator::crossing(Direction::Either)
    };
    let times = oscillator_event_times(&mut system, 0.0, &[0.0, 1.0], 10.0);
    assert_eq!(times.len(), 3);
}

#[test]
fn continuation_keeps_a_crossing_just_after_the_boundary() {
    // Segment boundary 1e-13 before the root y = 1: the second call is a
    // continuation, so the crossing still fires exactly once (a restart there
    // would treat it as the start point's own root).
    let mut system = Clock {
        event: |y| y - 1.0,
        direction: Direction::Either,
    };
    let mut integrator = Integrator::new(settings(Method::Dopri5, 1e-10));
    let mut rec = Recorder::default();
    let boundary = 1.0 - 1e-13;
    integrator
        .integrate(&mut system, 0.0, &[0.0], boundary, &mut rec)
        .unwrap();
    assert!(rec.events.is_empty());
    let stats = integrator.continue_to(&mut system, 2.0, &mut rec).unwrap();
    assert_eq!(stats.events, vec![1]);
    assert_eq!(rec.events.len(), 1);
    assert!((rec.events[0].0 - 1.0).abs() < 1e-12);
    assert_eq!(integrator.total_stats().events, vec![1]);
}

// ---------------------------------------------------------------- directions and stop

#[test]
fn direction_filter_selects_crossings() {
    // x = sin t on [0.5, 10]: falling zeros at pi, 3 pi; rising at 2 pi.
    let y0 = [0.5f64.sin(), 0.5f64.cos()];
    let rising =
        oscillator_event_times(&mut Oscillator::crossing(Direction::Rising), 0.5, &y0, 10.0);
    assert_eq!(rising.len(), 1);
    assert!((rising[0] - 2.0 * PI).abs() < 1e-9);
    let falling = oscillator_event_times(
        &mut Oscillator::crossing(Direction::Falling),
        0.5,
        &y0,
        10.0,
    );
    assert_eq!(falling.len(), 2);
    assert!((falling[0] - PI).abs() < 1e-9);
    assert!((falling[1] - 3.0 * PI).abs() < 1e-9);
}

#[test]
fn stop_action_halts_at_the_event_and_can_continue() {
    let mut system = Oscillator {
        stop_at_event: true,
        ..Oscillator::crossing(Direction::Either)
    };
    let mut integrator =
        Integrator::new(settings(Method::Dopri5, 1e-11).with_sampling_interval(0.0, 0.5));
    let mut rec = Recorder::default();
    let stats = integrator
        .integrate(&mut system, 0.0, &[0.0, 1.0], 10.0, &mut rec)
        .unwrap();
    assert!(stats.stopped_by_event);
    assert!((stats.t_final - PI).abs() < 1e-10);
    assert_eq!(integrator.time(), stats.t_final);
    assert!(integrator.state()[0].abs() < 1e-9);
    // Samples stop at the event: 0, 0.5, ..., 3.0.
    assert_eq!(rec.samples.len(), 7);

    // Continuing from the stop point does not re-fire the same crossing.
    let y = integrator.state().to_vec();
    let t = integrator.time();
    let stats = integrator
        .integrate(&mut system, t, &y, 10.0, &mut rec)
        .unwrap();
    assert!(stats.stopped_by_event);
    assert!((stats.t_final - 2.0 * PI).abs() < 1e-9);
    // No sample repeated or skipped across the calls.
    let times: Vec<f64> = rec.samples.iter().map(|s| s.0).collect();
    assert_eq!(times.len(), 13);
    for (k, t) in times.iter().enumerate() {
        assert_eq!(*t, k as f64 * 0.5);
    }
}

// ---------------------------------------------------------------- errors

struct BlowUp;

impl OdeSystem for BlowUp {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) {
        dydt[0] = y[0] * y[0];
    }
}

#[test]
fn finite_time_blow_up_is_reported_with_its_time() {
    for method in [Method::Dopri5, Method::Dop853] {
        let mut integrator = Integrator::new(settings(method, 1e-8));
        let err = integrator
            .integrate(&mut BlowUp, 0.0, &[1.0], 2.0, &mut ())
            .unwrap_err();
        assert!(
            matches!(
                err,
                IntegrateError::StepSizeUnderflow { .. } | IntegrateError::NonFinite { .. }
            ),
            "{err:?}"
        );
        let t = err.time();
        assert!((t - 1.0).abs() < 1e-3, "t = {t}");
        let message = err.to_string();
        assert!(message.contains(&format!("t = {t}")), "{message}");
        assert!(
            message.contains("step size underflow") || message.contains("non-finite"),
            "{message}"
        );
        // The last good state is kept (finite, far up the blow-up).
        assert_eq!(integrator.time(), t);
        let y = integrator.state()[0];
        assert!(y.is_finite() && y > 1e6, "y = {y}");
    }
}

/// y' = 1, but the rhs returns NaN for t >= 0.5.
struct NanAfterHalf;

impl OdeSystem for NanAfterHalf {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, _y: &[f64], dydt: &mut [f64]) {
        dydt[0] = if t >= 0.5 { f64::NAN } else { 1.0 };
    }
}

#[test]
fn nan_derivative_is_reported() {
    let mut integrator = Integrator::new(settings(Method::Dopri5, 1e-8));
    let err = integrator
        .integrate(&mut NanAfterHalf, 0.0, &[0.0], 1.0, &mut ())
        .unwrap_err();
    assert!(
        matches!(
            err,
            IntegrateError::NonFinite {
                what: NonFiniteKind::Derivative,
                ..
            }
        ),
        "{err:?}"
    );
    assert!((err.time() - 0.5).abs() < 1e-6, "{err}");
    assert!(err.to_string().contains("non-finite"));
    assert!((integrator.state()[0] - err.time()).abs() < 1e-12);
}

#[test]
fn max_steps_and_invalid_input_are_errors() {
    let mut s = settings(Method::Dopri5, 1e-10);
    s.max_steps = 10;
    let mut integrator = Integrator::new(s);
    let err = integrator
        .integrate(&mut Oscillator::plain(), 0.0, &[1.0, 0.0], 100.0, &mut ())
        .unwrap_err();
    assert!(matches!(
        err,
        IntegrateError::MaxStepsExceeded { max_steps: 10, .. }
    ));
    assert!(err.time() > 0.0);
    assert_eq!(
        integrator.last_stats().accepted_steps + integrator.last_stats().rejected_steps,
        10
    );

    let mut integrator = Integrator::new(Settings::default());
    let err = integrator
        .integrate(&mut Oscillator::plain(), 0.0, &[1.0], 1.0, &mut ())
        .unwrap_err();
    assert!(matches!(err, IntegrateError::InvalidInput { .. }));

    let s = Settings {
        atol: Tolerance::PerComponent(vec![1e-9]),
        ..Settings::default()
    };
    let err = Integrator::new(s)
        .integrate(&mut Oscillator::plain(), 0.0, &[1.0, 0.0], 1.0, &mut ())
        .unwrap_err();
    assert!(err.to_string().contains("atol"), "{err}");
}

#[test]
fn per_component_tolerances_and_segments() {
    let mut s = Settings::new(Method::Dopri5).with_sampling_interval(0.0, 0.25);
    s.rtol = Tolerance::PerComponent(vec![1e-10, 1e-10]);
    s.atol = Tolerance::PerComponent(vec![1e-10, 1e-12]);
    let mut integrator = Integrator::new(s);
    let mut rec = Recorder::default();
    let mut y = vec![1.0, 0.0];
    let mut t = 0.0;
    for segment in 1..=8 {
        let t_end = segment as f64 * 1.0;
        integrator
            .integrate(&mut Oscillator::plain(), t, &y, t_end, &mut rec)
            .unwrap();
        t = integrator.time();
        y = integrator.state().to_vec();
        assert_eq!(t, t_end);
    }
    assert!((y[0] - 8f64.cos()).abs() < 1e-8);
    assert!((y[1] + 8f64.sin()).abs() < 1e-8);
    // 0, 0.25, ..., 8: each once.
    assert_eq!(rec.samples.len(), 33);
    for (k, (ts, ys)) in rec.samples.iter().enumerate() {
        assert_eq!(*ts, k as f64 * 0.25);
        assert!((ys[0] - ts.cos()).abs() < 1e-7);
    }
    assert!(integrator.step_size().unwrap() > 0.01);
}

/// y' = 1 with three event functions: two with roots 1e-14 apart at y = 0.5
/// (the same time within the event tolerance) and one at y = 0.7.
struct ThreeSwitches;

impl OdeSystem for ThreeSwitches {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, _y: &[f64], dydt: &mut [f64]) {
        dydt[0] = 1.0;
    }
    fn event_count(&self) -> usize {
        3
    }
    fn events(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        g[0] = 2.0 * (y[0] - 0.5 - 1e-14);
        g[1] = y[0] - 0.5;
        g[2] = 0.7 - y[0];
    }
}

#[test]
fn simultaneous_events_fire_together() {
    let mut rec = Recorder::default();
    let mut integrator = Integrator::new(settings(Method::Dopri5, 1e-10));
    let stats = integrator
        .integrate(&mut ThreeSwitches, 0.0, &[0.0], 1.0, &mut rec)
        .unwrap();
    assert_eq!(rec.events.len(), 2);
    assert_eq!(rec.events[0].1, vec![0, 1]);
    assert!((rec.events[0].0 - 0.5).abs() < 1e-12);
    assert_eq!(rec.events[1].1, vec![2]);
    assert!((rec.events[1].0 - 0.7).abs() < 1e-12);
    assert_eq!(stats.events, vec![1, 1, 1]);
}

// ---------------------------------------------------------------- signature changes

/// Harmonic oscillator x'' = -x, x(0) = 0, x'(0) = 1 (so x = sin t) with the
/// discrete signature floor(4 x + 4): it changes where sin t = k/4, at
/// t = asin(k/4) (+ periods), located by bisection without an event function.
struct Staircase {
    signature_calls: u64,
}

impl OdeSystem for Staircase {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) {
        dydt[0] = y[1];
        dydt[1] = -y[0];
    }
    fn has_signature(&self) -> bool {
        true
    }
    fn signature(&mut self, _t: f64, y: &[f64]) -> u64 {
        self.signature_calls += 1;
        (4.0 * y[0] + 4.0).floor() as u64
    }
}

#[derive(Default)]
struct Changes(Vec<(f64, f64, u64, u64, f64)>);

impl Observer for Changes {
    fn on_signature_change(&mut self, c: &usm::integrate::SignatureChange<'_>) {
        self.0
            .push((c.t_before, c.t, c.before, c.after, c.state_after[0]));
    }
}

#[test]
fn signature_changes_are_located_by_bisection() {
    for method in [Method::Dopri5, Method::Dop853] {
        let mut sys = Staircase { signature_calls: 0 };
        let mut integ = Integrator::new(settings(method, 1e-12));
        let mut obs = Changes::default();
        let stats = integ
            .integrate(&mut sys, 0.0, &[0.0, 1.0], 3.0, &mut obs)
            .unwrap();
        // Over [0, 3] sin t rises through 1/4, 2/4, 3/4, peaks at 1 (4 sin t
        // = 4 is not reached between floating-point checks) and falls back: 6 changes.
        let want: Vec<f64> = [0.25_f64, 0.5, 0.75]
            .iter()
            .map(|v| v.asin())
            .chain([0.75_f64, 0.5, 0.25].iter().map(|v| PI - v.asin()))
            .collect();
        assert_eq!(obs.0.len(), want.len(), "{method:?}: {:?}", obs.0);
        assert_eq!(stats.signature_changes, want.len() as u64);
        for (c, w) in obs.0.iter().zip(&want) {
            let (lo, hi, before, after, x) = *c;
            // Bracket width: the event tolerance 1e-12 * (|t| + |h|).
            assert!(hi - lo <= 1e-11, "{method:?}: bracket {lo} {hi}");
            assert!(
                lo <= *w + 1e-10 && *w <= hi + 1e-10,
                "{method:?}: {w} not in [{lo}, {hi}]"
            );
            assert_ne!(before, after);
            // The restart state is on the new side and on the trajectory.
            assert!(
                (x - hi.sin()).abs() < 1e-10,
                "{method:?}: x {x} vs {}",
                hi.sin()
            );
        }
        // Signatures are cheap but not free: one per accepted step, plus the bisections.
        assert!(sys.signature_calls < 200 * (stats.accepted_steps + 1));
    }
}

/// A call that pauses every few accepted steps (`pause_after_accepted`) and
/// is continued takes exactly the steps of one uninterrupted call: same
/// samples, same events, the same final state to the bit, for every method
/// (the step controller's memory is carried across the pause).
#[test]
fn paused_and_continued_calls_take_the_uninterrupted_steps() {
    for method in [Method::Dopri5, Method::Dop853, Method::Ark548] {
        let run = |pause: u64| {
            let mut s = settings(method, 1e-9).with_sampling_interval(0.0, 0.37);
            s.pause_after_accepted = pause;
            let mut integ = Integrator::new(s);
            let mut sys = Oscillator::crossing(Direction::Either);
            let mut rec = Recorder::default();
            let mut stats = integ
                .integrate(&mut sys, 0.0, &[1.0, 0.0], 20.0, &mut rec)
                .unwrap();
            let mut calls = 1;
            while stats.paused {
                stats = integ.continue_to(&mut sys, 20.0, &mut rec).unwrap();
                calls += 1;
            }
            (
                integ.state().to_vec(),
                rec,
                calls,
                integ.total_stats().clone(),
            )
        };
        let (y_once, rec_once, calls_once, st_once) = run(0);
        let (y_paused, rec_paused, calls_paused, st_paused) = run(7);
        assert_eq!(calls_once, 1);
        assert!(calls_paused > 3, "{method:?}: {calls_paused} calls");
        assert_eq!(y_once, y_paused, "{method:?}");
        assert_eq!(rec_once.samples, rec_paused.samples, "{method:?}");
        assert_eq!(rec_once.events.len(), rec_paused.events.len(), "{method:?}");
        assert_eq!(
            st_once.accepted_steps, st_paused.accepted_steps,
            "{method:?}"
        );
        assert_eq!(
            st_once.rejected_steps, st_paused.rejected_steps,
            "{method:?}"
        );
    }
}
