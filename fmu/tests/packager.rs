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
    let (ok, err) = fmu(&["--no-build", "--platforms", "linux64,linux32"]);
    assert!(!ok);
    assert!(
        err.contains("unknown platform \"linux32\"")
            && err.contains("linux64, win64, aarch64-linux, darwin64"),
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
        err.contains(
            "usage: fmu [--no-build] [--platforms linux64,win64,aarch64-linux,darwin64] \
             [--profile NAME] [--out DIR]"
        ),
        "{err}"
    );
}

#[test]
fn help_prints_the_usage_and_succeeds() {
    let out = Command::new(env!("CARGO_BIN_EXE_fmu"))
        .arg("--help")
        .output()
        .expect("run the packager");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("usage: fmu [--no-build]"), "{text}");
    assert!(out.stderr.is_empty());
}

#[test]
fn a_profile_and_a_folder_are_required_after_their_flags() {
    for args in [
        &["--profile"][..],
        &["--profile", ""],
        &["--profile", "--no-build"],
    ] {
        let (ok, err) = fmu(args);
        assert!(!ok);
        assert!(
            err.contains("--profile needs a cargo profile's name"),
            "{args:?}: {err}"
        );
    }
    for args in [&["--out"][..], &["--out", ""], &["--out", "--no-build"]] {
        let (ok, err) = fmu(args);
        assert!(!ok);
        assert!(err.contains("--out needs a folder"), "{args:?}: {err}");
    }
}

#[test]
fn a_profile_that_was_not_built_names_the_library_it_lacks_and_writes_nothing() {
    let out = std::env::temp_dir().join(format!("agvnav-packager-{}", std::process::id()));
    let out_arg = out.to_str().expect("a UTF-8 temporary folder");
    let (ok, err) = fmu(&[
        "--no-build",
        "--platforms",
        "linux64",
        "--profile",
        "never-built",
        "--out",
        out_arg,
    ]);
    assert!(!ok);
    // The profile's folder, joined as the platform joins paths (the tests run on Windows too).
    let lib = format!("never-built{}libagvfmu.so", std::path::MAIN_SEPARATOR);
    assert!(
        err.contains("cannot read ") && err.contains(&lib) && err.contains("(build it first)"),
        "{err}"
    );
    assert!(!out.exists(), "{} was created", out.display());
}

#[test]
fn an_empty_platform_name_is_refused() {
    let (ok, err) = fmu(&["--no-build", "--platforms", ""]);
    assert!(!ok);
    assert!(err.contains("unknown platform \"\""), "{err}");
}

#[test]
fn a_required_platform_that_cannot_be_built_says_why() {
    // A compiler that cannot be run has no standard library for any target.
    for (platform, target) in [
        ("win64", "x86_64-pc-windows-gnu"),
        ("aarch64-linux", "aarch64-unknown-linux-gnu"),
        ("darwin64", "x86_64-apple-darwin"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_fmu"))
            .args(["--no-build", "--platforms", platform])
            .env("RUSTC", "/nonexistent/rustc")
            .output()
            .expect("the packager runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(
            err.contains(&format!(
                "{platform} binaries cannot be built here: no Rust standard library for {target}"
            )),
            "{err}"
        );
    }
}
