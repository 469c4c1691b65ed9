//! The points of a study: the grid of the sweeps' values, or one chain per
//! family for the cycle protocols, each point with its resolved scenario and
//! its key.

use super::parameters::apply;
use super::store::{cycle_point_key, point_key};
use super::{Chain, Cycle, Engine, InputValue, Protocol, StudyPoint, Sweep};
use crate::scenario::{Quantity, Scenario, ScenarioError};
use crate::steady::OperatingPoint;

/// Every combination of indices into lists of the given lengths, the first
/// list outermost.
fn grid_picks(lengths: &[usize]) -> Vec<Vec<usize>> {
    let total: usize = lengths.iter().product();
    (0..total)
        .map(|index| {
            let mut rest = index;
            let mut picks = vec![0usize; lengths.len()];
            for (d, &n) in lengths.iter().enumerate().rev() {
                picks[d] = rest % n;
                rest /= n;
            }
            picks
        })
        .collect()
}

/// Every grid point of `sweeps` as one value index per sweep: a sweep paired
/// with the one before it shares its axis (the same index), the others
/// combine, the first axis outermost.
fn sweep_picks(sweeps: &[&Sweep]) -> Vec<Vec<usize>> {
    let mut axis_of = Vec::with_capacity(sweeps.len());
    let mut lengths: Vec<usize> = Vec::new();
    for s in sweeps {
        if !s.paired || lengths.is_empty() {
            lengths.push(s.values.len());
        }
        axis_of.push(lengths.len() - 1);
    }
    grid_picks(&lengths)
        .into_iter()
        .map(|axes| axis_of.iter().map(|&a| axes[a]).collect())
        .collect()
}

/// A cycle's points: the `values` in their order (high to low: "down";
/// low to high: "up"), then back without repeating the last (unless
/// `one_way`). The first
/// point is the base with the first value (speed_cycle: switched to speed
/// mode), from the base's own start; every later point continues the
/// previous one's run (its motor time and state), the value ramping from
/// the previous one to its own over `ramp_s`. resonance_sweep: a point's
/// scenario is its predecessor's with one more frequency ramp, so the
/// drive's phase, the integral of the frequency from t = 0, continues
/// exactly across the warm start. `family` holds the chain's other inputs
/// (already applied to `fixed`) with the cycle's in its sweep position
/// `at`; the points are numbered from `first_index`.
#[allow(clippy::too_many_arguments)]
fn cycle_points(
    fixed: &Scenario,
    protocol: Protocol,
    values: &[f64],
    c: &Cycle,
    family: &[(String, InputValue)],
    at: usize,
    chain: usize,
    first_index: usize,
) -> Result<Vec<StudyPoint>, ScenarioError> {
    let parameter = protocol.cycle_parameter().expect("a cycle protocol");
    let n = values.len();
    let (out, back) = if n >= 2 && values[1] > values[0] {
        ("up", "down")
    } else {
        ("down", "up")
    };
    let order: Vec<(f64, &str)> = values
        .iter()
        .map(|&v| (v, out))
        .chain(
            values[..if c.one_way { 0 } else { n - 1 }]
                .iter()
                .rev()
                .map(|&v| (v, back)),
        )
        .collect();
    let mut points: Vec<StudyPoint> = Vec::with_capacity(order.len());
    let mut t0 = 0.0;
    for (k, &(value, path)) in order.iter().enumerate() {
        let index = first_index + k;
        let mut sc = match points.last() {
            Some(prev) if protocol == Protocol::ResonanceSweep => prev.scenario.clone(),
            _ => fixed.clone(),
        };
        let duration = if k == 0 {
            apply(&mut sc, parameter, &value.into()).expect("a parameter");
            c.start_s + c.average_s
        } else {
            let prev = &points[k - 1];
            t0 = prev.window.expect("a cycle point").1;
            let quantity = if protocol == Protocol::SpeedCycle {
                apply(&mut sc, parameter, &value.into()).expect("a parameter");
                sc.schedule.retain(|e| e.quantity != Quantity::SpeedRpm);
                sc.load.speed_rpm = order[k - 1].0;
                Quantity::SpeedRpm
            } else {
                Quantity::FrequencyHz
            };
            sc.schedule.push(crate::scenario::ScheduleEntry {
                time_s: t0,
                quantity,
                value,
                ramp_s: c.ramp_s,
            });
            c.settle_s + c.average_s
        };
        sc.simulation.duration_s = duration;
        // As the run computes its end: start plus duration.
        let t_end = t0 + duration;
        let window_from = t_end - c.average_s;
        let mut inputs = family.to_vec();
        inputs.insert(at, (parameter.to_string(), value.into()));
        let what = inputs
            .iter()
            .map(|(p, v)| format!("{p} = {v}"))
            .collect::<Vec<_>>()
            .join(", ");
        let at_point = format!("point {index} ({what}, {path})");
        sc.validate()
            .map_err(|e| ScenarioError::new(format!("{at_point}: {e}")))?;
        // The window must hold whole periods (two at least) of the drive there.
        let f = crate::sim::system::drive_from_scenario(&sc)
            .0
            .frequency_hz
            .value(window_from)
            .min(OperatingPoint::from_scenario(&sc).frequency_hz);
        if c.average_s * f < 2.0 {
            return Err(ScenarioError::field(
                "average_s",
                c.average_s,
                &format!(
                    "at least two excitation periods ({:e} s at {f} Hz)",
                    2.0 / f
                ),
            ));
        }
        let toml = sc.to_toml_string();
        let key = cycle_point_key(&toml, protocol, points.last().map(|p| p.key.as_str()));
        points.push(StudyPoint {
            index,
            inputs,
            scenario: sc,
            toml,
            key,
            path: Some(path.into()),
            chain: Some(chain),
            warm_from: k.checked_sub(1).map(|j| first_index + j),
            start_s: Some(t0),
            window: Some((window_from, t_end)),
        });
    }
    Ok(points)
}

