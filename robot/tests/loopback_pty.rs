//! The binaries as on hardware: `robot board --pty` (the virtual board on a pseudo-terminal),
//! `robot run --board serial:PTY:115200 --ground udpout:127.0.0.1:PORT`, and `ground goto` over
//! UDP on 127.0.0.1 to the goal of the `paper` world, `ground mission` over three waypoints;
//! then a signed ground link refuses an unsigned ground station.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn free_udp_port() -> u16 {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    s.local_addr().expect("addr").port()
}

/// A child process killed when dropped, and the temporary folder it used, removed after it
/// (only dropped, never read).
struct Kill(Child, #[allow(dead_code)] Option<tempfile::TempDir>);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A fresh temporary folder, removed when dropped.
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("agvnav-{name}-"))
        .tempdir()
        .expect("a temporary folder")
}

fn ground_bin() -> std::path::PathBuf {
    // The ground binary sits beside the robot binary in the same target directory.
    let robot = std::path::PathBuf::from(env!("CARGO_BIN_EXE_robot"));
    robot.with_file_name("ground")
}

fn start_board(secs: u32) -> (Kill, String) {
    let mut board = Command::new(env!("CARGO_BIN_EXE_robot"))
        .args(["board", "--pty", "--duration", &secs.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("robot board");
    let mut line = String::new();
    BufReader::new(board.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("pty path");
    (Kill(board, None), line.trim().to_string())
}

fn start_robot(pty: &str, port: u16, extra: &[&str], secs: u32) -> Kill {
    let tmp = scratch("pty");
    let cfg = tmp.path().join("robot.toml");
    // The paper world starts at (0.9, 0.9) facing north.
    std::fs::write(&cfg, "[runtime]\nstart = [0.9, 0.9, 1.5707963267948966]\n").expect("cfg");
    let mut args = vec![
        "run".to_string(),
        "--board".into(),
        format!("serial:{pty}:115200"),
        "--ground".into(),
        format!("udpout:127.0.0.1:{port}"),
        "--config".into(),
        cfg.display().to_string(),
        "--duration".into(),
        secs.to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    Kill(
        Command::new(env!("CARGO_BIN_EXE_robot"))
            .args(&args)
            .stderr(Stdio::null())
            .spawn()
            .expect("robot run"),
        Some(tmp),
    )
}

#[test]
fn ground_goto_over_udp_reaches_the_paper_goal_through_a_pty() {
    if !ground_bin().exists() {
        panic!("build the ground binary first (cargo build -p ground)");
    }
    let (_board, pty) = start_board(170);
    let port = free_udp_port();
    let _robot = start_robot(&pty, port, &[], 165);
    let out = Command::new(ground_bin())
        .args([
            "--link",
            &format!("udpin:127.0.0.1:{port}"),
            "goto",
            "5.1",
            "7.1",
            "--timeout",
            "150",
        ])
        .output()
        .expect("ground");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "ground goto failed: {err}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("reached 5.1 7.1"));
}

#[test]
fn a_mission_of_three_waypoints_over_the_pty_reports_each_reached() {
    let (_board, pty) = start_board(100);
    let port = free_udp_port();
    let maps = scratch("run-map");
    let yaml = maps.path().join("floor.yaml");
    let mut robot = start_robot(&pty, port, &["--save-map", yaml.to_str().unwrap()], 95);
    let tmp = scratch("mission");
    let file = tmp.path().join("mission.txt");
    // East of the start, north, east again: open floor of the paper world.
    std::fs::write(&file, "1.9 0.9\n1.9 1.9\n2.9 1.9\n").expect("mission");
    let out = Command::new(ground_bin())
        .args(["--link", &format!("udpin:127.0.0.1:{port}"), "mission"])
        .arg(&file)
        .args(["--timeout", "80"])
        .output()
        .expect("ground");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "ground mission failed: {err}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("mission complete"));
    // One line per MISSION_ITEM_REACHED (the robot's STATUSTEXT lines start with "robot: ").
    let reached: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("reached waypoint "))
        .collect();
    assert_eq!(
        reached,
        [
            "reached waypoint 0",
            "reached waypoint 1",
            "reached waypoint 2"
        ],
        "{err}"
    );
    // Stopped as a service manager stops it: on the way out it writes the map it built, which
    // reads back as a map_server map with the walls it saw.
    assert!(Command::new("kill")
        .args(["-TERM", &robot.0.id().to_string()])
        .status()
        .expect("kill")
        .success());
    assert!(robot.0.wait().expect("robot run").success());
    let y = models::mapfile::parse_map_yaml(&std::fs::read_to_string(&yaml).expect("the map"))
        .expect("its YAML");
    assert_eq!(y.image, "floor.pgm");
    let pgm = std::fs::read(maps.path().join("floor.pgm")).expect("its image");
    let map = models::mapfile::known_map_from_pgm(&pgm, &y).expect("the map reads back");
    let walls = map.blocked.data().iter().filter(|&&b| b).count();
    assert!(walls >= 10, "{walls} obstacle cells");
}

#[test]
fn a_signed_robot_ignores_an_unsigned_ground_and_answers_a_signed_one() {
    let (_board, pty) = start_board(40);
    let port = free_udp_port();
    let tmp = scratch("key");
    let dir = tmp.path();
    let key = dir.join("key");
    std::fs::write(&key, "a passphrase for the test\n").expect("key");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    }
    let k = key.display().to_string();
    let _robot = start_robot(&pty, port, &["--signing-key", &k], 35);
    let link = format!("udpin:127.0.0.1:{port}");
    // Unsigned: the robot's signed heartbeats are refused here, and nothing it sends counts.
    let out = Command::new(ground_bin())
        .args(["--link", &link, "--connect-timeout", "3", "--signing-key"])
        .arg(dir.join("missing"))
        .arg("stop")
        .output()
        .expect("ground");
    assert_eq!(
        out.status.code(),
        Some(2),
        "a missing key file is bad input"
    );
    std::thread::sleep(Duration::from_millis(200));
    let wrong = dir.join("wrong");
    std::fs::write(&wrong, "another passphrase\n").expect("key");
    let out = Command::new(ground_bin())
        .args(["--link", &link, "--connect-timeout", "3", "--signing-key"])
        .arg(&wrong)
        .arg("stop")
        .output()
        .expect("ground");
    assert_eq!(
        out.status.code(),
        Some(4),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("signature check"));
    let out = Command::new(ground_bin())
        .args(["--link", &link, "--signing-key", &k, "stop"])
        .output()
        .expect("ground");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("holding"));
}

#[test]
fn a_robot_killed_while_driving_leaves_the_map_it_last_wrote() {
    let (_board, pty) = start_board(70);
    let port = free_udp_port();
    let maps = scratch("run-map-every");
    let yaml = maps.path().join("floor.yaml");
    let y = yaml.to_str().unwrap();
    let mut robot = start_robot(&pty, port, &["--save-map", y, "--save-map-every", "1"], 65);
    let out = Command::new(ground_bin())
        .args(["--link", &format!("udpin:127.0.0.1:{port}"), "goto"])
        .args(["5.1", "7.1", "--no-wait"])
        .output()
        .expect("ground");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The files are there from the start (the check that they can be written) but empty until
    // the first map goes in, a second or so into the drive.
    let written = || std::fs::metadata(&yaml).is_ok_and(|m| m.len() > 0);
    let t0 = std::time::Instant::now();
    while !written() && t0.elapsed() < Duration::from_secs(40) {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(written(), "no map written while the robot drives");
    assert!(
        robot.0.try_wait().expect("robot run").is_none(),
        "still running"
    );
    // Then killed, with no chance to write on its way out: the map it last wrote stays whole.
    std::thread::sleep(Duration::from_millis(1500));
    robot.0.kill().expect("kill");
    robot.0.wait().expect("robot run");
    let y = models::mapfile::parse_map_yaml(&std::fs::read_to_string(&yaml).expect("the map"))
        .expect("its YAML");
    let pgm = std::fs::read(maps.path().join("floor.pgm")).expect("its image");
    let map = models::mapfile::known_map_from_pgm(&pgm, &y).expect("the map reads back");
    assert!(map.blocked.width() * map.blocked.height() > 0);
}
