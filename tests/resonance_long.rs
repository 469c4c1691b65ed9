//! The free stator (`model.free_stator`: the rotor lifted off) and the
//! resonance sweep (`protocol = "resonance_sweep"`).
//!
//! - Without contact the rotor stays exactly at rest, no zone ever forms
//!   and the energy balance closes (default suite, a fraction of a ms).
//! - Held at one frequency until the start-up transient has decayed (11
//!   decay times `Q / (pi f)`), the transient's fundamental admittance of
//!   electrode A equals the frequency-domain admittance of `usm modes`
//!   block (e) (`stator_admittance`), magnitude and phase.
//! - Issue #11: the resonance sweep of the free stator at low voltage
//!   (5 V) peaks at the resonance `usm modes` gives, within 0.5 %, on the
//!   way down and on the way up; the linear stator has no jumps, and the
//!   settling lag puts the down path's peak below the up path's.
//!
//! The last two run about a minute in release: ignored by default (CI's
//! long step).

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;
use usm::model::admittance::stator_admittance;
use usm::model::Model;
use usm::scenario::Scenario;
use usm::sim::{run, RunOptions};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn free_stator(frequency_hz: f64, voltage_b_v: f64, duration_s: f64) -> Scenario {
    let mut sc = Scenario::from_file(std::path::Path::new(&format!(
        "{ROOT}/scenarios/usr60-free-stator.toml"
    )))
    .unwrap();
    sc.excitation.frequency_hz = frequency_hz;
    sc.excitation.voltage_b_v = voltage_b_v;
    sc.simulation.duration_s = duration_s;
    sc
}

