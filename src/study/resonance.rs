//! What a resonance sweep shows: each path's peak and steepest step, the
//! jumps between the paths, and where the rotor starts and stops.

use serde::{Deserialize, Serialize};

use super::store::PointResult;
use super::{input, Protocol, Study};

/// A path of a resonance sweep, from its rows in the order swept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResonancePath {
    pub path: String,
    /// The amplitude's peak: the vertex of the parabola through the largest
    /// row and its two neighbours in frequency (the row itself at an end).
    pub peak_hz: f64,
    pub peak_amplitude_m: f64,
    /// The largest row is at an end of the range: the resonance lies
    /// beyond it and `peak_hz` is only that end.
    pub peak_at_end: bool,
    /// The step between neighbouring frequencies across which the amplitude
    /// changes most, in the path's direction, and `A(to) / A(from)`.
    pub steepest_from_hz: Option<f64>,
    pub steepest_to_hz: Option<f64>,
    pub steepest_ratio: Option<f64>,
}

/// What a resonance sweep shows: each path's peak and steepest step, and
/// the largest difference between the paths.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResonanceSummary {
    pub down: Option<ResonancePath>,
    pub up: Option<ResonancePath>,
    /// `max_f |A_up - A_down| / max(A_up, A_down)` over the frequencies of both paths.
    pub largest_relative_difference: Option<f64>,
    pub largest_at_frequency_hz: Option<f64>,
    /// The paths differ by more than [`JUMP_RELATIVE_DIFFERENCE`] somewhere:
    /// two coexisting states, so each path's steepest step is its jump.
    pub jumps: bool,
    /// The mean speed above which the rotor counts as turning (rpm).
    #[serde(default)]
    pub start_speed_rpm: f64,
    /// Every step, in the order swept, across which the rotor starts
    /// (at rest, then turning) or stops: the start and stop thresholds of
    /// seed Fig. 4.16.
    #[serde(default)]
    pub transitions: Vec<RotorTransition>,
}

/// A step of a resonance sweep across which the rotor starts or stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RotorTransition {
    pub path: String,
    /// "start" or "stop".
    pub event: String,
    pub from_hz: f64,
    pub to_hz: f64,
    /// The operating amplitude and the mean speed at both ends of the step.
    pub from_amplitude_m: f64,
    pub to_amplitude_m: f64,
    pub from_speed_rpm: f64,
    pub to_speed_rpm: f64,
}

impl RotorTransition {
    /// The amplitude bracket of the threshold: the point at rest and the
    /// point turning (low, high) as the rotor was found at them.
    pub fn at_rest_and_turning_m(&self) -> (f64, f64) {
        if self.event == "start" {
            (self.from_amplitude_m, self.to_amplitude_m)
        } else {
            (self.to_amplitude_m, self.from_amplitude_m)
        }
    }
}

/// Relative difference between the down and up paths above which a
/// resonance sweep reports jumps (a linear resonator's paths coincide once
/// settled; a quarter separates coexisting branches from settling lag).
pub const JUMP_RELATIVE_DIFFERENCE: f64 = 0.25;

/// The vertex of the parabola through three points (x, y); `None` when
/// they are collinear or the vertex lies outside their span.
pub fn parabola_vertex(p: [(f64, f64); 3]) -> Option<(f64, f64)> {
    let [(x0, y0), (x1, y1), (x2, y2)] = p;
    let d = (x0 - x1) * (x0 - x2) * (x1 - x2);
    let a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / d;
    let b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / d;
    let c = y0 - a * x0 * x0 - b * x0;
    if !(a.is_finite() && a != 0.0) {
        return None;
    }
    let xv = -b / (2.0 * a);
    let (lo, hi) = (x0.min(x1).min(x2), x0.max(x1).max(x2));
    (xv >= lo && xv <= hi).then_some((xv, a * xv * xv + b * xv + c))
}

fn frequency_of(r: &PointResult) -> f64 {
    input(&r.inputs, "frequency_hz").expect("a resonance sweep row")
}

fn resonance_path(path: &str, rows: &[&PointResult]) -> Option<ResonancePath> {
    let pts: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.path.as_deref() == Some(path))
        .filter_map(|r| Some((frequency_of(r), r.operating_amplitude_m?)))
        .filter(|(f, a)| f.is_finite() && a.is_finite())
        .collect();
    let k = (0..pts.len()).max_by(|&i, &j| pts[i].1.total_cmp(&pts[j].1))?;
    let mut by_f = pts.clone();
    by_f.sort_by(|a, b| a.0.total_cmp(&b.0));
    let kf = by_f
        .iter()
        .position(|p| *p == pts[k])
        .expect("the same points");
    let peak_at_end = kf == 0 || kf + 1 == by_f.len();
    let (peak_hz, peak_amplitude_m) = if !peak_at_end {
        parabola_vertex([by_f[kf - 1], by_f[kf], by_f[kf + 1]]).unwrap_or(by_f[kf])
    } else {
        by_f[kf]
    };
    let steepest = pts
        .windows(2)
        .filter(|w| w[0].1 > 0.0 && w[1].1 > 0.0)
        .max_by(|a, b| {
            (a[1].1 / a[0].1)
                .ln()
                .abs()
                .total_cmp(&(b[1].1 / b[0].1).ln().abs())
        });
    Some(ResonancePath {
        path: path.into(),
        peak_hz,
        peak_amplitude_m,
        peak_at_end,
        steepest_from_hz: steepest.map(|w| w[0].0),
        steepest_to_hz: steepest.map(|w| w[1].0),
        steepest_ratio: steepest.map(|w| w[1].1 / w[0].1),
    })
}

