//! The summary of a study: `summary.json`'s structures, each chain's
//! hysteresis, and `summary.csv`.

use serde::{Deserialize, Serialize};

use super::resonance::{resonance_of, ResonanceSummary};
use super::store::PointResult;
use super::{input, Chain, Engine, Inputs, Protocol, Study};

/// `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub study: String,
    pub engine: Engine,
    pub protocol: Protocol,
    pub base: String,
    pub usm_version: String,
    pub points: Vec<PointResult>,
    /// Indices of points without a result.
    pub missing: Vec<usize>,
    /// speed_cycle: torque(up) - torque(down) at the speeds of both paths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hysteresis: Option<Hysteresis>,
    /// resonance_sweep: the peaks, steepest steps and jumps of both paths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resonance: Option<ResonanceSummary>,
    /// Cycles with families: each chain's inputs, hysteresis and resonance
    /// (`hysteresis` and `resonance` above are the only chain's, when there
    /// is one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub chains: Vec<ChainSummary>,
}

/// One chain of a cycle study: its family inputs and what its cycle shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChainSummary {
    pub chain: usize,
    pub inputs: Inputs,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hysteresis: Option<Hysteresis>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resonance: Option<ResonanceSummary>,
}

/// Every chain's summary (none for a study that is not a cycle).
pub fn chain_summaries(study: &Study, rows: &[PointResult]) -> Vec<ChainSummary> {
    study
        .chains
        .iter()
        .map(|c| {
            let mine: Vec<PointResult> = rows
                .iter()
                .filter(|r| r.chain == Some(c.index))
                .cloned()
                .collect();
            ChainSummary {
                chain: c.index,
                inputs: c.inputs.clone(),
                hysteresis: hysteresis_of(study, c, &mine),
                resonance: resonance_of(study, &mine),
            }
        })
        .collect()
}

/// One speed visited on the way down and on the way up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HysteresisPair {
    pub speed_rpm: f64,
    pub down_index: usize,
    pub up_index: usize,
    pub torque_down_nm: f64,
    pub torque_up_nm: f64,
    /// torque(up) - torque(down) (N m).
    pub difference_nm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hysteresis {
    pub pairs: Vec<HysteresisPair>,
    /// The largest |torque(up) - torque(down)| (N m); absent without a pair.
    pub largest_abs_difference_nm: Option<f64>,
    /// Its speed (rpm).
    pub largest_at_speed_rpm: Option<f64>,
}

/// A speed cycle's hysteresis from the rows that succeeded: each down
/// point paired with the up point of the same prescribed speed.
fn hysteresis_of(study: &Study, chain: &Chain, rows: &[PointResult]) -> Option<Hysteresis> {
    if study.protocol != Protocol::SpeedCycle {
        return None;
    }
    let ok = |i: usize| rows.iter().find(|r| r.index == i && r.status == "ok");
    let mine = || chain.points.iter().map(|&i| &study.points[i]);
    let mut pairs = Vec::new();
    for down in mine().filter(|p| p.path.as_deref() == Some("down")) {
        let Some(up) = mine().find(|p| p.path.as_deref() == Some("up") && p.inputs == down.inputs)
        else {
            continue;
        };
        let (Some(d), Some(u)) = (ok(down.index), ok(up.index)) else {
            continue;
        };
        let (Some(td), Some(tu)) = (d.torque_nm, u.torque_nm) else {
            continue;
        };
        pairs.push(HysteresisPair {
            speed_rpm: input(&down.inputs, "speed_rpm").expect("a speed cycle point"),
            down_index: down.index,
            up_index: up.index,
            torque_down_nm: td,
            torque_up_nm: tu,
            difference_nm: tu - td,
        });
    }
    let largest = pairs
        .iter()
        .max_by(|a, b| a.difference_nm.abs().total_cmp(&b.difference_nm.abs()));
    Some(Hysteresis {
        largest_abs_difference_nm: largest.map(|p| p.difference_nm.abs()),
        largest_at_speed_rpm: largest.map(|p| p.speed_rpm),
        pairs,
    })
}

fn opt<T: std::fmt::Display>(v: &Option<T>) -> String {
    v.as_ref().map(|x| x.to_string()).unwrap_or_default()
}

