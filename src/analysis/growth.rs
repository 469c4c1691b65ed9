//! Modal content: every stator and rotor harmonic's amplitude per
//! excitation period, which of them grow and how fast, and where a growing
//! harmonic's energy comes from.

use std::ops::Range;

use super::columns::Columns;
use super::spectrum::{fit_line, Spectrum};
use super::{
    amplitude, cos_coordinate, periods, AnalysisOptions, GrowthLedger, HarmonicReport, TimeBase,
};

/// Every harmonic's report, and the operating harmonic's amplitude per
/// stator period (the envelope the growth floor and the exceed fraction
/// refer to).
pub(super) struct ModalContent {
    pub harmonics: Vec<HarmonicReport>,
    pub operating_envelope_m: Vec<f64>,
}

/// One body's coefficient rows cut into the window's excitation periods.
struct BodyPeriods<'a> {
    body: &'static str,
    rows: &'a [Vec<f64>],
    groups: Vec<Range<usize>>,
    /// Period end times (s).
    ends_s: Vec<f64>,
}

/// The operating harmonic and its largest per-period amplitude (m).
#[derive(Debug, Clone, Copy)]
struct Operating {
    harmonic: usize,
    level_m: f64,
}

/// The modal content of the window: every harmonic of both bodies.
pub(super) fn modal_content(
    c: &Columns,
    time: &TimeBase,
    n_op: usize,
    o: &AnalysisOptions,
) -> ModalContent {
    let op_amp: Vec<f64> = harmonic_per_period(&c.stator, &time.groups, n_op);
    let operating = Operating {
        harmonic: n_op,
        level_m: op_amp.iter().cloned().fold(0.0, f64::max),
    };
    let mut harmonics = Vec::new();
    for (body, rows, t) in [
        ("stator", &c.stator, &c.stator_t),
        ("rotor", &c.rotor, &c.rotor_modes_t),
    ] {
        if rows.is_empty() {
            continue;
        }
        let (groups, ends_s) = periods(t, time.period_s);
        let series = BodyPeriods {
            body,
            rows,
            groups,
            ends_s,
        };
        let nh = (rows[0].len().saturating_sub(1)) / 2;
        for j in 1..=nh {
            let amp = harmonic_per_period(rows, &series.groups, j);
            if amp.is_empty() {
                continue;
            }
            harmonics.push(harmonic_report(
                &series,
                j,
                amp,
                operating,
                time.stator_dt_s,
                o,
            ));
        }
    }
    ModalContent {
        harmonics,
        operating_envelope_m: op_amp,
    }
}

/// Harmonic `j`'s verdict from its amplitude per period `amp`: window rate,
/// growth, dominant frequency over the rise, when it exceeds the stated
/// fraction of the operating amplitude.
fn harmonic_report(
    series: &BodyPeriods,
    j: usize,
    amp: Vec<f64>,
    operating: Operating,
    dt_s: f64,
    o: &AnalysisOptions,
) -> HarmonicReport {
    let (body, rows, groups, ends) = (series.body, series.rows, &series.groups, &series.ends_s);
    let (n_op, op_level) = (operating.harmonic, operating.level_m);
    let growth = growth_segment(ends, &amp, GROWTH_FLOOR_FRACTION * op_level);
    let exceeds_at_s = ends
        .iter()
        .zip(&amp)
        .find(|(_, a)| op_level > 0.0 && **a > o.exceed_fraction * op_level)
        .map(|(t, _)| *t);
    let frequency_hz = growth.as_ref().and_then(|(_, seg, _)| {
        let lo = groups[seg.start].start;
        let hi = groups[seg.end - 1].end;
        let x: Vec<f64> = rows[lo..hi].iter().map(|q| cos_coordinate(q, j)).collect();
        (x.len() >= 8).then(|| {
            let s = Spectrum::new(&x, dt_s);
            s.peaks(0.0, 0.0).first().map(|p| p.frequency_hz)
        })?
    });
    HarmonicReport {
        body,
        harmonic: j,
        first_m: amp[0],
        last_m: *amp.last().unwrap_or(&0.0),
        max_m: amp.iter().cloned().fold(0.0, f64::max),
        rate_1_s: log_rate(ends, &amp),
        grows: growth.is_some() && !(body == "stator" && j == n_op),
        driven: j % n_op == 0,
        growth_rate_1_s: growth.as_ref().map(|g| g.0),
        growth_from_s: growth.as_ref().map(|g| ends[g.2 .0]),
        growth_to_s: growth.as_ref().map(|g| ends[g.2 .1]),
        frequency_hz,
        exceeds_at_s: if body == "stator" && j == n_op {
            None
        } else {
            exceeds_at_s
        },
        per_period_m: amp,
    }
}

