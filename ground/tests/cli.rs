//! The `ground` binary as an operator types it: bad numbers are refused at once, with exit
//! status 2 and a message that names the argument, before any link is opened; a robot that
//! is not there is status 4.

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

/// `ground` on a link no robot listens on, with a 30 s connect timeout: for input that must be
/// refused before connecting, which it checks by the time taken.
fn unconnected(args: &[&str]) -> Output {
    let start = std::time::Instant::now();
    let mut all = vec!["--link", "udpin:127.0.0.1:0", "--connect-timeout", "30"];
    all.extend_from_slice(args);
    let o = ground(&all);
    assert!(
        start.elapsed().as_secs() < 20,
        "{args:?}: it waited for the robot"
    );
    o
}

#[test]
fn numbers_with_a_minus_sign_are_values_however_they_are_written() {
    // Taken as values, they get as far as the link, where no robot answers (status 4).
    for args in [
        vec!["goto", "-.5", "-2"],
        vec!["goto", "--no-wait", "-.5", "1"],
        vec!["goto", "-1e1", "--timeout=5", "-.25"],
        vec!["param", "GCS_TIMEOUT", "-.5"],
    ] {
        let mut all = vec!["--link", "udpin:127.0.0.1:0", "--connect-timeout", "0.5"];
        all.extend_from_slice(&args);
        let o = ground(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(4), "{args:?}: {err}");
        assert!(
            err.contains("no heartbeat from the robot"),
            "{args:?}: {err}"
        );
    }
    // Infinities are numbers, refused as such, not taken for flags.
    let o = unconnected(&["goto", "-inf", "0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("the goal (-inf, 0) must be finite"), "{err}");
    let o = unconnected(&["param", "GCS_TIMEOUT", "-inf"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("-inf must be a finite number"), "{err}");
    // A negative speed or rate is refused by its own rule, not taken for a flag.
    for (args, why) in [
        (&["speed", "-1"][..], "-1 must be a positive speed in m/s"),
        (&["rate", "ATTITUDE", "-1"], "(--off stops the message)"),
    ] {
        let o = unconnected(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(why), "{args:?}: {err}");
    }
    // A word is still no number.
    let o = unconnected(&["goto", "-x", "1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("'-x' for '<X>'"), "{err}");
    // A mistyped option where a number may stand is named as what it is not.
    for (args, arg) in [
        (&["goto", "--no-wiat", "1", "2"][..], "<X>"),
        (&["goto", "1", "--bogus"], "<Y>"),
        (&["speed", "--lfit"], "[SPEED]"),
        (&["param", "GCS_TIMEOUT", "--set"], "[VALUE]"),
    ] {
        let o = unconnected(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(arg), "{args:?}: {err}");
        assert!(
            err.contains("is not a number, nor an option of this command (see its --help)"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn the_link_options_may_follow_the_command() {
    // Given after the command, as operators often type them: the link is the one given (no
    // robot there: status 4, the link named), and a bad connect timeout is still refused.
    let o = ground(&[
        "goto",
        "5.1",
        "7.1",
        "--link",
        "udpin:127.0.0.1:0",
        "--connect-timeout",
        "0.5",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains("no heartbeat from the robot on udpin:127.0.0.1:0 within 0.5 s"),
        "{err}"
    );
    let o = ground(&["stop", "--connect-timeout", "soon"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--connect-timeout"), "{err}");
    let o = ground(&["watch", "--signing-key", "/nonexistent/key", "--json"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("/nonexistent/key"), "{err}");
}

#[test]
fn a_download_s_file_is_checked_before_connecting_and_kept_when_no_mission_comes() {
    let tmp = std::env::temp_dir().join(format!("agvnav-download-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let nowhere = tmp.join("no-such-folder").join("m.waypoints");
    let o = unconnected(&["download", nowhere.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!(
            "cannot write the mission to {}",
            nowhere.display()
        )),
        "{err}"
    );
    // No robot answers: an earlier file stays as it was, and a new one is not left behind.
    let old = tmp.join("old.waypoints");
    std::fs::write(&old, "QGC WPL 110\n").unwrap();
    let new = tmp.join("new.waypoints");
    for file in [&old, &new] {
        let mut args = vec!["--link", "udpin:127.0.0.1:0", "--connect-timeout", "0.3"];
        args.extend(["download", file.to_str().unwrap()]);
        let o = ground(&args);
        assert_eq!(
            o.status.code(),
            Some(4),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let kept = std::fs::read_to_string(&old);
    let left = new.exists();
    let _ = std::fs::remove_dir_all(&tmp);
    assert_eq!(kept.unwrap(), "QGC WPL 110\n");
    assert!(!left);
}

#[test]
fn a_goal_beyond_mavlinks_f32_is_refused_before_connecting() {
    let o = unconnected(&["goto", "1e39", "2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    // As typed, not written out to 40 digits.
    assert!(err.contains("the goal (1e39, 2)"), "{err}");
    assert!(err.contains("f32"), "{err}");
    let o = unconnected(&["goto", "0.5", "-1e300"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("the goal (0.5, -1e300)"), "{err}");
    assert!(err.len() < 200, "{err}");
}

#[test]
fn a_bad_mission_file_is_refused_before_connecting_with_its_line() {
    let dir = std::env::temp_dir().join(format!("agvnav-ground-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        ("1 2\nnan 1\n", "line 2: field 1 is not a number"),
        ("1e30 2\n", "line 1: x (east, m) 1e30 must be within"),
        (
            "QGC WPL 110\n0\t1\t3\t16\t0\t0\t0\t0\t1000\t20\t0\t1\n",
            "line 2: latitude 1000 must be within ±90",
        ),
        (
            "QGC WPL 110\n0\t1\t1\t16\t0\t0\t0\t0\t300000\t2\t0\t1\n",
            "line 2: x (north, m) 300000 must be within",
        ),
        ("# nothing\n", "no waypoints"),
    ];
    for (i, (text, why)) in cases.iter().enumerate() {
        let file = dir.join(format!("mission{i}.txt"));
        std::fs::write(&file, text).unwrap();
        let o = unconnected(&["mission", file.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{text:?}: {err}");
        assert!(err.contains(why), "{text:?}: {err}");
    }
    // A directory, or a device that never ends (it filled memory), is refused before it is
    // read; so is a signing key file of that kind.
    let mut files = vec![dir.to_str().unwrap().to_string()];
    if cfg!(unix) {
        files.push("/dev/zero".into());
    }
    for f in &files {
        let o = unconnected(&["mission", f]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{f}: {err}");
        assert!(
            err.contains("cannot read mission file") && err.contains("not a regular file"),
            "{f}: {err}"
        );
        let o = unconnected(&["--signing-key", f, "stop"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{f}: {err}");
        assert!(
            err.contains("cannot read signing key file") && err.contains("not a regular file"),
            "{f}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The wrong file given as a mission: a `.plan` that is not JSON says so (not that its lines
/// are no waypoints), and a line of 200 000 characters is quoted in part, with its length.
#[test]
fn a_wrong_file_as_a_mission_gets_a_short_message_that_says_what_it_is_not() {
    let long = "x".repeat(200_000);
    let cases = [
        (
            "wrong.plan",
            "waypoints\n1 2\n".to_string(),
            "wrong.plan: not a JSON .plan file: expected value at line 1 column 1",
        ),
        (
            "wrong.PLAN",
            format!("{long}\n"),
            "wrong.PLAN: not a JSON .plan file: expected value at line 1 column 1",
        ),
        (
            "long.txt",
            format!("{long}\n"),
            "long.txt: line 1: expected `x y` (metres, world frame): \"xxxxxxxxxx",
        ),
        (
            "long.waypoints",
            format!("QGC WPL 110\n{long}\n"),
            "long.waypoints: line 2: a QGC WPL line has 12 fields: \"xxxxxxxxxx",
        ),
    ];
    for (name, text, why) in cases {
        let (dir, file) = mission_file(name.split('.').next().unwrap(), &text);
        let named = dir.join(name);
        std::fs::rename(&file, &named).unwrap();
        let o = unconnected(&["mission", named.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(why), "{name}: {err}");
        assert!(err.len() < 300, "{name}: {} bytes: {err}", err.len());
        if name.starts_with("long") {
            assert!(err.contains("x… (200000 characters)"), "{name}: {err}");
        }
    }
}

/// Mission files an editor began with a byte order mark (U+FEFF) are read as without it, in
/// each of the three forms: taken, they get as far as the link (status 4, not 2).
#[test]
fn mission_files_begun_with_a_byte_order_mark_are_read_as_without_it() {
    let plan = r#"{"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": [
        {"type": "SimpleItem", "command": 16, "frame": 1, "doJumpId": 1, "autoContinue": true,
         "params": [0, 0, 0, null, 1.5, 2.5, 0]}]}}"#;
    let cases = [
        ("bom.txt", "1 2\n3 4\n".to_string()),
        (
            "bom.waypoints",
            "QGC WPL 110\n0\t1\t1\t16\t0\t0\t0\t0\t1.5\t2.5\t0\t1\n".to_string(),
        ),
        ("bom.plan", plan.to_string()),
    ];
    for (name, text) in cases {
        let (dir, file) = mission_file("bom", &format!("\u{feff}{text}"));
        let named = dir.join(name);
        std::fs::rename(&file, &named).unwrap();
        let args = ["--link", "udpin:127.0.0.1:0", "--connect-timeout", "0.5"];
        let o = ground(&[&args[..], &["mission", named.to_str().unwrap()]].concat());
        let err = String::from_utf8_lossy(&o.stderr);
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(o.status.code(), Some(4), "{name}: {err}");
        assert!(err.contains("no heartbeat from the robot"), "{name}: {err}");
    }
}

/// `robot sim --ground` on a free port for at most 60 s; killed when dropped.
struct SimulatedRobot(std::process::Child, u16);

impl SimulatedRobot {
    fn start() -> Self {
        let port = std::net::UdpSocket::bind("127.0.0.1:0")
            .and_then(|s| s.local_addr())
            .expect("a free port")
            .port();
        // The workspace's binaries are built side by side (`cargo build --workspace --bins`).
        let robot = std::path::PathBuf::from(env!("CARGO_BIN_EXE_ground")).with_file_name("robot");
        assert!(
            robot.exists(),
            "build the robot binary first: {}",
            robot.display()
        );
        let child = Command::new(robot)
            .args(["sim", "--ground", &format!("udpout:127.0.0.1:{port}")])
            .args(["--time-limit", "60"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("robot sim runs");
        SimulatedRobot(child, port)
    }

    fn ground(&self, args: &[&str]) -> (Option<i32>, String, String) {
        let link = format!("udpin:127.0.0.1:{}", self.1);
        let mut all = vec!["--link", &link, "--connect-timeout", "20"];
        all.extend_from_slice(args);
        let o = ground(&all);
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into(),
            String::from_utf8_lossy(&o.stderr).into(),
        )
    }
}

impl Drop for SimulatedRobot {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn param_lists_shows_and_sets_the_robots_parameters() {
    let robot = SimulatedRobot::start();
    let (code, out, err) = robot.ground(&["param"]);
    assert_eq!(code, Some(0), "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 18, "{out}");
    assert!(
        lines
            .iter()
            .any(|l| l.split_whitespace().eq(["GCS_TIMEOUT", "5"])),
        "{out}"
    );
    let (code, out, err) = robot.ground(&["param", "GCS_TIMEOUT", "7.5"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(
        out.split_whitespace().collect::<Vec<_>>(),
        ["GCS_TIMEOUT", "7.5"]
    );
    let (code, out, _) = robot.ground(&["param", "GCS_TIMEOUT"]);
    assert_eq!(
        (code, out.split_whitespace().nth(1)),
        (Some(0), Some("7.5"))
    );
    // Refused: read-only, and out of range; the robot's reason is passed on (status 5).
    let (code, _, err) = robot.ground(&["param", "WHEEL_BASE", "1"]);
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("WHEEL_BASE is read-only"), "{err}");
    let (code, _, err) = robot.ground(&["param", "GCS_TIMEOUT", "-3"]);
    assert_eq!(code, Some(5), "{err}");
    assert!(
        err.contains("kept GCS_TIMEOUT = 7.5") && err.contains("out of range"),
        "{err}"
    );
    // An unknown id gets no answer (status 4); a malformed one is refused at once (status 2).
    let (code, _, err) = robot.ground(&["param", "NO_SUCH_PARAM"]);
    assert_eq!(code, Some(4), "{err}");
    let (code, _, err) = robot.ground(&["param", "A_NAME_LONGER_THAN_16"]);
    assert_eq!(code, Some(2), "{err}");
}

/// `ground watch --json` on `robot`, and its output.
fn watch_json(robot: &SimulatedRobot) -> (std::process::Child, std::process::ChildStdout) {
    let link = format!("udpin:127.0.0.1:{}", robot.1);
    let mut watch = Command::new(env!("CARGO_BIN_EXE_ground"))
        .args([
            "--link",
            &link,
            "--connect-timeout",
            "20",
            "watch",
            "--json",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("ground watch runs");
    let out = watch.stdout.take().unwrap();
    (watch, out)
}

/// The next message of `kind` the robot sends, as `ground watch --json` prints it.
fn next_message(robot: &SimulatedRobot, kind: &str) -> serde_json::Value {
    use std::io::BufRead;
    let (mut watch, out) = watch_json(robot);
    let heartbeat = std::io::BufReader::new(out)
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(&l.expect("a line")).expect("JSON"))
        .find(|v| v["type"] == kind);
    let _ = watch.kill();
    let _ = watch.wait();
    heartbeat.expect("a message of that kind")
}

#[test]
fn rtl_drives_the_robot_back_to_its_start() {
    let robot = SimulatedRobot::start();
    let (code, _, err) = robot.ground(&["goto", "3", "6", "--no-wait"]);
    assert_eq!(code, Some(0), "{err}");
    std::thread::sleep(std::time::Duration::from_secs(4));
    let at = |p: &serde_json::Value| (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap());
    // LOCAL_POSITION_NED: x north, y east; the paper world starts at (0.9, 0.9).
    let (n, e) = at(&next_message(&robot, "LOCAL_POSITION_NED"));
    let away = ((n - 0.9).powi(2) + (e - 0.9).powi(2)).sqrt();
    assert!(away > 0.5, "only {away} m from the start");
    let (code, out, err) = robot.ground(&["rtl", "--timeout", "60"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "home reached");
    assert!(err.contains("returning to 0.90 0.90"), "{err}");
    let (n, e) = at(&next_message(&robot, "LOCAL_POSITION_NED"));
    let home = ((n - 0.9).powi(2) + (e - 0.9).powi(2)).sqrt();
    assert!(home < 0.5, "{home} m from the start");
    let hb = next_message(&robot, "HEARTBEAT");
    assert_eq!(
        (&hb["mode"], &hb["armed"]),
        (&"RTL".into(), &true.into()),
        "{hb}"
    );
}

/// A folder of this test process's own, named `name`, holding the file `name.waypoints` with
/// `text`; the caller removes the folder.
fn mission_file(name: &str, text: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("agvnav-ground-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(format!("{name}.waypoints"));
    std::fs::write(&file, text).unwrap();
    (dir, file)
}

#[test]
fn a_mission_that_ends_with_return_to_launch_comes_back_to_the_start() {
    let robot = SimulatedRobot::start();
    // A waypoint 1.2 m east of the start (frame 1: north, east), then RTL (frame 2, no
    // position), as a ground station's "return at the end" writes it.
    let (dir, file) = mission_file(
        "there-and-back",
        "QGC WPL 110\n0\t1\t1\t16\t0\t0\t0\t0\t0.9\t2.1\t0\t1\n\
         1\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1\n",
    );
    let (code, out, err) = robot.ground(&["mission", file.to_str().unwrap(), "--timeout", "60"]);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "mission complete");
    assert!(
        err.contains("reached waypoint 0") && err.contains("reached waypoint 1"),
        "{err}"
    );
    let p = next_message(&robot, "LOCAL_POSITION_NED");
    let (n, e) = (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap());
    let home = ((n - 0.9).powi(2) + (e - 0.9).powi(2)).sqrt();
    assert!(home < 0.5, "{home} m from the start");
}

#[test]
fn a_mission_s_speed_items_go_to_the_robot_and_one_may_end_it() {
    let robot = SimulatedRobot::start();
    // A mission speed of 0.2 m/s (DO_CHANGE_SPEED, frame 2, no position), the waypoint 1.2 m
    // east of the start, and the cap lifted as the last item: the mission ends after it.
    let (dir, file) = mission_file(
        "slow",
        "QGC WPL 110\n0\t1\t2\t178\t1\t0.2\t-1\t0\t0\t0\t0\t1\n\
         1\t0\t1\t16\t0\t0\t0\t0\t0.9\t2.1\t0\t1\n\
         2\t0\t2\t178\t1\t-2\t-1\t0\t0\t0\t0\t1\n",
    );
    let (code, out, err) = robot.ground(&["mission", file.to_str().unwrap(), "--timeout", "60"]);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "mission complete");
    assert!(err.contains("speed limit 0.20 m/s"), "{err}");
    assert!(err.contains("reached waypoint 1"), "{err}");
    assert!(err.contains("speed limit lifted"), "{err}");
    let hb = next_message(&robot, "HEARTBEAT");
    assert_eq!(hb["mode"], "HOLD", "{hb}");
}

#[test]
fn a_patrol_mission_drives_its_route_again_after_the_jump_and_then_completes() {
    let robot = SimulatedRobot::start();
    // Two waypoints on the open floor east of the start (north, east in metres), then a jump
    // back to the first (MAV_CMD_DO_JUMP 177: item 0, once more): the route twice, then done.
    let (dir, file) = mission_file(
        "patrol",
        "QGC WPL 110\n0\t1\t1\t16\t0\t0\t0\t0\t0.9\t1.9\t0\t1\n\
         1\t0\t1\t16\t0\t0\t0\t0\t1.9\t1.9\t0\t1\n\
         2\t0\t2\t177\t0\t1\t0\t0\t0\t0\t0\t1\n",
    );
    let (code, out, err) = robot.ground(&["mission", file.to_str().unwrap(), "--timeout", "55"]);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "mission complete");
    let reached: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("reached waypoint "))
        .collect();
    assert_eq!(
        reached,
        [
            "reached waypoint 0",
            "reached waypoint 1",
            "reached waypoint 0",
            "reached waypoint 1"
        ],
        "{err}"
    );
    // It ends at the second waypoint, holding.
    let p = next_message(&robot, "LOCAL_POSITION_NED");
    let (n, e) = (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap());
    let off = ((n - 1.9).powi(2) + (e - 1.9).powi(2)).sqrt();
    assert!(off < 0.5, "{off} m from the last waypoint");
}

#[test]
fn disarm_stops_a_robot_that_a_goto_armed() {
    let robot = SimulatedRobot::start();
    let (code, _, err) = robot.ground(&["goto", "3", "6", "--no-wait"]);
    assert_eq!(code, Some(0), "{err}");
    let hb = next_message(&robot, "HEARTBEAT");
    assert_eq!(
        (&hb["mode"], &hb["armed"]),
        (&"GUIDED".into(), &true.into()),
        "{hb}"
    );
    let (code, out, err) = robot.ground(&["disarm"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "disarmed");
    // Still in GUIDED with its goal, but disarmed: it stays where it is.
    let hb = next_message(&robot, "HEARTBEAT");
    assert_eq!(
        (&hb["mode"], &hb["armed"]),
        (&"GUIDED".into(), &false.into()),
        "{hb}"
    );
    std::thread::sleep(std::time::Duration::from_secs(1));
    let at = |p: &serde_json::Value| (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap());
    let before = at(&next_message(&robot, "LOCAL_POSITION_NED"));
    std::thread::sleep(std::time::Duration::from_secs(2));
    let after = at(&next_message(&robot, "LOCAL_POSITION_NED"));
    assert_eq!(before, after);
}

#[test]
fn speed_caps_a_driving_robot_until_it_is_lifted() {
    let robot = SimulatedRobot::start();
    let (code, _, err) = robot.ground(&["goto", "3", "6", "--no-wait"]);
    assert_eq!(code, Some(0), "{err}");
    let (code, out, err) = robot.ground(&["speed", "0.1"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "speed limit 0.1 m/s");
    assert!(
        err.contains("speed limit 0.10 m/s"),
        "the robot's text: {err}"
    );
    // Slowed within a second; then 2 s at 0.1 m/s at most (the telemetry's positions are f32).
    std::thread::sleep(std::time::Duration::from_secs(1));
    let at = |p: &serde_json::Value| (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap());
    let (before, t0) = (
        at(&next_message(&robot, "LOCAL_POSITION_NED")),
        std::time::Instant::now(),
    );
    std::thread::sleep(std::time::Duration::from_secs(2));
    let after = at(&next_message(&robot, "LOCAL_POSITION_NED"));
    let moved = models::fmath::hypot(after.0 - before.0, after.1 - before.1);
    let secs = t0.elapsed().as_secs_f64() + 0.3;
    assert!(moved > 0.02 && moved <= 0.1 * secs, "{moved} m in {secs} s");
    let (code, out, err) = robot.ground(&["speed", "--lift"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "speed limit lifted");
    // Bad speeds never reach the robot.
    for bad in [
        &["speed", "0"][..],
        &["speed", "nan"],
        &["speed", "fast"],
        &["speed"],
    ] {
        let o = ground(bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
    }
}

#[test]
fn watch_prints_the_robots_telemetry_as_json_lines() {
    use std::io::BufRead;
    let robot = SimulatedRobot::start();
    let (mut watch, out) = watch_json(&robot);
    let mut seen = std::collections::BTreeMap::new();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    for line in std::io::BufReader::new(out).lines() {
        let line = line.expect("a line");
        let v: serde_json::Value =
            serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"));
        let kind = v["type"].as_str().unwrap_or("").to_string();
        seen.insert(kind, v);
        let wanted = [
            "HEARTBEAT",
            "LOCAL_POSITION_NED",
            "SYS_STATUS",
            "MISSION_CURRENT",
        ];
        if wanted.iter().all(|k| seen.contains_key(*k)) || std::time::Instant::now() > deadline {
            break;
        }
    }
    let _ = watch.kill();
    let _ = watch.wait();
    assert_eq!(seen["HEARTBEAT"]["mode"], "HOLD", "{seen:?}");
    let p = &seen["LOCAL_POSITION_NED"];
    let (x, y) = (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap());
    assert!(
        (x - 0.9).abs() < 0.05 && (y - 0.9).abs() < 0.05,
        "the paper world's start: {p}"
    );
    assert_eq!(seen["SYS_STATUS"]["odometry_refused"], 0, "{seen:?}");
    let m = &seen["MISSION_CURRENT"];
    assert_eq!(
        (m["total"].as_u64(), m["state"].as_str()),
        (Some(0), Some("no_mission"))
    );
}

#[test]
fn a_parameter_value_that_is_no_finite_f32_is_refused_before_connecting() {
    for v in ["nan", "inf", "1e39", "-1e39", "many"] {
        let o = unconnected(&["param", "CONTROL_RATE", v]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{v}: {err}");
        assert!(err.contains(v) && err.contains("VALUE"), "{v}: {err}");
    }
}

#[test]
fn a_tcp_robot_that_refuses_the_connection_does_not_answer() {
    // Nothing listens on the port any more: the robot is not there (4), not bad input (2).
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let link = format!("tcpout:127.0.0.1:{port}");
    let o = ground(&["--link", &link, "stop"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains(&format!("the robot does not answer on {link}")),
        "{err}"
    );
}

#[test]
fn a_tcp_robot_that_never_takes_the_connection_is_given_up_at_the_connect_timeout() {
    // A listener that accepts nothing, its queue filled: a further connection waits (its
    // handshake unanswered), as one to a robot whose board hangs would.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let mut held = Vec::new();
    let full = (0..4096).any(|_| {
        match std::net::TcpStream::connect_timeout(&addr, std::time::Duration::from_millis(100)) {
            Ok(s) => {
                held.push(s);
                false
            }
            Err(_) => true,
        }
    });
    assert!(full, "the listener's queue never filled");
    let link = format!("tcpout:{addr}");
    let start = std::time::Instant::now();
    let o = ground(&["--link", &link, "--connect-timeout", "0.5", "stop"]);
    let waited = start.elapsed();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains(&format!("the robot does not answer on {link} within 0.5 s")),
        "{err}"
    );
    assert!(waited.as_secs_f64() < 10.0, "{waited:?}");
    drop(held);
}

#[test]
fn pause_holds_a_driving_robot_and_continue_takes_it_on() {
    let robot = SimulatedRobot::start();
    let (code, _, err) = robot.ground(&["goto", "3", "6", "--no-wait"]);
    assert_eq!(code, Some(0), "{err}");
    let (code, out, err) = robot.ground(&["pause"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "paused");
    let hb = next_message(&robot, "HEARTBEAT");
    assert_eq!(hb["mode"], "HOLD", "{hb}");
    let (code, out, err) = robot.ground(&["continue"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "continuing");
    let hb = next_message(&robot, "HEARTBEAT");
    assert_eq!(hb["mode"], "GUIDED", "{hb}");
    // Nothing is paused now: the robot refuses (status 5).
    let (code, _, err) = robot.ground(&["continue"]);
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("DO_PAUSE_CONTINUE"), "{err}");
}

#[test]
fn rate_sets_shows_and_turns_off_a_telemetry_message() {
    let robot = SimulatedRobot::start();
    // The default: the telemetry rate, 4 Hz; by name in any case, or by id.
    let (code, out, err) = robot.ground(&["rate", "global_position_int"]);
    assert_eq!(
        (code, out.trim()),
        (Some(0), "GLOBAL_POSITION_INT 4 Hz"),
        "{err}"
    );
    let (code, out, err) = robot.ground(&["rate", "74", "10"]);
    assert_eq!((code, out.trim()), (Some(0), "VFR_HUD 10 Hz"), "{err}");
    let (code, out, err) = robot.ground(&["rate", "VFR_HUD"]);
    assert_eq!((code, out.trim()), (Some(0), "VFR_HUD 10 Hz"), "{err}");
    let (code, out, err) = robot.ground(&["rate", "ATTITUDE", "--off"]);
    assert_eq!((code, out.trim()), (Some(0), "ATTITUDE off"), "{err}");
    // Watched for two seconds: VFR_HUD at about 10 Hz, no ATTITUDE.
    let (mut watch, stdout) = watch_json(&robot);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    // The first second may catch the end of the link's start.
    std::thread::sleep(std::time::Duration::from_secs(1));
    while rx.try_recv().is_ok() {}
    std::thread::sleep(std::time::Duration::from_secs(2));
    let lines: Vec<String> = rx.try_iter().collect();
    let _ = watch.kill();
    let _ = watch.wait();
    let count = |kind: &str| {
        lines
            .iter()
            .filter(|l| l.contains(&format!("\"type\":\"{kind}\"")))
            .count()
    };
    assert!((16..=24).contains(&count("VFR_HUD")), "{lines:?}");
    assert_eq!(count("ATTITUDE"), 0, "{lines:?}");
    assert!(count("HEARTBEAT") >= 1, "{lines:?}");
    let (code, out, err) = robot.ground(&["rate", "ATTITUDE", "--default"]);
    assert_eq!((code, out.trim()), (Some(0), "ATTITUDE 4 Hz"), "{err}");
    // Refused by the robot (status 5): the heartbeat, and a message it does not stream.
    let (code, _, err) = robot.ground(&["rate", "HEARTBEAT", "2"]);
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("the heartbeat keeps its 1 Hz"), "{err}");
    let (code, _, err) = robot.ground(&["rate", "GPS_RAW_INT", "1"]);
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("UNSUPPORTED"), "{err}");
    // A message it does not stream is said so.
    let (code, out, err) = robot.ground(&["rate", "HOME_POSITION"]);
    assert_eq!(
        (code, out.trim()),
        (Some(0), "HOME_POSITION not sent"),
        "{err}"
    );
}

#[test]
fn a_bad_message_or_rate_is_refused_before_connecting() {
    for (args, says) in [
        (
            vec!["rate", "NO_SUCH_MESSAGE"],
            "not a MAVLink message name or id",
        ),
        (
            vec!["rate", "99999"],
            "not a message of MAVLink's common set",
        ),
        (vec!["rate", "VFR_HUD", "0"], "[1e-9, 10000] Hz"),
        (vec!["rate", "VFR_HUD", "20000"], "[1e-9, 10000] Hz"),
        (vec!["rate", "VFR_HUD", "nan"], "[1e-9, 10000] Hz"),
        (vec!["rate", "VFR_HUD", "fast"], "not a number"),
        (vec!["rate", "VFR_HUD", "5", "--off"], "cannot be used with"),
        (
            vec!["rate", "VFR_HUD", "--off", "--default"],
            "cannot be used with",
        ),
    ] {
        let o = unconnected(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

#[test]
fn download_writes_the_robots_mission_as_a_file_mission_takes_again_and_clear_clears_it() {
    let robot = SimulatedRobot::start();
    // Nothing uploaded yet: the header alone, and a word on stderr.
    let (code, out, err) = robot.ground(&["download", "-"]);
    assert_eq!((code, out.trim()), (Some(0), "QGC WPL 110"), "{err}");
    assert!(err.contains("the robot holds no mission"), "{err}");
    // A speed, two waypoints (north, east in metres), a return home and a waypoint by latitude
    // and longitude (frame 3), which comes back in degrees as it went.
    let (dir, file) = mission_file(
        "download",
        "QGC WPL 110\n0\t1\t2\t178\t1\t0.25\t-1\t0\t0\t0\t0\t1\n\
         1\t0\t1\t16\t0\t0\t0\t0\t0.9\t2.1\t0\t1\n\
         2\t0\t1\t16\t0\t0\t0\t0\t1.6\t2.5\t0\t1\n\
         3\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1\n\
         4\t0\t3\t16\t0\t0\t0\t0\t0.0000081\t0.0000171\t0\t1\n",
    );
    let (code, _, err) = robot.ground(&["mission", file.to_str().unwrap(), "--no-wait"]);
    assert_eq!(code, Some(0), "{err}");
    let (code, _, err) = robot.ground(&["stop"]);
    assert_eq!(code, Some(0), "{err}");
    let got = dir.join("got.waypoints");
    let (code, out, err) = robot.ground(&["download", got.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(
        out.trim(),
        format!("5 mission items written to {}", got.display())
    );
    let text = std::fs::read_to_string(&got).unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split('\t').collect())
        .collect();
    assert_eq!(text.lines().next(), Some("QGC WPL 110"), "{text}");
    // seq, frame, command, params 1 and 2, x, y (the current flag is where the mission stands).
    let fields = |r: &Vec<&str>| [r[0], r[2], r[3], r[4], r[5], r[8], r[9]].map(String::from);
    assert_eq!(
        rows.iter().map(fields).collect::<Vec<_>>(),
        [
            ["0", "2", "178", "1", "0.25", "0", "0"],
            ["1", "1", "16", "0", "0", "0.9", "2.1"],
            ["2", "1", "16", "0", "0", "1.6", "2.5"],
            ["3", "2", "20", "0", "0", "0", "0"],
            ["4", "3", "16", "0", "0", "0.0000081", "0.0000171"],
        ]
        .map(|r| r.map(String::from)),
        "{text}"
    );
    // To standard output the same, and the file goes up again.
    let (code, out, err) = robot.ground(&["download", "-"]);
    assert_eq!((code, out.as_str()), (Some(0), text.as_str()), "{err}");
    let (code, _, err) = robot.ground(&["mission", got.to_str().unwrap(), "--no-wait"]);
    assert_eq!(code, Some(0), "{err}");
    // Cleared while it runs: the robot holds, and holds no mission.
    let (code, out, err) = robot.ground(&["clear"]);
    assert_eq!((code, out.trim()), (Some(0), "mission cleared"), "{err}");
    let hb = next_message(&robot, "HEARTBEAT");
    assert_eq!(hb["mode"], "HOLD", "{hb}");
    let (code, out, err) = robot.ground(&["download", "-"]);
    assert_eq!((code, out.trim()), (Some(0), "QGC WPL 110"), "{err}");
    // A folder that is not there: the download is not written (status 2).
    let nowhere = dir.join("no-such-folder").join("m.waypoints");
    let (code, _, err) = robot.ground(&["download", nowhere.to_str().unwrap()]);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("cannot write the mission to"), "{err}");
}