/// `summary.csv`: one row per point with a result (f64 written exactly).
pub fn summary_csv(study: &Study, rows: &[PointResult]) -> String {
    let cycle = study.cycle.is_some();
    let families = study.chains.len() > 1;
    let mut s = String::from("index,key");
    if cycle {
        s.push_str(",path");
    }
    if families {
        s.push_str(",chain");
    }
    for w in &study.sweeps {
        s.push(',');
        s.push_str(&w.parameter);
    }
    s.push_str(",status,speed_rpm,speed_std_rpm,torque_nm,torque_std_nm,operating_amplitude_m,current_amplitude_a,input_power_w,output_power_w,efficiency,stable,largest_growth_rate_per_s,");
    if cycle {
        s.push_str("reactive_power_var,beating_verdict,beating_depth,growing_harmonics,squeal_source,squeal_hz,squeal_db,window_from_s,window_to_s,");
    }
    let resonance = matches!(
        study.protocol,
        Protocol::ResonanceSweep | Protocol::Resonance
    );
    if resonance {
        s.push_str("admittance_s,admittance_phase_deg,");
    }
    let transient = study.engine == Engine::Transient;
    if transient {
        s.push_str("settled,settle_time_s,");
    } else {
        s.push_str("contact_fraction,");
    }
    let steady_cycle = cycle && !transient;
    if steady_cycle {
        s.push_str("jumped,");
    }
    s.push_str("error\n");
    for r in rows {
        s.push_str(&format!("{},{}", r.index, r.key));
        if cycle {
            s.push_str(&format!(",{}", opt(&r.path)));
        }
        if families {
            s.push_str(&format!(",{}", opt(&r.chain)));
        }
        for (_, v) in &r.inputs {
            s.push_str(&format!(",{v}"));
        }
        let mut cells = vec![
            r.status.clone(),
            opt(&r.speed_rpm),
            opt(&r.speed_std_rpm),
            opt(&r.torque_nm),
            opt(&r.torque_std_nm),
            opt(&r.operating_amplitude_m),
            opt(&r.current_amplitude_a),
            opt(&r.input_power_w),
            opt(&r.output_power_w),
            opt(&r.efficiency),
            opt(&r.stable),
            opt(&r.largest_growth_rate_per_s),
        ];
        if cycle {
            cells.extend([
                opt(&r.reactive_power_var),
                opt(&r.beating_verdict),
                opt(&r.beating_depth),
                opt(&r.growing_harmonics),
                opt(&r.squeal_source),
                opt(&r.squeal_hz),
                opt(&r.squeal_db),
                opt(&r.window_from_s),
                opt(&r.window_to_s),
            ]);
        }
        if resonance {
            cells.extend([opt(&r.admittance_s), opt(&r.admittance_phase_deg)]);
        }
        if transient {
            cells.extend([opt(&r.settled), opt(&r.settle_time_s)]);
        } else {
            cells.push(opt(&r.contact_fraction));
        }
        if steady_cycle {
            cells.push(opt(&r.jumped));
        }
        cells.push(
            r.error
                .as_deref()
                .map(|e| format!("\"{}\"", e.replace('"', "'")))
                .unwrap_or_default(),
        );
        for c in cells {
            s.push(',');
            s.push_str(&c);
        }
        s.push('\n');
    }
    // The hysteresis and the resonance after the rows, as comment lines
    // (`#`: readers skip them with comment='#'), chain by chain;
    // summary.json holds them as `hysteresis`, `resonance` and `chains`.
    for c in chain_summaries(study, rows) {
        if families {
            s.push_str(&format!(
                "# chain {}: {}\n",
                c.chain,
                study.chains[c.chain].label()
            ));
        }
        chain_csv(&mut s, &c);
    }
    s
}

fn chain_csv(s: &mut String, c: &ChainSummary) {
    if let Some(h) = &c.hysteresis {
        s.push_str("# hysteresis: speed_rpm,torque_down_nm,torque_up_nm,torque_up_minus_down_nm\n");
        for p in &h.pairs {
            s.push_str(&format!(
                "# {},{},{},{}\n",
                p.speed_rpm, p.torque_down_nm, p.torque_up_nm, p.difference_nm
            ));
        }
        s.push_str(&format!(
            "# largest |torque(up) - torque(down)|: {} N m at {} rpm\n",
            opt(&h.largest_abs_difference_nm),
            opt(&h.largest_at_speed_rpm)
        ));
    }
    if let Some(r) = &c.resonance {
        s.push_str("# resonance: path,peak_hz,peak_amplitude_m,peak_at_end,steepest_from_hz,steepest_to_hz,steepest_ratio\n");
        for p in [&r.down, &r.up].into_iter().flatten() {
            s.push_str(&format!(
                "# {},{},{},{},{},{},{}\n",
                p.path,
                p.peak_hz,
                p.peak_amplitude_m,
                p.peak_at_end,
                opt(&p.steepest_from_hz),
                opt(&p.steepest_to_hz),
                opt(&p.steepest_ratio)
            ));
        }
        s.push_str(&format!(
            "# largest |A(up) - A(down)| / max: {} at {} Hz; jumps: {}\n",
            opt(&r.largest_relative_difference),
            opt(&r.largest_at_frequency_hz),
            r.jumps
        ));
        s.push_str(&format!(
            "# rotor (turning above {} rpm): path,event,from_hz,to_hz,from_amplitude_m,to_amplitude_m,from_speed_rpm,to_speed_rpm\n",
            r.start_speed_rpm
        ));
        for t in &r.transitions {
            s.push_str(&format!(
                "# {},{},{},{},{},{},{},{}\n",
                t.path,
                t.event,
                t.from_hz,
                t.to_hz,
                t.from_amplitude_m,
                t.to_amplitude_m,
                t.from_speed_rpm,
                t.to_speed_rpm
            ));
        }
    }
}