/// [`GrowthLedger`] of every harmonic number that grows (not the operating
/// family), on the window of its larger growth, when the file has
/// `/harmonic_power`.
pub(super) fn growth_ledgers(c: &Columns, harmonics: &[HarmonicReport]) -> Vec<GrowthLedger> {
    let mut out: Vec<GrowthLedger> = Vec::new();
    if c.powers.is_empty() {
        return out;
    }
    let mut growing: Vec<&HarmonicReport> = harmonics
        .iter()
        .filter(|h| h.grows && !h.driven && h.growth_from_s.is_some())
        .collect();
    growing.sort_by(|a, b| b.last_m.total_cmp(&a.last_m));
    for h in growing {
        let j = h.harmonic;
        if out.iter().any(|l| l.harmonic == j) {
            continue;
        }
        let (from_s, to_s) = (h.growth_from_s.unwrap_or(0.0), h.growth_to_s.unwrap_or(0.0));
        let at = |v: &[f64]| v.get(j - 1).copied().unwrap_or(0.0);
        // Per sample: [elastic, viscous, tangential, damping, energy] of the pair.
        let rows: Vec<(f64, [f64; 5])> = c
            .power_t
            .iter()
            .zip(&c.powers)
            .filter(|(t, _)| **t >= from_s && **t <= to_s)
            .map(|(t, p)| {
                let mut v = [0.0; 5];
                for b in [&p.stator, &p.rotor] {
                    v[0] += at(&b.normal_elastic_w);
                    v[1] += at(&b.normal_viscous_w);
                    v[2] += at(&b.tangential_w);
                    v[3] += at(&b.damping_w);
                    v[4] += at(&b.energy_j);
                }
                (*t, v)
            })
            .collect();
        if rows.len() < 8 {
            continue;
        }
        let energy: f64 = rows.iter().map(|r| r.1[4]).sum();
        let part = |i: usize| rows.iter().map(|r| r.1[i]).sum::<f64>() / (2.0 * energy);
        let mut integral = 0.0;
        for w in rows.windows(2) {
            let (a, b) = (&w[0].1, &w[1].1);
            integral +=
                0.5 * (a[..4].iter().sum::<f64>() + b[..4].iter().sum::<f64>()) * (w[1].0 - w[0].0);
        }
        let d_energy = rows[rows.len() - 1].1[4] - rows[0].1[4];
        let ts: Vec<f64> = rows.iter().map(|r| r.0).collect();
        let es: Vec<f64> = rows.iter().map(|r| r.1[4].max(f64::MIN_POSITIVE)).collect();
        out.push(GrowthLedger {
            harmonic: j,
            from_s,
            to_s,
            normal_elastic_1_s: part(0),
            normal_viscous_1_s: part(1),
            tangential_1_s: part(2),
            damping_1_s: part(3),
            energy_rate_1_s: 0.5 * log_rate(&ts, &es),
            closure: (d_energy - integral) / d_energy,
        });
    }
    out
}

