//! A schedule as a signal in time: the start value, then each
//! `[[schedule]]` entry's step or linear ramp (the scenario's own
//! description of the drive and load, also used to check every value it
//! reaches).

use super::{Quantity, ScheduleEntry};

/// A piecewise-linear signal built from a start value and schedule entries.
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    /// Breakpoints `(t, value)`, times increasing; constant before the first
    /// and after the last.
    points: Vec<(f64, f64)>,
}

impl Signal {
    pub fn constant(value: f64) -> Self {
        Self {
            points: vec![(0.0, value)],
        }
    }

    /// Applies the entries for `quantity` in time order.
    pub fn from_schedule(start: f64, quantity: Quantity, entries: &[ScheduleEntry]) -> Self {
        let mut s = Self::constant(start);
        let mut mine: Vec<_> = entries.iter().filter(|e| e.quantity == quantity).collect();
        mine.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        for e in mine {
            let before = s.value(e.time_s);
            s.points.retain(|p| p.0 < e.time_s);
            s.points.push((e.time_s, before));
            s.points.push((e.time_s + e.ramp_s.max(0.0), e.value));
        }
        s
    }

    pub fn value(&self, t: f64) -> f64 {
        let p = &self.points;
        if t <= p[0].0 {
            return p[0].1;
        }
        for w in p.windows(2) {
            let ((t0, v0), (t1, v1)) = (w[0], w[1]);
            if t < t1 {
                return if t1 > t0 {
                    v0 + (v1 - v0) * (t - t0) / (t1 - t0)
                } else {
                    v1
                };
            }
        }
        p[p.len() - 1].1
    }

    /// Time derivative (0 on constant parts and at steps).
    pub fn rate(&self, t: f64) -> f64 {
        for w in self.points.windows(2) {
            let ((t0, v0), (t1, v1)) = (w[0], w[1]);
            if t >= t0 && t < t1 && t1 > t0 {
                return (v1 - v0) / (t1 - t0);
            }
        }
        0.0
    }

    /// Integral from 0 to `t` (exact for the piecewise-linear signal).
    pub fn integral(&self, t: f64) -> f64 {
        let p = &self.points;
        let mut acc = 0.0;
        let mut prev_t = 0.0_f64;
        let mut prev_v = self.value(0.0);
        for &(ti, _) in p.iter() {
            if ti <= prev_t {
                continue;
            }
            if ti >= t {
                break;
            }
            let vi_left = self.value_left(ti);
            acc += 0.5 * (prev_v + vi_left) * (ti - prev_t);
            prev_t = ti;
            prev_v = self.value(ti);
        }
        acc + 0.5 * (prev_v + self.value_left(t)) * (t - prev_t)
    }

    /// Left limit at `t` (differs from `value` at steps).
    fn value_left(&self, t: f64) -> f64 {
        let p = &self.points;
        for w in p.windows(2) {
            let ((t0, v0), (t1, v1)) = (w[0], w[1]);
            if t > t0 && t <= t1 {
                return if t1 > t0 {
                    v0 + (v1 - v0) * (t - t0) / (t1 - t0)
                } else {
                    v0
                };
            }
        }
        self.value(t)
    }

    /// The smallest and the largest value the signal takes (at its
    /// breakpoints: it is piecewise linear).
    pub fn range(&self) -> (f64, f64) {
        self.points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.1), hi.max(p.1))
            })
    }

    /// Times where the signal has a kink or a step (integration breakpoints).
    pub fn breakpoints(&self) -> impl Iterator<Item = f64> + '_ {
        self.points.iter().map(|p| p.0).filter(|&t| t > 0.0)
    }
}