/// Where the rotor starts or stops along each path, in the order swept:
/// the steps across which `|speed|` crosses `start_speed_rpm`.
fn rotor_transitions(rows: &[&PointResult], start_speed_rpm: f64) -> Vec<RotorTransition> {
    let mut out = Vec::new();
    for path in ["down", "up"] {
        let pts: Vec<(f64, f64, f64)> = rows
            .iter()
            .filter(|r| r.path.as_deref() == Some(path))
            .filter_map(|r| Some((frequency_of(r), r.operating_amplitude_m?, r.speed_rpm?)))
            .collect();
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let turning = |p: (f64, f64, f64)| p.2.abs() > start_speed_rpm;
            if turning(a) == turning(b) {
                continue;
            }
            out.push(RotorTransition {
                path: path.into(),
                event: if turning(b) { "start" } else { "stop" }.into(),
                from_hz: a.0,
                to_hz: b.0,
                from_amplitude_m: a.1,
                to_amplitude_m: b.1,
                from_speed_rpm: a.2,
                to_speed_rpm: b.2,
            });
        }
    }
    out
}

/// A resonance sweep's peaks, steepest steps, jumps and rotor start and
/// stop from the rows of one chain that succeeded; `None` for the other
/// protocols.
pub(super) fn resonance_of(study: &Study, rows: &[PointResult]) -> Option<ResonanceSummary> {
    if study.protocol != Protocol::ResonanceSweep {
        return None;
    }
    let mut ok: Vec<&PointResult> = rows.iter().filter(|r| r.status == "ok").collect();
    ok.sort_by_key(|r| r.index);
    let amplitude = |path: &str, f: f64| {
        ok.iter()
            .find(|r| r.path.as_deref() == Some(path) && frequency_of(r) == f)
            .and_then(|r| r.operating_amplitude_m)
    };
    let mut largest: Option<(f64, f64)> = None;
    for r in ok.iter().filter(|r| r.path.as_deref() == Some("down")) {
        let f = frequency_of(r);
        let (Some(d), Some(u)) = (amplitude("down", f), amplitude("up", f)) else {
            continue;
        };
        let rel = (u - d).abs() / d.max(u);
        if rel.is_finite() && largest.is_none_or(|(x, _)| rel > x) {
            largest = Some((rel, f));
        }
    }
    Some(ResonanceSummary {
        down: resonance_path("down", &ok),
        up: resonance_path("up", &ok),
        largest_relative_difference: largest.map(|l| l.0),
        largest_at_frequency_hz: largest.map(|l| l.1),
        jumps: largest.is_some_and(|l| l.0 > JUMP_RELATIVE_DIFFERENCE),
        start_speed_rpm: study.start_speed_rpm,
        transitions: rotor_transitions(&ok, study.start_speed_rpm),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vertex of a parabola sampled at three uneven points is exact.
    #[test]
    fn parabola_vertex_of_three_samples() {
        let y = |x: f64| 2.0 - 0.5 * (x - 1.3).powi(2);
        let (xv, yv) = parabola_vertex([(0.0, y(0.0)), (1.0, y(1.0)), (2.5, y(2.5))]).unwrap();
        assert!((xv - 1.3).abs() < 1e-12 && (yv - 2.0).abs() < 1e-12);
        assert!(parabola_vertex([(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)]).is_none());
    }

    fn row(index: usize, path: &str, f: f64, a: f64, v: f64) -> PointResult {
        serde_json::from_value(serde_json::json!({
            "index": index, "key": "k", "inputs": [["preload_n", 150.0], ["frequency_hz", f]],
            "status": "ok", "path": path, "operating_amplitude_m": a, "speed_rpm": v,
        }))
        .unwrap()
    }

    /// The rotor starts on the way down where |speed| first exceeds the
    /// criterion, and stops on the way back up where it falls to it; each
    /// transition brackets the threshold with the amplitudes at both ends.
    #[test]
    fn start_and_stop_bracket_the_threshold() {
        let rows = [
            row(0, "down", 48e3, 1.0e-7, 1e-5),
            row(1, "down", 47e3, 1.5e-7, 0.1),
            row(2, "down", 46e3, 2.0e-7, 0.4),
            row(3, "down", 45e3, 3.0e-7, -5.0),
            row(4, "up", 46e3, 2.1e-7, 0.5),
            row(5, "up", 47e3, 1.4e-7, -1e-5),
            row(6, "up", 48e3, 1.0e-7, 0.0),
        ];
        let refs: Vec<&PointResult> = rows.iter().collect();
        let t = rotor_transitions(&refs, 0.1);
        assert_eq!(t.len(), 2, "{t:?}");
        // 0.1 rpm is not above 0.1 rpm: the start is the step to 46 kHz.
        assert_eq!((t[0].event.as_str(), t[0].path.as_str()), ("start", "down"));
        assert_eq!((t[0].from_hz, t[0].to_hz), (47e3, 46e3));
        assert_eq!(t[0].at_rest_and_turning_m(), (1.5e-7, 2.0e-7));
        // A reversed rotor (-5 rpm) turns too; the stop is at 46 -> 47 kHz.
        assert_eq!((t[1].event.as_str(), t[1].path.as_str()), ("stop", "up"));
        assert_eq!((t[1].from_hz, t[1].to_hz), (46e3, 47e3));
        assert_eq!(t[1].at_rest_and_turning_m(), (1.4e-7, 2.1e-7));
        assert_eq!(rotor_transitions(&refs[..2], 0.01).len(), 1);
        assert!(rotor_transitions(&refs[..2], 1.0).is_empty());
    }
}