/// The cycles of a study: one chain per combination of the values of the
/// sweeps other than the cycle's, its points numbered on from the chain
/// before it; a steady study's points are checked as operating points.
pub(super) fn cycle_chains(
    fixed: &Scenario,
    protocol: Protocol,
    engine: Engine,
    sweeps: &[Sweep],
    c: &Cycle,
) -> Result<(Vec<StudyPoint>, Vec<Chain>), ScenarioError> {
    let parameter = protocol.cycle_parameter().expect("a cycle");
    let at = sweeps
        .iter()
        .position(|s| s.parameter == parameter)
        .expect("checked by cycle_times");
    let families: Vec<&Sweep> = sweeps.iter().filter(|s| s.parameter != parameter).collect();
    let mut points: Vec<StudyPoint> = Vec::new();
    let mut chains = Vec::new();
    for (chain, picks) in sweep_picks(&families).into_iter().enumerate() {
        let mut sc = fixed.clone();
        let mut family = Vec::new();
        for (s, &i) in families.iter().zip(&picks) {
            let v = s.values[i].clone();
            apply(&mut sc, &s.parameter, &v).expect("parameter checked");
            family.push((s.parameter.clone(), v));
        }
        let first = points.len();
        let mut these = cycle_points(
            &sc,
            protocol,
            &sweeps[at]
                .values
                .iter()
                .filter_map(InputValue::as_f64)
                .collect::<Vec<f64>>(),
            c,
            &family,
            at,
            chain,
            first,
        )?;
        if engine == Engine::Steady {
            for p in &these {
                OperatingPoint::from_scenario(&p.scenario)
                    .validate()
                    .map_err(|e| ScenarioError::new(format!("point {}: {e}", p.index)))?;
            }
        }
        chains.push(Chain {
            index: chain,
            inputs: family,
            points: (first..first + these.len()).collect(),
        });
        points.append(&mut these);
    }
    Ok((points, chains))
}

/// The grid of the sweeps' values, the first sweep outermost; every
/// point's scenario validated (a steady study's also as an operating point).
pub(super) fn grid_points(
    fixed: &Scenario,
    sweeps: &[Sweep],
    engine: Engine,
) -> Result<Vec<StudyPoint>, ScenarioError> {
    let all: Vec<&Sweep> = sweeps.iter().collect();
    let grid = sweep_picks(&all);
    let mut points = Vec::with_capacity(grid.len());
    for (index, picks) in grid.into_iter().enumerate() {
        let mut sc = fixed.clone();
        let mut inputs = Vec::new();
        for (d, s) in sweeps.iter().enumerate() {
            let v = s.values[picks[d]].clone();
            apply(&mut sc, &s.parameter, &v).expect("parameter checked");
            inputs.push((s.parameter.clone(), v));
        }
        let at = || {
            inputs
                .iter()
                .map(|(p, v)| format!("{p} = {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        sc.validate()
            .map_err(|e| ScenarioError::new(format!("point {index} ({}): {e}", at())))?;
        if engine == Engine::Steady {
            OperatingPoint::from_scenario(&sc)
                .validate()
                .map_err(|e| ScenarioError::new(format!("point {index} ({}): {e}", at())))?;
        }
        let toml = sc.to_toml_string();
        points.push(StudyPoint {
            index,
            key: point_key(&toml),
            inputs,
            scenario: sc,
            toml,
            path: None,
            chain: None,
            warm_from: None,
            start_s: None,
            window: None,
        });
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_picks_first_list_outermost() {
        assert_eq!(
            grid_picks(&[2, 3]),
            vec![
                vec![0, 0],
                vec![0, 1],
                vec![0, 2],
                vec![1, 0],
                vec![1, 1],
                vec![1, 2]
            ]
        );
        assert_eq!(grid_picks(&[]), vec![Vec::<usize>::new()]);
    }

    #[test]
    fn a_paired_sweep_shares_the_axis_of_the_one_before_it() {
        let sweep = |parameter: &str, n: usize, paired: bool| Sweep {
            parameter: parameter.into(),
            values: (0..n).map(|i| InputValue::Number(i as f64)).collect(),
            paired,
        };
        let (f, k, r) = (
            sweep("frequency_hz", 3, false),
            sweep("layer_shear_stiffness_n_m3", 2, false),
            sweep("interface_roughness_m", 2, true),
        );
        assert_eq!(
            sweep_picks(&[&k, &r, &f]),
            vec![
                vec![0, 0, 0],
                vec![0, 0, 1],
                vec![0, 0, 2],
                vec![1, 1, 0],
                vec![1, 1, 1],
                vec![1, 1, 2]
            ]
        );
        assert_eq!(sweep_picks(&[&f, &k, &r]).len(), 6);
        // Unpaired, the same sweeps form the full grid.
        let r = sweep("interface_roughness_m", 2, false);
        assert_eq!(sweep_picks(&[&k, &r, &f]).len(), 12);
    }
}
