//! The usm binary as the test files that drive the CLI call it.
#![allow(dead_code)]

use std::process::Command;

/// Runs `usm ARGS`: exit code, stdout, stderr.
pub fn usm(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_usm"))
        .args(args)
        .output()
        .expect("usm runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}
