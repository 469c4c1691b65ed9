//! A run is never silently inaccurate or runaway: the balance bound, --strict,
//! runaway limits, and inputs outside the model's validity.

use crate::sim_common;

use std::process::Command;

use sim_common::{active_scenario, options, out};
use usm::model::Model;
use usm::record::{read_messages, McapSummary};
use usm::scenario::FrictionLawName;

#[test]
fn exceeded_balance_bound_is_recorded_and_strict_stops_there() {
    // A bound below what the integrator reaches (1e-10..1e-8 here).
    let mut sc = active_scenario(FrictionLawName::Smoothed);
    sc.simulation.balance_tolerance = 1e-13;
    let model = Model::build(&sc).unwrap();
    let path = out("balance-bound.mcap");
    let s = usm::sim::run(&model, &options(&model, 4e-5), &path).unwrap();
    assert_eq!(s.status, "completed");
    let at = s.balance_exceeded_at_s.expect("the bound is exceeded");
    assert!(s.energy_balance_worst > 1e-13);
    let summary = McapSummary::read(&path).unwrap();
    let status = &summary.metadata["run_status"];
    assert_eq!(status["balance_exceeded_at_s"], format!("{at:e}"));
    assert_eq!(status["balance_tolerance"], "1e-13");
    let logs = read_messages(&path, "/log").unwrap();
    assert!(logs
        .iter()
        .any(|(_, v)| v["level"] == 3
            && v["message"].as_str().unwrap().contains("balance_tolerance")));

    // --strict: the run stops at that sample, failed, the file complete up to it.
    let mut o = options(&model, 4e-5);
    o.strict = true;
    let strict = out("balance-strict.mcap");
    let s2 = usm::sim::run(&model, &o, &strict).unwrap();
    assert_eq!(s2.status, "failed");
    assert!(s2
        .reason
        .as_deref()
        .unwrap()
        .contains("simulation.balance_tolerance"));
    assert_eq!(s2.balance_exceeded_at_s, Some(at));
    assert_eq!(s2.simulated_s, at);
    let energy = read_messages(&strict, "/energy").unwrap();
    assert_eq!(energy.last().unwrap().0, (at * 1e9).round() as u64);
    assert_eq!(
        McapSummary::read(&strict).unwrap().metadata["run_status"]["status"],
        "failed"
    );
}

#[test]
fn default_bound_holds_in_an_active_run() {
    let sc = active_scenario(FrictionLawName::Coulomb);
    let model = Model::build(&sc).unwrap();
    let s = usm::sim::run(&model, &options(&model, 4e-5), &out("bound-ok.mcap")).unwrap();
    assert_eq!(s.balance_tolerance, 1e-6);
    assert_eq!(
        s.balance_exceeded_at_s, None,
        "worst {}",
        s.energy_balance_worst
    );
}

#[test]
fn runaway_limits_stop_cleanly_with_the_reason() {
    for (name, steps, wall) in [("steps", Some(50), None), ("wall", None, Some(1e-9))] {
        let mut sc = active_scenario(FrictionLawName::Smoothed);
        sc.simulation.max_steps = steps;
        sc.simulation.max_wall_s = wall;
        let model = Model::build(&sc).unwrap();
        let path = out(&format!("runaway-{name}.mcap"));
        let s = usm::sim::run(&model, &options(&model, 1e-3), &path).unwrap();
        assert_eq!(s.status, "interrupted", "{name}");
        let reason = s.reason.unwrap();
        let key = format!(
            "simulation.max_{}",
            if name == "steps" { "steps" } else { "wall_s" }
        );
        assert!(reason.contains(&key), "{reason}");
        assert!(s.simulated_s < 1e-3);
        let summary = McapSummary::read(&path).unwrap();
        assert_eq!(summary.metadata["run_status"]["status"], "interrupted");
        // The state at the stop is there to continue from.
        let c = usm::sim::run::read_checkpoint(&path, None).unwrap();
        assert_eq!(c.t_s, s.simulated_s);
    }
}

