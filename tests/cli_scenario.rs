//! The shipped preset file is the preset: `scenarios/usr60.toml` is what
//! `usm scenario show usr60` writes (so a comment cannot drift from its value),
//! and read back it resolves to exactly the built-in parameters.

use std::path::Path;
use std::process::Command;
use usm::scenario::Scenario;

fn shipped() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/usr60.toml")
}

#[test]
fn shipped_preset_file_is_the_preset_written_out() {
    let out = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(["scenario", "show", "usr60"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let written = String::from_utf8(out.stdout).unwrap();
    let file = std::fs::read_to_string(shipped()).unwrap();
    // Line by line, so a failure names the first stale line.
    for (i, (w, f)) in written.lines().zip(file.lines()).enumerate() {
        assert_eq!(
            f,
            w,
            "scenarios/usr60.toml line {}: regenerate it with `usm scenario show usr60`",
            i + 1
        );
    }
    assert_eq!(file.lines().count(), written.lines().count());
}

#[test]
fn shipped_preset_file_resolves_to_the_built_in_parameters() {
    let from_file = Scenario::from_file(&shipped()).unwrap();
    let preset = Scenario::preset("usr60").unwrap();
    let (a, _) = from_file.motor_parameters().unwrap();
    let (b, _) = preset.motor_parameters().unwrap();
    // Bit for bit: the file's numbers round-trip through TOML exactly.
    assert_eq!(a, b);
}
