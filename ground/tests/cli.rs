//! The `ground` binary as an operator types it: bad numbers are refused at once, with exit
//! status 2 and a message that names the argument, before any link is opened.

use std::process::{Command, Output};

fn ground(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ground"))
        .args(args)
        .output()
        .expect("ground runs")
}

#[test]
fn bad_timeouts_are_refused_and_named() {
    for v in ["nan", "inf", "-1", "0", "1e300", "soon"] {
        // `--flag=-1`: a negative number after a space would read as a flag.
        let connect = format!("--connect-timeout={v}");
        let timeout = format!("--timeout={v}");
        for (flag, args) in [
            ("--connect-timeout", vec![connect.as_str(), "stop"]),
            ("--timeout", vec!["goto", "1", "2", timeout.as_str()]),
            ("--timeout", vec!["mission", "plan.txt", timeout.as_str()]),
        ] {
            let o = ground(&args);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
            assert!(err.contains(flag), "{args:?}: {err}");
            assert!(err.contains("(0, 1e9] s"), "{args:?}: {err}");
        }
    }
}

#[test]
fn a_goal_beyond_mavlinks_f32_is_refused_before_connecting() {
    // No robot listens on this link: the goal is refused before any wait for a heartbeat.
    let start = std::time::Instant::now();
    let o = ground(&[
        "--link",
        "udpin:127.0.0.1:0",
        "--connect-timeout",
        "30",
        "goto",
        "1e39",
        "2",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("1e39") || err.contains("1000000000000000000000000000000000000000"));
    assert!(err.contains("f32"), "{err}");
    assert!(
        start.elapsed().as_secs() < 20,
        "it did not wait for the robot"
    );
}
