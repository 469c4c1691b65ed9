//! Round trips through `usm::record`, public API only.

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::json;
use usm::record::{
    for_each_message, read_attachment, read_messages, read_messages_as, Compression, McapSummary,
    RecordError, Recorder, RecorderOptions, RunStatus, SummarySource, DROPPED_REASON,
};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Sample {
    step: u64,
    t_s: f64,
    w: [f64; 3],
    mode: String,
}

fn sample(i: u64) -> Sample {
    Sample {
        step: i,
        t_s: i as f64 * 1e-6,
        w: [
            (i as f64 * 0.1).sin(),
            1.0 / (i as f64 + 3.0),
            -2.5e-7 * i as f64,
        ],
        mode: if i % 2 == 0 { "stick" } else { "slip" }.to_string(),
    }
}

fn schema() -> serde_json::Value {
    json!({
        "type": "object",
        "properties": {
            "step": {"type": "integer"},
            "t_s": {"type": "number"},
            "w": {"type": "array", "items": {"type": "number"}},
            "mode": {"type": "string"}
        }
    })
}

/// A fresh directory per test, so tests can run in parallel.
fn temp_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("usm-record-{}", std::process::id()))
        .join(test);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Topics, message counts and time steps (ns) of the round-trip file: 10,000 messages.
const TOPICS: [(&str, &str, u64, u64); 3] = [
    ("/stator/modes", "usm.StatorModes", 5_000, 1_000),
    ("/contact/zone", "usm.ContactZone", 3_000, 1_667),
    ("/rotor/state", "usm.RotorState", 2_000, 2_500),
];

const SCENARIO_TOML: &str = "[motor]\nname = \"USR60\"\nfrequency_hz = 40000.0\n";

/// Writes the round-trip file, interleaving the channels by time like a simulation would.
fn write_standard(path: &Path, options: RecorderOptions, status: RunStatus) -> u64 {
    let mut rec = Recorder::create(path, options).unwrap();
    let ids: Vec<_> = TOPICS
        .iter()
        .map(|(topic, schema_name, _, _)| rec.add_channel(topic, schema_name, &schema()).unwrap())
        .collect();
    rec.add_metadata(
        "scenario",
        BTreeMap::from([
            ("name".to_string(), "usr60_nominal".to_string()),
            ("seed".to_string(), "42".to_string()),
        ]),
    )
    .unwrap();
    rec.add_attachment(
        "scenario.toml",
        "application/toml",
        SCENARIO_TOML.as_bytes(),
    )
    .unwrap();
    // All messages in time order (ties by channel), as a simulation would emit them.
    let mut schedule: Vec<(u64, usize, u64)> = TOPICS
        .iter()
        .enumerate()
        .flat_map(|(c, (_, _, count, dt))| (0..*count).map(move |i| (i * dt, c, i)))
        .collect();
    schedule.sort_unstable();
    assert_eq!(schedule.len(), 10_000);
    for (t, c, i) in schedule {
        rec.write_json(ids[c], t, &sample(i)).unwrap();
    }
    rec.add_attachment("parameters.json", "application/json", &parameters_json())
        .unwrap();
    rec.finish(status).unwrap().messages
}

fn parameters_json() -> Vec<u8> {
    serde_json::to_vec_pretty(&json!({"stator": {"E_pa": 1.1e11, "rho": 8400.0}})).unwrap()
}