#[test]
fn inputs_outside_the_model_are_refused_with_one_line() {
    let cases = [
        (
            "[preload]\nforce_n = 1e12\n",
            vec![],
            "preload.force_n = 1000000000000",
        ),
        (
            "[simulation]\nduration_s = 1e300\n",
            vec![],
            "simulation.duration_s = 1e300",
        ),
        (
            "[simulation]\nbalance_tolerance = 0.0\n",
            vec![],
            "simulation.balance_tolerance = 0",
        ),
        (
            "[simulation]\nmax_steps = 0\n",
            vec![],
            "simulation.max_steps = 0",
        ),
        ("", vec!["--duration-s", "1e300"], "--duration-s = 1e300"),
    ];
    for (i, (text, args, want)) in cases.iter().enumerate() {
        let file = out(&format!("refused-{i}.toml"));
        std::fs::write(&file, format!("preset = \"usr60\"\n{text}")).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_usm"))
            .args(["run", "--quiet"])
            .arg(&file)
            .args(args)
            .arg("-o")
            .arg(out(&format!("refused-{i}.mcap")))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{text} {args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(want), "{want}: {err}");
    }
    // The preload's message names the layer's compression and the largest allowed preload.
    let file = out("refused-0.toml");
    let o = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(["scenario", "check"])
        .arg(&file)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("beyond its height"), "{err}");
}

/// SIGKILL of a child `usm run`: every segment written before the kill reads
/// back (the run flushes a chunk after each segment of 5 excitation periods),
/// and `usm inspect` and `usm analyze` say the file is truncated and use it.
#[test]
fn killed_run_leaves_a_readable_file() {
    let path = out("killed.mcap");
    let mut child = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(["run", "--quiet", "--layer-points", "48", "-o"])
        .arg(&path)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Until at least ten periods are on disk (a few seconds at most), then SIGKILL.
    let start = std::time::Instant::now();
    loop {
        std::thread::sleep(std::time::Duration::from_millis(200));
        let n = usm::record::McapSummary::read(&path)
            .map(|s| s.message_counts.get("/rotor/state").copied().unwrap_or(0))
            .unwrap_or(0);
        if n >= 10 * 32 || start.elapsed().as_secs() > 120 {
            break;
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let s = McapSummary::read(&path).unwrap();
    assert!(
        matches!(s.source, usm::record::SummarySource::Scan { .. }),
        "{:?}",
        s.source
    );
    assert_eq!(s.run_status(), None);
    // Every complete message reads back (the scan may end with the error of a
    // chunk cut by the kill), each a whole sample, in order.
    let mut states = Vec::new();
    let _ = usm::record::for_each_message(&path, Some("/rotor/state"), |m| {
        let v: serde_json::Value = m.json().unwrap();
        assert!(v["speed_rpm"].is_number());
        states.push(m.time_ns);
        std::ops::ControlFlow::Continue(())
    });
    assert!(
        states.len() >= 10 * 32,
        "{} samples read back",
        states.len()
    );
    assert!(states.windows(2).all(|w| w[1] > w[0]));
    let o = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(["inspect"])
        .arg(&path)
        .args(["--every", "100000"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("# truncated"));
    let r = usm::analysis::analyze(&path, &Default::default()).unwrap();
    assert!(r.truncated.is_some());
    assert!(r.periods >= 8, "{}", r.periods);
    // `usm replay` reads the scenario from the truncated file, says so and
    // where it ends (the rerun itself is the start-up's: not waited for).
    let mut replay = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(["replay", "--quiet", "-o"])
        .arg(out("killed-replay.mcap"))
        .arg(&path)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut note = String::new();
    {
        use std::io::BufRead;
        let stderr = replay.stderr.take().unwrap();
        std::io::BufReader::new(stderr)
            .read_line(&mut note)
            .unwrap();
    }
    replay.kill().unwrap();
    replay.wait().unwrap();
    assert!(
        note.contains("is truncated") && note.contains("up to t = "),
        "{note}"
    );
}