fn out(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("usm-resonance-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn run_free(sc: &Scenario, name: &str) -> PathBuf {
    let model = Model::build(sc).unwrap();
    let mut o = RunOptions::from_model(&model);
    o.show_progress = false;
    let path = out(name);
    let s = run(&model, &o, &path).unwrap();
    assert_eq!(s.status, "completed", "{:?}", s.reason);
    path
}

#[test]
fn free_stator_has_no_contact_and_a_closed_balance() {
    let sc = free_stator(38_700.0, 5.0, 2e-4);
    let path = run_free(&sc, "free-short.mcap");
    let rotor = usm::record::read_messages(&path, "/rotor/modes").unwrap();
    assert!(rotor.len() > 100);
    for (t, m) in &rotor {
        for key in ["q_m", "v_m_s"] {
            let v = m[key].as_array().unwrap();
            assert!(
                v.iter().all(|x| x.as_f64() == Some(0.0)),
                "t = {t} ns: rotor {key} moved without contact: {v:?}"
            );
        }
    }
    let contact = usm::record::read_messages(&path, "/contact").unwrap();
    assert!(contact.iter().all(|(_, c)| c["zones"].as_u64() == Some(0)));
    let stator = usm::record::read_messages(&path, "/stator/modes").unwrap();
    let last = stator.last().unwrap().1["operating_amplitude_m"]
        .as_f64()
        .unwrap();
    assert!(last > 1e-9, "the stator vibrates: {last} m");
    // Balance: DOP853 at 1e-8 keeps the residual near round-off (4e-12 of
    // the input measured over 5 ms); 1e-9 is the preset's contact runs' bound.
    let energy = usm::record::read_messages(&path, "/energy").unwrap();
    let (_, e) = energy.last().unwrap();
    let input = e["input_j"].as_f64().unwrap();
    let residual = e["balance_residual_j"].as_f64().unwrap();
    assert!(
        residual.abs() < 1e-9 * input,
        "residual {residual} J of {input} J"
    );
    // The steady engine refuses the free stator, naming the key.
    let model = Model::build(&sc).unwrap();
    let e = usm::steady::SteadySolver::new(&model, Default::default())
        .err()
        .expect("refused");
    assert!(e.to_string().contains("model.free_stator"), "{e}");
}

/// The settled transient's admittance against the frequency domain, at the
/// resonance and at the phase minimum (where the phase is most sensitive).
/// After 11 decay times the start transient is e^-11 = 2e-5 of its start;
/// the tolerances (1e-4 relative, 0.01 deg; measured 1.3e-5 and 4e-4 deg) are above that and the
/// integration error, and far below what a factor in the currents (the
/// full-ring scaling) or a missing coupling term would change.
#[test]
#[ignore]
fn settled_free_stator_admittance_is_the_frequency_domain_one() {
    let sc = free_stator(38_700.0, 0.0, 1e-3);
    let model = Model::build(&sc).unwrap();
    let summary = usm::model::admittance::stator_admittance_summary(&model);
    // The operating mode's amplitude decay time 2 m / d (= Q / (pi f)).
    let j = usm::model::FourierBasis::sin_index(model.geometry.n_waves);
    let m = &model.stator_matrices;
    let decay_s = 2.0 * m.mass[(j, j)] / m.damping[(j, j)];
    for f in [summary.resonance_hz, summary.phase_minimum_hz] {
        let duration = 12.0 * decay_s;
        let sc = free_stator(f, 0.0, duration);
        let path = run_free(&sc, &format!("free-{f:.0}.mcap"));
        let report = usm::analysis::analyze(
            &path,
            &usm::analysis::AnalysisOptions {
                from_s: Some(duration - decay_s),
                ..Default::default()
            },
        )
        .unwrap();
        let a = &report.electrodes[0];
        let y = stator_admittance(&model, f);
        let rel = (a.admittance_s - y.norm()).abs() / y.norm();
        let dphase = a.admittance_phase_deg - y.arg().to_degrees();
        eprintln!(
            "{f:.2} Hz: transient |Y| {:.6e} S at {:.3} deg, frequency domain {:.6e} S at {:.3} deg (rel {rel:.2e}, {dphase:+.4} deg)",
            a.admittance_s,
            a.admittance_phase_deg,
            y.norm(),
            y.arg().to_degrees()
        );
        assert!(rel < 1e-4, "|Y| at {f} Hz: {rel:e}");
        assert!(dphase.abs() < 0.01, "phase at {f} Hz: {dphase} deg");
    }
}

fn usm(args: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

#[test]
#[ignore]
fn free_stator_resonance_sweep_peaks_at_the_modes_resonance() {
    let dir = out("study");
    let file = format!("{ROOT}/scenarios/study-free-stator-resonance.toml");
    let t0 = std::time::Instant::now();
    let (code, o, e) = usm(&["study", &file, "--out", dir.to_str().unwrap()]);
    eprintln!("study: {:.1} s\n{o}", t0.elapsed().as_secs_f64());
    assert_eq!(code, 0, "{o}\n{e}");
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let (code, modes, e) = usm(&[
        "modes",
        &format!("{ROOT}/scenarios/usr60-free-stator.toml"),
        "--json",
    ]);
    assert_eq!(code, 0, "{e}");
    let modes: Value = serde_json::from_str(&modes).unwrap();
    let fr = modes["free_stator_admittance"]["resonance_hz"]
        .as_f64()
        .unwrap();
    let r = &summary["resonance"];
    let peak = |path: &str| r[path]["peak_hz"].as_f64().unwrap();
    let (down, up) = (peak("down"), peak("up"));
    eprintln!(
        "usm modes: {fr:.2} Hz; sweep down {down:.2} Hz ({:+.3} %), up {up:.2} Hz ({:+.3} %)",
        100.0 * (down / fr - 1.0),
        100.0 * (up / fr - 1.0)
    );
    for (p, f) in [("down", down), ("up", up)] {
        assert!(
            (f / fr - 1.0).abs() < 5e-3,
            "{p} peak {f} Hz against {fr} Hz"
        );
    }
    // The response lags the frequency: going down the amplitude is still
    // rising past the resonance, so its peak shows at a lower frequency.
    assert!(down < up, "down {down} Hz, up {up} Hz");
    assert_eq!(r["jumps"].as_bool(), Some(false), "{r}");
    // Every row holds the admittance.
    let rows = summary["points"].as_array().unwrap();
    assert_eq!(rows.len(), 21);
    assert!(rows.iter().all(|p| p["admittance_s"].as_f64().is_some()));
}
