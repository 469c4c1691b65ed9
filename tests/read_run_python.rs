//! `tools/read_run.py` reads a run's MCAP file (docs/how-to/python.md).
//!
//! Needs `python3` with the `mcap` and `numpy` packages; without them the
//! test fails with the line that installs them (CI runs it).

use std::path::PathBuf;
use std::process::Command;

const INSTALL: &str = "python3 -m pip install mcap numpy";

#[test]
fn the_python_reader_reads_a_short_run() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let probe = Command::new("python3")
        .args(["-c", "import mcap, numpy"])
        .output();
    match probe {
        Err(e) => panic!("python3 not found ({e}): install Python 3, then `{INSTALL}`"),
        Ok(out) if !out.status.success() => panic!(
            "python3 lacks mcap or numpy: run `{INSTALL}`\n{}",
            String::from_utf8_lossy(&out.stderr)
        ),
        Ok(_) => {}
    }

    let dir = std::env::temp_dir().join(format!("usm-read-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("short.mcap");
    let run = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(["run", "--duration-s", "5e-5", "--quiet", "-o"])
        .arg(&file)
        .output()
        .expect("usm runs");
    assert!(
        run.status.success(),
        "usm run failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );

    let csv = dir.join("rotor.csv");
    let out = Command::new("python3")
        .arg(root.join("tools/read_run.py"))
        .arg(&file)
        .arg("--csv")
        .arg(&csv)
        .output()
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "tools/read_run.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("status completed"), "{stdout}");
    assert!(stdout.contains("/rotor/state"), "{stdout}");
    assert!(stdout.contains("speed_rpm"), "{stdout}");

    // The CSV holds the samples the file holds: time plus the numeric fields.
    let table = std::fs::read_to_string(&csv).unwrap();
    let mut lines = table.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("time_s,") && header.contains("speed_rpm"));
    let rows = lines.count();
    let samples = usm::record::read_messages(&file, "/rotor/state")
        .unwrap()
        .len();
    assert_eq!(rows, samples);
    std::fs::remove_dir_all(&dir).ok();
}
