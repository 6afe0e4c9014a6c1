//! The packager's command line as a user types it: bad arguments are refused with a message
//! that names them, before anything is built or written.

use std::process::Command;

fn fmu(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_fmu"))
        .args(args)
        .output()
        .expect("the packager runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn an_unknown_platform_is_named() {
    let (ok, err) = fmu(&["--no-build", "--platforms", "linux64,darwin64"]);
    assert!(!ok);
    assert!(
        err.contains("unknown platform \"darwin64\"") && err.contains("linux64, win64"),
        "{err}"
    );
}

#[test]
fn a_platform_list_is_required_after_the_flag() {
    let (ok, err) = fmu(&["--platforms"]);
    assert!(!ok);
    assert!(err.contains("--platforms needs a list"), "{err}");
}

#[test]
fn an_unknown_argument_shows_the_usage() {
    let (ok, err) = fmu(&["--bogus"]);
    assert!(!ok);
    assert!(
        err.contains("usage: fmu [--no-build] [--platforms linux64,win64]"),
        "{err}"
    );
}

#[test]
fn an_empty_platform_name_is_refused() {
    let (ok, err) = fmu(&["--no-build", "--platforms", ""]);
    assert!(!ok);
    assert!(err.contains("unknown platform \"\""), "{err}");
}
