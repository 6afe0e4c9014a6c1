//! The reference harness's command line: a DURATION_S that is not a number of seconds up to a
//! day is refused before the run (1e300 filled memory, NaN and negative ones ran), and so is an
//! input table that is no regular file; a reader that goes away ends it quietly.

use std::process::Command;

#[test]
fn durations_out_of_range_are_refused() {
    let exe = env!("CARGO_BIN_EXE_nav-replay");
    for args in [
        ["plant", "0.3", "0.3", "1e300"],
        ["plant", "0.3", "0.3", "nan"],
        ["plant", "0.3", "0.3", "-5"],
        ["record", "paper", "0", ""],
    ] {
        let args: Vec<&str> = args.into_iter().filter(|a| !a.is_empty()).collect();
        let o = Command::new(exe)
            .args(&args)
            .output()
            .expect("run nav-replay");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert!(
            err.contains("DURATION_S must be in (0, 86400] s"),
            "{args:?}: {err}"
        );
        assert!(o.stdout.is_empty(), "{args:?}");
    }
    let o = Command::new(exe)
        .args(["plant", "0.3", "0.3", "0.1"])
        .output()
        .expect("run nav-replay");
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).lines().count() > 5);
}

#[test]
fn an_input_table_that_is_no_regular_file_is_refused() {
    let exe = env!("CARGO_BIN_EXE_nav-replay");
    let mut files = vec![std::env::temp_dir()];
    if cfg!(unix) {
        // A device that never ends filled memory.
        files.push("/dev/zero".into());
    }
    for f in files {
        for mode in ["replay", "time"] {
            let o = Command::new(exe)
                .arg(mode)
                .arg(&f)
                .output()
                .expect("run nav-replay");
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success(), "{mode} {}", f.display());
            assert!(err.contains("is not a regular file"), "{mode}: {err}");
            assert!(o.stdout.is_empty(), "{mode}");
        }
    }
}

#[test]
fn a_reader_that_goes_away_ends_the_replay_quietly() {
    use std::process::Stdio;
    let exe = env!("CARGO_BIN_EXE_nav-replay");
    let inputs = concat!(env!("CARGO_MANIFEST_DIR"), "/reference/agvnav_in.csv");
    let mut child = Command::new(exe)
        .args(["replay", inputs])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run nav-replay");
    // The reader is gone before the replay (500 navigator steps) has written anything.
    drop(child.stdout.take());
    let o = child.wait_with_output().expect("nav-replay ends");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(o.status.code(), Some(141), "{err}");
}
