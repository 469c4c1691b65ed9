//! `usm steady` input errors: one line naming the field, its value and what
//! is allowed; exit code 2.

use std::process::Command;

fn usm(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_usm"))
        .arg("steady")
        .args(args)
        .output()
        .expect("usm runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[test]
fn bad_inputs_give_one_line_errors() {
    let cases: [(&[&str], &str); 5] = [
        (
            &["--direction", "sideways", "--sweep-speed", "1..2"],
            "--direction = sideways",
        ),
        (&["--sweep-speed", "1..1"], "--sweep-speed = 1..1"),
        (&["--sweep-frequency", "abc"], "--sweep-frequency = abc"),
        (&["--points", "1", "--sweep-speed", "1..2"], "--points = 1"),
        (&["--frequency-hz=-5"], "`frequency_hz` = -5"),
    ];
    for (args, needle) in cases {
        let (code, err) = usm(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    let standing = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/usr60-standing-wave.toml"
    );
    let (code, err) = usm(&[standing]);
    assert_eq!(code, 2);
    assert!(
        err.contains("`phase_deg` = 90") && err.contains("0 or 180"),
        "{err}"
    );
}