/// Harmonic `j`'s amplitude per period from flat coefficient rows.
fn harmonic_per_period(rows: &[Vec<f64>], groups: &[Range<usize>], j: usize) -> Vec<f64> {
    groups
        .iter()
        .map(|g| {
            rows[g.clone()]
                .iter()
                .map(|q| amplitude(q, j))
                .fold(0.0, f64::max)
        })
        .collect()
}

/// Exponential rate of `amp` over `ends` (log-linear least squares on the
/// positive values).
fn log_rate(ends: &[f64], amp: &[f64]) -> f64 {
    let (x, y): (Vec<f64>, Vec<f64>) = ends
        .iter()
        .zip(amp)
        .filter(|(_, a)| **a > 0.0)
        .map(|(t, a)| (*t, a.ln()))
        .unzip();
    fit_line(&x, &y).1
}

/// Amplitudes below this fraction of the operating amplitude are numerical
/// noise, never growth. Measured on the default start-up run for 20 ms: every
/// harmonic off the operating family stays below 1.4e-19 m against the
/// 2.0 um wave (7e-14 of it), with fitted rates of up to 18,000 1/s on that
/// noise; the smallest seed the growth tests start from is 1 pm (5e-7 of the
/// wave). The floor sits four decades above the first and over two below the
/// second.
pub const GROWTH_FLOOR_FRACTION: f64 = 1e-9;

/// Growth within the window: from the lowest amplitude above `floor_m` before
/// the largest to the largest, if that is more than a decade over at least
/// five periods (only periods above the floor take part).
/// The rate is fitted on the stretch of that rise that rises most while the
/// logarithm of the amplitude stays a straight line (largest deviation from
/// the least-squares line below 0.15, i.e. the growth is exponential there):
/// it excludes a forced jump at the start and the saturation at the end, and
/// must grow by at least a factor e itself.
/// Returns the rate, the rise segment (for the frequency) and the fitted stretch.
#[allow(clippy::type_complexity)]
fn growth_segment(
    ends: &[f64],
    amp: &[f64],
    floor_m: f64,
) -> Option<(f64, Range<usize>, (usize, usize))> {
    let n = amp.len();
    if n < 5 {
        return None;
    }
    let k_max = (0..n).max_by(|&a, &b| amp[a].total_cmp(&amp[b]))?;
    // Round-off is not growth: the rise is looked for above the floor only.
    if amp[k_max] <= floor_m {
        return None;
    }
    let k_min = (0..=k_max)
        .filter(|&k| amp[k] > floor_m)
        .min_by(|&a, &b| amp[a].total_cmp(&amp[b]))?;
    if k_max < k_min + 5
        || amp[k_min].is_nan()
        || amp[k_min] <= 0.0
        || amp[k_max] < 10.0 * amp[k_min]
    {
        return None;
    }
    // Long windows are thinned to about 300 periods (the search is cubic).
    let stride = ((k_max - k_min + 1) / 300).max(1);
    let idx: Vec<usize> = (k_min..=k_max)
        .step_by(stride)
        .filter(|&k| amp[k] > floor_m)
        .collect();
    let x: Vec<f64> = idx.iter().map(|&k| ends[k]).collect();
    let y: Vec<f64> = idx.iter().map(|&k| amp[k].ln()).collect();
    // (start, end, rate, rise of the fitted line)
    let mut best: Option<(usize, usize, f64, f64)> = None;
    for i in 0..x.len() {
        for j in (i + 5)..=x.len() {
            let (a, b) = fit_line(&x[i..j], &y[i..j]);
            let rise = b * (x[j - 1] - x[i]);
            if b <= 0.0 || best.is_some_and(|(.., r)| rise <= r) {
                continue;
            }
            if (i..j).all(|k| (y[k] - (a + b * x[k])).abs() < 0.15) {
                best = Some((i, j, b, rise));
            }
        }
    }
    let (i, j, rate, _) = best?;
    // The stretch must itself grow by at least a factor e.
    if y[j - 1] - y[i] < 1.0 {
        return None;
    }
    Some((rate, k_min..k_max + 1, (idx[i], idx[j - 1])))
}
