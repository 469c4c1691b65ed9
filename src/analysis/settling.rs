//! Settling of speed, torque and operating amplitude: from which period on
//! each per-period mean stays in a band.

use super::columns::Columns;
use super::{mean_std, periods, AnalysisOptions, Settling, TimeBase};

/// Settling of the speed and torque (per-period means of the rotor state)
/// and of the operating envelope `envelope_m` (per stator period).
pub(super) fn settled_quantities(
    c: &Columns,
    time: &TimeBase,
    envelope_m: &[f64],
    o: &AnalysisOptions,
) -> Vec<Settling> {
    let (rotor_groups, rotor_ends) = periods(&c.rotor_t, time.period_s);
    let per = |x: &[f64], g: &[std::ops::Range<usize>]| -> Vec<f64> {
        g.iter().map(|r| mean_std(&x[r.clone()]).0).collect()
    };
    vec![
        settling("speed", &per(&c.speed, &rotor_groups), &rotor_ends, 1.0, o),
        settling(
            "torque",
            &per(&c.torque, &rotor_groups),
            &rotor_ends,
            1e-3,
            o,
        ),
        settling("operating amplitude", envelope_m, &time.ends_s, 1e-9, o),
    ]
}

/// Settling of a per-period series (see [`AnalysisOptions`]).
fn settling(
    quantity: &'static str,
    per_period: &[f64],
    ends: &[f64],
    floor: f64,
    o: &AnalysisOptions,
) -> Settling {
    let n = per_period.len();
    let mut from = None;
    let mut spread = f64::INFINITY;
    if n > o.settle_periods {
        // Scan from the end: the longest tail whose spread stays in the band.
        let (mut lo, mut hi) = (per_period[n - 1], per_period[n - 1]);
        let mut best = None;
        for k in (0..n).rev() {
            lo = lo.min(per_period[k]);
            hi = hi.max(per_period[k]);
            let scale = per_period[n - 1].abs().max(floor);
            if hi - lo > o.settle_tolerance * scale {
                break;
            }
            best = Some(k);
            spread = (hi - lo) / scale;
        }
        if let Some(k) = best {
            if n - k >= o.settle_periods {
                from = Some(if k == 0 {
                    ends[0] - (ends.get(1).copied().unwrap_or(ends[0]) - ends[0])
                } else {
                    ends[k - 1]
                });
            }
        }
    }
    Settling {
        quantity,
        settled: from.is_some(),
        from_s: from,
        spread,
    }
}
