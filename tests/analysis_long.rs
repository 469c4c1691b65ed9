//! Long physics run (ignored in the default suite, run in CI's long step):
//! the growth of the parasitic harmonic reported by `usm analyze` against a
//! fit made here on the raw recorded coordinates.

use usm::analysis::{analyze, AnalysisOptions};
use usm::model::{FourierBasis, Model};
use usm::record::read_messages;
use usm::scenario::Scenario;

/// The dragging quadrant at 360 rpm with every non-operating harmonic seeded
/// at 1 nm: stator harmonic 2 (two wavelengths over the model) grows.
#[test]
#[ignore]
fn reported_growth_rate_matches_a_fit_on_the_raw_coordinates() {
    let sc = Scenario::from_file(std::path::Path::new(
        "tests/scenarios/usr60-dragging-360-seeded.toml",
    ))
    .unwrap();
    let model = Model::build(&sc).unwrap();
    let mut o = usm::sim::RunOptions::from_model(&model);
    o.duration_s = 1.6e-3;
    o.layer_points = 96;
    o.show_progress = false;
    let path = std::env::temp_dir().join(format!("usm-growth-{}.mcap", std::process::id()));
    usm::sim::run(&model, &o, &path).unwrap();

    // Per excitation period (of the mean drive frequency, as the analysis
    // takes it): the largest sqrt(cos^2 + sin^2) of harmonic 2.
    let r = analyze(&path, &AnalysisOptions::default()).unwrap();
    let period = 1.0 / r.excitation_frequency_hz;
    let modes = read_messages(&path, "/stator/modes").unwrap();
    let t0 = modes[0].0 as f64 * 1e-9;
    let (ic, is) = (FourierBasis::cos_index(2), FourierBasis::sin_index(2));
    let mut per: Vec<(f64, f64)> = Vec::new();
    for (t, v) in &modes {
        let t = *t as f64 * 1e-9;
        let q = v["q_m"].as_array().unwrap();
        let a = q[ic].as_f64().unwrap().hypot(q[is].as_f64().unwrap());
        let k = ((t - t0) / period).floor() as usize;
        if per.len() <= k {
            per.resize(k + 1, (t0 + (k + 1) as f64 * period, 0.0));
        }
        per[k].1 = per[k].1.max(a);
    }
    let h = r
        .harmonics
        .iter()
        .find(|h| h.body == "stator" && h.harmonic == 2)
        .unwrap();
    assert!(h.grows, "{h:?}");
    // The pump (the operating wave) still rises with the frequency ramp, so
    // the rate drifts: the fit here is over the stretch the analysis reports.
    let (from, to) = (h.growth_from_s.unwrap(), h.growth_to_s.unwrap());
    let (x, y): (Vec<f64>, Vec<f64>) = per
        .iter()
        .filter(|(t, a)| *t >= from - 1e-12 && *t <= to + 1e-12 && *a > 0.0)
        .map(|(t, a)| (*t, a.ln()))
        .unzip();
    assert!(x.len() > 10, "{} periods in the fit range", x.len());
    let (mx, my) = (
        x.iter().sum::<f64>() / x.len() as f64,
        y.iter().sum::<f64>() / y.len() as f64,
    );
    let sxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    let rate_here = sxy / sxx;
    // The stretch is exponential: within 15 % of the fitted line, growing by
    // at least a factor e.
    let a = my - rate_here * mx;
    let worst = x
        .iter()
        .zip(&y)
        .map(|(t, v)| (v - (a + rate_here * t)).abs())
        .fold(0.0, f64::max);
    println!(
        "{} periods from {from} to {to}: rate {rate_here}, worst deviation {worst}",
        x.len()
    );
    assert!(worst < 0.15, "worst deviation {worst}");
    assert!(rate_here * (to - from) >= 1.0);
    let rate = h.growth_rate_1_s.unwrap();
    println!(
        "growth rate: usm analyze {rate:.0} 1/s, fit on the coordinates {rate_here:.0} 1/s over {:.3}..{:.3} ms",
        from * 1e3,
        to * 1e3
    );
    assert!(
        (rate - rate_here).abs() < 0.1 * rate_here,
        "{rate} vs {rate_here}"
    );
    // And it is listed among the growing harmonics of the verdict.
    assert!(r.to_text().contains("growing harmonic   stator 2"));
}