#[test]
fn round_trip_channels_counts_times_payloads_metadata_attachments() {
    let dir = temp_dir("round_trip");
    let path = dir.join("run.mcap");
    let written = write_standard(&path, RecorderOptions::default(), RunStatus::Completed);
    assert_eq!(written, 10_000);

    let summary = McapSummary::read(&path).unwrap();
    assert_eq!(summary.source, SummarySource::SummarySection);
    assert_eq!(
        summary.topics(),
        vec!["/stator/modes", "/contact/zone", "/rotor/state"]
    );
    for (info, (topic, schema_name, count, _)) in summary.channels.iter().zip(TOPICS) {
        assert_eq!(info.topic, topic);
        assert_eq!(info.schema_name, schema_name);
        assert_eq!(info.schema_encoding, "jsonschema");
        assert_eq!(info.message_encoding, "json");
        assert_eq!(summary.message_counts[topic], count);
    }
    assert_eq!(summary.message_count, 10_000);
    // Last stator sample at 4999 us; contact 2999 * 1667 = 4_999_333 ns.
    assert_eq!(summary.time_range_ns, Some((0, 4_999_333)));

    assert_eq!(summary.run_status(), Some(RunStatus::Completed));
    let status = &summary.metadata["run_status"];
    assert_eq!(status["status"], "completed");
    assert_eq!(status["messages"], "10000");
    assert!(!status.contains_key("reason"));
    assert_eq!(summary.metadata["scenario"]["name"], "usr60_nominal");
    assert_eq!(summary.metadata["scenario"]["seed"], "42");
    assert_eq!(summary.metadata.len(), 2);

    assert_eq!(
        summary.attachment_names(),
        vec!["scenario.toml", "parameters.json"]
    );
    assert_eq!(summary.attachments[0].media_type, "application/toml");
    assert_eq!(summary.attachments[0].size, SCENARIO_TOML.len() as u64);
    assert_eq!(
        read_attachment(&path, "scenario.toml").unwrap(),
        SCENARIO_TOML.as_bytes()
    );
    assert_eq!(
        read_attachment(&path, "parameters.json").unwrap(),
        parameters_json()
    );

    for (topic, _, count, dt) in TOPICS {
        let messages = read_messages(&path, topic).unwrap();
        assert_eq!(messages.len() as u64, count);
        assert_eq!(messages[0].0, 0);
        assert_eq!(messages.last().unwrap().0, (count - 1) * dt);
        for (i, (t, value)) in messages.iter().enumerate() {
            assert_eq!(*t, i as u64 * dt);
            assert_eq!(*value, serde_json::to_value(sample(i as u64)).unwrap());
        }
        // Typed decoding gives the same structs back, f64 bit for bit.
        let typed: Vec<(u64, Sample)> = read_messages_as(&path, topic).unwrap();
        assert!(typed
            .iter()
            .enumerate()
            .all(|(i, (_, s))| *s == sample(i as u64)));
    }

    // Sequence numbers count per channel from 0.
    let mut seqs: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    let visited = for_each_message(&path, None, |m| {
        seqs.entry(m.topic.to_string())
            .or_default()
            .push(m.sequence);
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(visited, 10_000);
    for (topic, _, count, _) in TOPICS {
        assert!(seqs[topic].iter().copied().eq(0..count as u32), "{topic}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn streaming_reader_stops_early_and_rejects_unknown_topics() {
    let dir = temp_dir("streaming");
    let path = dir.join("run.mcap");
    write_standard(&path, RecorderOptions::default(), RunStatus::Completed);

    let mut times = Vec::new();
    let visited = for_each_message(&path, Some("/rotor/state"), |m| {
        times.push(m.time_ns);
        if times.len() == 10 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .unwrap();
    assert_eq!(visited, 10);
    assert_eq!(times, (0..10).map(|i| i * 2_500).collect::<Vec<_>>());

    let err = read_messages(&path, "/rotor/stat").unwrap_err();
    assert!(matches!(err, RecordError::UnknownTopic { .. }), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("/rotor/stat") && text.contains("/rotor/state"),
        "{text}"
    );

    let err = read_attachment(&path, "missing.txt").unwrap_err();
    assert!(err.to_string().contains("scenario.toml"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn same_messages_give_byte_identical_files() {
    let dir = temp_dir("determinism");
    let a = dir.join("a.mcap");
    let b = dir.join("b.mcap");
    write_standard(&a, RecorderOptions::default(), RunStatus::Completed);
    write_standard(&b, RecorderOptions::default(), RunStatus::Completed);
    let (a_bytes, b_bytes) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(a_bytes.len() > 10_000);
    assert!(a_bytes == b_bytes, "files differ");

    // Sanity: the comparison can fail (a different status changes the bytes).
    let c = dir.join("c.mcap");
    write_standard(
        &c,
        RecorderOptions::default(),
        RunStatus::Failed { reason: "x".into() },
    );
    assert_ne!(a_bytes, std::fs::read(&c).unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Writes `n` messages, then bails out with `?` before `finish`.
fn run_that_fails_early(path: &Path, n: u64) -> Result<(), String> {
    let mut rec = Recorder::create(path, RecorderOptions::default()).map_err(|e| e.to_string())?;
    let ch = rec.add_channel("/x", "X", &schema()).unwrap();
    for i in 0..n {
        rec.write_json(ch, i * 10, &sample(i)).unwrap();
    }
    Err("solver diverged".to_string())?;
    rec.finish(RunStatus::Completed)
        .map_err(|e| e.to_string())?;
    Ok(())
}

#[test]
fn drop_without_finish_leaves_a_valid_failed_file() {
    let dir = temp_dir("drop");

    // Early return.
    let path = dir.join("early_return.mcap");
    assert!(run_that_fails_early(&path, 1_234).is_err());
    let summary = McapSummary::read(&path).unwrap();
    assert_eq!(summary.source, SummarySource::SummarySection);
    assert_eq!(
        summary.run_status(),
        Some(RunStatus::Failed {
            reason: DROPPED_REASON.into()
        })
    );
    assert_eq!(summary.metadata["run_status"]["panicking"], "false");
    assert_eq!(summary.message_counts["/x"], 1_234);
    assert_eq!(read_messages(&path, "/x").unwrap().len(), 1_234);

    // Panic that unwinds through the recorder.
    let path = dir.join("panic.mcap");
    let p = path.clone();
    let result = std::panic::catch_unwind(move || {
        let mut rec = Recorder::create(&p, RecorderOptions::default()).unwrap();
        let ch = rec.add_channel("/x", "X", &schema()).unwrap();
        for i in 0..777 {
            rec.write_json(ch, i, &sample(i)).unwrap();
        }
        panic!("integrator blew up");
    });
    assert!(result.is_err());
    let summary = McapSummary::read(&path).unwrap();
    assert_eq!(summary.run_status().unwrap().as_str(), "failed");
    assert_eq!(summary.metadata["run_status"]["panicking"], "true");
    assert_eq!(summary.message_counts["/x"], 777);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn failed_and_interrupted_statuses_keep_their_reasons() {
    let dir = temp_dir("statuses");
    for (name, status) in [
        (
            "failed.mcap",
            RunStatus::Failed {
                reason: "contact penetration 3.2e-6 m exceeds limit".into(),
            },
        ),
        (
            "interrupted.mcap",
            RunStatus::Interrupted {
                reason: "SIGINT at t = 12.5 ms".into(),
            },
        ),
    ] {
        let path = dir.join(name);
        write_standard(&path, RecorderOptions::default(), status.clone());
        let summary = McapSummary::read(&path).unwrap();
        assert_eq!(summary.run_status(), Some(status.clone()));
        assert_eq!(
            summary.metadata["run_status"]["reason"],
            status.reason().unwrap()
        );
        assert_eq!(summary.message_count, 10_000);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// 10,000 messages on one channel, all the same shape, as a long run would log.
fn write_repetitive(path: &Path, compression: Compression, message_indexes: bool) -> (u64, u64) {
    let options = RecorderOptions {
        compression,
        message_indexes,
        ..RecorderOptions::default()
    };
    let mut rec = Recorder::create(path, options).unwrap();
    let ch = rec.add_channel("/s", "S", &schema()).unwrap();
    let mut payload_bytes = 0u64;
    for i in 0..10_000u64 {
        let s = Sample {
            step: i,
            t_s: i as f64 * 1e-6,
            w: [0.0, 1.0, -1.0],
            mode: "stick".into(),
        };
        payload_bytes += serde_json::to_vec(&s).unwrap().len() as u64;
        rec.write_json(ch, i * 1_000, &s).unwrap();
    }
    let done = rec.finish(RunStatus::Completed).unwrap();
    assert_eq!(done.file_bytes, std::fs::metadata(path).unwrap().len());
    (payload_bytes, done.file_bytes)
}

#[test]
fn compression_is_effective() {
    let dir = temp_dir("compression");
    let (payload, zstd) = write_repetitive(&dir.join("zstd.mcap"), Compression::Zstd, true);
    let (_, lz4) = write_repetitive(&dir.join("lz4.mcap"), Compression::Lz4, true);
    let (_, none) = write_repetitive(&dir.join("none.mcap"), Compression::None, true);
    let (_, zstd_noidx) = write_repetitive(&dir.join("zstd_noidx.mcap"), Compression::Zstd, false);
    let (_, lz4_noidx) = write_repetitive(&dir.join("lz4_noidx.mcap"), Compression::Lz4, false);
    eprintln!("payload {payload} B, zstd {zstd} B, lz4 {lz4} B, uncompressed {none} B, zstd no index {zstd_noidx} B, lz4 no index {lz4_noidx} B");
    // Uncompressed, each message adds a 31-byte record header and a 16-byte
    // message-index entry, so the file is larger than the payloads.
    assert!(none > payload);
    // Measured (zstd 1.6 at level 3, one 1 MiB chunk): payload 654,693 B;
    // zstd 287,855 B = 0.44 of it, lz4 407,505 B = 0.62. Most of that is the
    // message index, which MCAP stores uncompressed at 16 B per message:
    // without it zstd gives 127,830 B = 0.195 and lz4 247,480 B = 0.38. What
    // is left varies between messages is the step and time digits (`t_s` like
    // 0.0012340000000000001), about 13 B a message after zstd. The index stays
    // on by default because some readers find no messages without it.
    assert!(
        (160_000..161_000).contains(&(zstd - zstd_noidx)),
        "index size"
    );
    assert!((zstd as f64) < 0.5 * payload as f64, "zstd ratio");
    assert!(
        (zstd_noidx as f64) < 0.25 * payload as f64,
        "zstd ratio without index"
    );
    assert!(
        (lz4_noidx as f64) < 0.45 * payload as f64,
        "lz4 ratio without index"
    );
    for name in ["zstd.mcap", "lz4.mcap", "none.mcap", "zstd_noidx.mcap"] {
        let path = dir.join(name);
        assert_eq!(McapSummary::read(&path).unwrap().message_count, 10_000);
        let last = read_messages(&path, "/s").unwrap().pop().unwrap();
        assert_eq!(last.0, 9_999_000);
        assert_eq!(last.1["step"], 9_999);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn killed_writer_file_is_recovered_up_to_the_last_flush() {
    // `mem::forget` skips `Drop`, like SIGKILL: no summary, no footer, and the
    // open chunk is torn. Everything before `flush` must still be readable.
    let dir = temp_dir("killed");
    let path = dir.join("killed.mcap");
    let mut rec = Recorder::create(&path, RecorderOptions::default()).unwrap();
    let ch = rec.add_channel("/x", "X", &schema()).unwrap();
    rec.add_metadata("scenario", BTreeMap::from([("name".into(), "k".into())]))
        .unwrap();
    for i in 0..3_000 {
        rec.write_json(ch, i, &sample(i)).unwrap();
    }
    rec.flush().unwrap();
    for i in 3_000..8_000 {
        rec.write_json(ch, i, &sample(i)).unwrap();
    }
    std::mem::forget(rec);

    let summary = McapSummary::read(&path).unwrap();
    let SummarySource::Scan { stopped_by } = &summary.source else {
        panic!("expected a scan, got {:?}", summary.source);
    };
    assert!(stopped_by.is_some());
    assert_eq!(summary.message_counts["/x"], 3_000);
    assert_eq!(summary.time_range_ns, Some((0, 2_999)));
    assert_eq!(summary.run_status(), None);
    assert_eq!(summary.metadata["scenario"]["name"], "k");

    // The strict reader reports the torn end, after the intact messages.
    let mut seen = 0;
    let err = for_each_message(&path, Some("/x"), |_| {
        seen += 1;
        ControlFlow::Continue(())
    })
    .unwrap_err();
    assert_eq!(seen, 3_000);
    assert!(err.to_string().contains("killed.mcap"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_paths_give_errors_naming_the_path() {
    let missing_dir = std::env::temp_dir().join("usm-no-such-dir-7f3a/sub");
    let path = missing_dir.join("run.mcap");
    let err = Recorder::create(&path, RecorderOptions::default())
        .err()
        .expect("creating in a missing directory must fail");
    assert!(matches!(err, RecordError::Create { .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains(&path.display().to_string()), "{text}");
    assert!(text.contains("No such file or directory"), "{text}");

    let err = McapSummary::read(&path).unwrap_err();
    assert!(
        err.to_string().contains(&path.display().to_string()),
        "{err}"
    );
    let err = read_messages(&path, "/x").unwrap_err();
    assert!(err.to_string().contains("run.mcap"), "{err}");

    // A file that is not an MCAP is an error, not an empty summary.
    let dir = temp_dir("bad_paths");
    let toml = dir.join("scenario.toml");
    std::fs::write(&toml, SCENARIO_TOML).unwrap();
    let err = McapSummary::read(&toml).unwrap_err();
    assert!(err.to_string().contains("scenario.toml"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Release-mode write throughput; run with
/// `cargo test --release --test suite record_roundtrip:: -- --ignored --nocapture`.
#[test]
#[ignore]
fn write_throughput() {
    let dir = temp_dir("throughput");
    let n = 1_000_000u64;
    // Baseline: JSON serialisation alone into a reused buffer.
    let start = std::time::Instant::now();
    let mut buf = Vec::new();
    let mut payload_bytes = 0;
    for i in 0..n {
        buf.clear();
        serde_json::to_writer(&mut buf, &sample(i)).unwrap();
        payload_bytes += buf.len();
    }
    eprintln!(
        "serialise only: {:.0} msg/s, mean payload {:.1} B",
        n as f64 / start.elapsed().as_secs_f64(),
        payload_bytes as f64 / n as f64
    );
    for (compression, threads) in [
        (Compression::Zstd, 0),
        (Compression::Zstd, 2),
        (Compression::Lz4, 0),
        (Compression::None, 0),
    ] {
        let path = dir.join("throughput.mcap");
        let start = std::time::Instant::now();
        let mut rec = Recorder::create(
            &path,
            RecorderOptions {
                compression,
                compression_threads: threads,
                ..RecorderOptions::default()
            },
        )
        .unwrap();
        let ch = rec.add_channel("/s", "S", &schema()).unwrap();
        for i in 0..n {
            rec.write_json(ch, i * 1_000, &sample(i)).unwrap();
        }
        let done = rec.finish(RunStatus::Completed).unwrap();
        let write_s = start.elapsed().as_secs_f64();
        let start = std::time::Instant::now();
        let read = for_each_message(&path, None, |_| ControlFlow::Continue(())).unwrap();
        let read_s = start.elapsed().as_secs_f64();
        assert_eq!(read, n);
        eprintln!(
            "{compression:?} (threads {threads}): {n} messages, {} bytes, write {:.0} msg/s, stream-read {:.0} msg/s",
            done.file_bytes,
            n as f64 / write_s,
            n as f64 / read_s
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
