//! `ground` against a fake robot that misbehaves: a UDP socket speaking MAVLink 2 through the
//! robot library's codec, answering (or not) as each test tells it.

#![allow(deprecated)]

use mavlink::dialects::common::*;
use robot::codec::{Decoder, Encoder};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The fake robot's side of the link.
struct Fake {
    sock: UdpSocket,
    dec: Decoder,
    encs: Vec<((u8, u8), Encoder)>,
    peer: Option<SocketAddr>,
    /// Custom mode its heartbeat reports.
    mode: u32,
    /// Whether its heartbeat reports it armed.
    armed: bool,
    /// Sends nothing while set (a robot out of radio range).
    mute: bool,
}

impl Fake {
    fn bind() -> (Fake, u16) {
        let sock = UdpSocket::bind("127.0.0.1:0").expect("a port");
        sock.set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        let port = sock.local_addr().unwrap().port();
        let fake = Fake {
            sock,
            dec: Decoder::new(),
            encs: Vec::new(),
            peer: None,
            mode: 4,
            armed: false,
            mute: false,
        };
        (fake, port)
    }

    /// Sends `m` as (`sys`, `comp`).
    fn send_as(&mut self, sys: u8, comp: u8, m: &MavMessage) {
        let i = match self.encs.iter().position(|(k, _)| *k == (sys, comp)) {
            Some(i) => i,
            None => {
                self.encs.push(((sys, comp), Encoder::new(sys, comp)));
                self.encs.len() - 1
            }
        };
        let bytes = self.encs[i].1.encode(m, 0);
        self.raw(&bytes);
    }

    /// Sends `m` as the robot (system 1, component 1).
    fn send(&mut self, m: &MavMessage) {
        self.send_as(1, 1, m);
    }

    fn raw(&mut self, bytes: &[u8]) {
        if self.mute {
            return;
        }
        if let Some(p) = self.peer {
            let _ = self.sock.send_to(bytes, p);
        }
    }

    fn heartbeat(&mut self) -> MavMessage {
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode,
            mavtype: MavType::MAV_TYPE_GROUND_ROVER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            base_mode,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    /// Messages from the ground station received within the read timeout.
    fn recv(&mut self) -> Vec<MavMessage> {
        let mut buf = [0u8; 2048];
        if let Ok((n, from)) = self.sock.recv_from(&mut buf) {
            self.peer = Some(from);
            self.dec.push(&buf[..n]);
        }
        let mut out = Vec::new();
        while let Some(f) = self.dec.next_frame() {
            if let Ok(m) = f.message() {
                out.push(m);
            }
        }
        out
    }
}

/// What the fake robot does: called with each message from the ground station (`Some`) and
/// after each heartbeat it sent (`None`, every 0.5 s).
type Behaviour = Box<dyn FnMut(&mut Fake, Option<&MavMessage>) + Send>;

/// Runs the fake robot in a thread until the returned flag is set.
fn start(
    mut fake: Fake,
    heartbeat: bool,
    mut behave: Behaviour,
) -> (Arc<AtomicBool>, std::thread::JoinHandle<()>) {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let h = std::thread::spawn(move || {
        let mut next_hb = Instant::now();
        while !s.load(Ordering::Relaxed) {
            for m in fake.recv() {
                behave(&mut fake, Some(&m));
            }
            if Instant::now() >= next_hb {
                next_hb = Instant::now() + Duration::from_millis(500);
                if heartbeat {
                    let hb = fake.heartbeat();
                    fake.send(&hb);
                }
                behave(&mut fake, None);
            }
        }
    });
    (stop, h)
}

/// `ground ARGS`, its outputs piped, against a fake robot behaving as `behave` (running until
/// the returned flag is set).
fn spawn_against(
    args: &[&str],
    heartbeat: bool,
    behave: Behaviour,
) -> (
    std::process::Child,
    Arc<AtomicBool>,
    std::thread::JoinHandle<()>,
) {
    let (fake, port) = Fake::bind();
    let (stop, h) = start(fake, heartbeat, behave);
    let link = format!("udpout:127.0.0.1:{port}");
    let mut all = vec!["--link", &link, "--connect-timeout", "3"];
    all.extend_from_slice(args);
    let child = Command::new(env!("CARGO_BIN_EXE_ground"))
        .args(&all)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("ground runs");
    (child, stop, h)
}

/// Waits for `child` to end, killing it after a minute (a ground that hangs: its status is
/// then None).
fn end_within_a_minute(child: &mut std::process::Child) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while child.try_wait().expect("ground runs").is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
}

/// Runs `ground ARGS` against a fake robot behaving as `behave`: its status, stdout, stderr.
fn against(args: &[&str], heartbeat: bool, behave: Behaviour) -> (Option<i32>, String, String) {
    let (mut child, stop, h) = spawn_against(args, heartbeat, behave);
    end_within_a_minute(&mut child);
    let o = child.wait_with_output().expect("ground's output");
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        target_system: 255,
        target_component: 190,
        ..Default::default()
    })
}

/// Answers every COMMAND_LONG with `result`.
fn answering(result: MavResult) -> Behaviour {
    Box::new(move |f, m| {
        if let Some(MavMessage::COMMAND_LONG(c)) = m {
            f.send(&ack(c.command, result));
        }
    })
}

#[test]
fn a_robot_that_never_acks_is_reported_as_not_answering() {
    let (code, _, err) = against(&["stop"], true, Box::new(|_, _| {}));
    assert_eq!(code, Some(4), "{err}");
    assert!(err.contains("did not answer MAV_CMD_DO_SET_MODE"), "{err}");
}

#[test]
fn an_ack_for_another_command_is_not_taken() {
    let (code, _, err) = against(
        &["stop"],
        true,
        Box::new(|f, m| {
            if let Some(MavMessage::COMMAND_LONG(_)) = m {
                f.send(&ack(
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    MavResult::MAV_RESULT_ACCEPTED,
                ));
            }
        }),
    );
    assert_eq!(code, Some(4), "{err}");
}

#[test]
fn a_refusal_names_the_command_and_the_result() {
    for (result, name) in [
        (MavResult::MAV_RESULT_DENIED, "MAV_RESULT_DENIED"),
        (MavResult::MAV_RESULT_UNSUPPORTED, "MAV_RESULT_UNSUPPORTED"),
        (MavResult::MAV_RESULT_FAILED, "MAV_RESULT_FAILED"),
    ] {
        let (code, _, err) = against(&["stop"], true, answering(result));
        assert_eq!(code, Some(5), "{err}");
        assert!(
            err.contains("MAV_CMD_DO_SET_MODE") && err.contains(name),
            "{err}"
        );
    }
}

#[test]
fn accepted_stop_exits_0() {
    let (code, out, err) = against(&["stop"], true, answering(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "holding");
}

#[test]
fn other_systems_heartbeats_and_acks_are_not_the_robots() {
    // Another vehicle and another ground station heartbeat; the robot never does.
    let (code, _, err) = against(
        &["stop"],
        false,
        Box::new(|f, m| {
            if m.is_none() {
                let hb = f.heartbeat();
                f.send_as(2, 1, &hb);
                f.send_as(1, 2, &hb);
                f.send_as(255, 190, &robot::gcs::heartbeat());
            }
        }),
    );
    assert_eq!(code, Some(4), "{err}");
    assert!(err.contains("no heartbeat from the robot"), "{err}");
    // Another vehicle refuses; the robot accepts.
    let (code, _, err) = against(
        &["stop"],
        true,
        Box::new(|f, m| {
            if let Some(MavMessage::COMMAND_LONG(c)) = m {
                f.send_as(2, 1, &ack(c.command, MavResult::MAV_RESULT_DENIED));
                f.send(&ack(c.command, MavResult::MAV_RESULT_ACCEPTED));
            }
        }),
    );
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn garbage_and_truncated_frames_on_the_link_cost_nothing() {
    let (code, _, err) = against(
        &["stop"],
        true,
        Box::new(|f, m| {
            if m.is_none() {
                f.raw(&[0xfd, 0xfd, 0x00, 0x13, 0x55, 0xfe, 0xfd]);
                // A truncated frame claiming a long payload.
                let hb = f.heartbeat();
                let mut e = Encoder::new(1, 1);
                let mut b = e.encode(&hb, 0);
                b[1] = 200;
                f.raw(&b);
                f.raw(&(0..=255u8).collect::<Vec<_>>());
            }
            if let Some(MavMessage::COMMAND_LONG(c)) = m {
                f.raw(&[0xfd, 9, 0, 0]);
                f.send(&ack(c.command, MavResult::MAV_RESULT_ACCEPTED));
            }
        }),
    );
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn in_progress_is_not_a_refusal() {
    let (code, _, err) = against(
        &["stop"],
        true,
        Box::new(|f, m| {
            if let Some(MavMessage::COMMAND_LONG(c)) = m {
                f.send(&ack(c.command, MavResult::MAV_RESULT_IN_PROGRESS));
                f.send(&ack(c.command, MavResult::MAV_RESULT_ACCEPTED));
            }
        }),
    );
    assert_eq!(code, Some(0), "{err}");
    // Only ever in progress: no answer (status 4), said so.
    let (code, _, err) = against(
        &["stop"],
        true,
        answering(MavResult::MAV_RESULT_IN_PROGRESS),
    );
    assert_eq!(code, Some(4), "{err}");
    assert!(
        err.contains("began MAV_CMD_DO_SET_MODE but did not say it finished"),
        "{err}"
    );
}

/// A mission file of `n` waypoints.
fn mission_file(tag: &str, n: usize) -> std::path::PathBuf {
    let p = std::env::temp_dir().join(format!(
        "agvnav-misbehaving-{}-{tag}.txt",
        std::process::id()
    ));
    let text: String = (0..n).map(|i| format!("{i} 1\n")).collect();
    std::fs::write(&p, text).unwrap();
    p
}

fn request(seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: 255,
        target_component: 190,
        ..Default::default()
    })
}

fn mission_ack(t: MavMissionResult) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 255,
        target_component: 190,
        mavtype: t,
        ..Default::default()
    })
}

#[test]
fn mission_upload_misbehaviours() {
    let file = mission_file("upload", 2);
    let f = file.to_str().unwrap();
    // Out of range.
    let (code, _, err) = against(
        &["mission", f, "--no-wait"],
        true,
        Box::new(|f, m| {
            if let Some(MavMessage::MISSION_COUNT(_)) = m {
                f.send(&request(7));
            }
        }),
    );
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("item 7 of 2"), "{err}");
    // Refused with a result.
    let (code, _, err) = against(
        &["mission", f, "--no-wait"],
        true,
        Box::new(|f, m| {
            if let Some(MavMessage::MISSION_COUNT(_)) = m {
                f.send(&mission_ack(MavMissionResult::MAV_MISSION_NO_SPACE));
            }
        }),
    );
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("MAV_MISSION_NO_SPACE"), "{err}");
    // Accepted after the first of the two items: the robot holds part of the mission.
    let (code, _, err) = against(
        &["mission", f, "--no-wait"],
        true,
        Box::new(|f, m| match m {
            Some(MavMessage::MISSION_COUNT(_)) => f.send(&request(0)),
            Some(MavMessage::MISSION_ITEM_INT(_)) => {
                f.send(&mission_ack(MavMissionResult::MAV_MISSION_ACCEPTED))
            }
            _ => {}
        }),
    );
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("when 1 of its 2 items had been sent"), "{err}");
    // Same item asked again and again.
    let start = Instant::now();
    let (code, _, err) = against(
        &["mission", f, "--no-wait", "--timeout", "10"],
        true,
        Box::new(|f, m| {
            if let Some(MavMessage::MISSION_COUNT(_) | MavMessage::MISSION_ITEM_INT(_)) = m {
                f.send(&request(0));
            }
        }),
    );
    assert_eq!(code, Some(4), "{err}");
    assert!(err.contains("asked for item 0 more than 5 times"), "{err}");
    assert!(start.elapsed() < Duration::from_secs(20), "it went on");
    // Asked for twice (the first item lost), then accepted: done.
    let (code, _, err) = against(
        &["mission", f, "--no-wait"],
        true,
        Box::new(|f, m| match m {
            Some(MavMessage::MISSION_COUNT(_)) => {
                f.send(&request(0));
                f.send(&request(0));
            }
            Some(MavMessage::MISSION_ITEM_INT(i)) if i.seq == 0 => f.send(&request(1)),
            Some(MavMessage::MISSION_ITEM_INT(_)) => {
                f.send(&mission_ack(MavMissionResult::MAV_MISSION_ACCEPTED))
            }
            Some(MavMessage::COMMAND_LONG(c)) => {
                f.send(&ack(c.command, MavResult::MAV_RESULT_ACCEPTED))
            }
            _ => {}
        }),
    );
    assert_eq!(code, Some(0), "{err}");
    let _ = std::fs::remove_file(&file);
}

fn count(n: u16) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: 255,
        target_component: 190,
        ..Default::default()
    })
}

fn item(seq: u16) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(robot::gcs::waypoint(
        seq,
        MavFrame::MAV_FRAME_LOCAL_NED,
        10_000 * i32::from(seq),
        5_000,
    ))
}

#[test]
fn mission_download_misbehaviours() {
    // No count: the robot is not answering (4), after three tries.
    let (code, _, err) = against(&["download", "-"], true, Box::new(|_, _| {}));
    assert_eq!(code, Some(4), "{err}");
    assert!(err.contains("how many mission items"), "{err}");
    // The second item refused with a result: 5, and nothing written.
    let (code, out, err) = against(
        &["download", "-"],
        true,
        Box::new(|f, m| match m {
            Some(MavMessage::MISSION_REQUEST_LIST(_)) => f.send(&count(2)),
            Some(MavMessage::MISSION_REQUEST_INT(r)) if r.seq == 0 => f.send(&item(0)),
            Some(MavMessage::MISSION_REQUEST_INT(_)) => {
                f.send(&mission_ack(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE))
            }
            _ => {}
        }),
    );
    assert_eq!(code, Some(5), "{err}");
    assert!(
        err.contains("at item 1") && err.contains("MAV_MISSION_INVALID_SEQUENCE"),
        "{err}"
    );
    assert!(out.is_empty(), "{out}");
    // Items that come as another's (the wrong seq) are not taken; the one asked for, lost once,
    // is asked for again.
    let asked = Arc::new(std::sync::Mutex::new(Vec::new()));
    let seen = asked.clone();
    let (code, out, err) = against(
        &["download", "-"],
        true,
        Box::new(move |f, m| match m {
            Some(MavMessage::MISSION_REQUEST_LIST(_)) => f.send(&count(2)),
            Some(MavMessage::MISSION_REQUEST_INT(r)) => {
                let mut a = seen.lock().unwrap();
                a.push(r.seq);
                match (r.seq, a.iter().filter(|&&s| s == r.seq).count()) {
                    (0, _) => {
                        f.send(&item(1));
                        f.send(&item(0));
                    }
                    (1, 1) => {}
                    _ => f.send(&item(1)),
                }
            }
            _ => {}
        }),
    );
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(*asked.lock().unwrap(), [0, 1, 1]);
    assert_eq!(
        out.lines().skip(1).collect::<Vec<_>>(),
        [
            "0\t1\t1\t16\t0\t0\t0\t0\t0\t0.5\t0\t1",
            "1\t0\t1\t16\t0\t0\t0\t0\t1\t0.5\t0\t1"
        ],
        "{out}"
    );
}

#[test]
fn a_clear_refused_or_unanswered_is_said_so() {
    let (code, _, err) = against(
        &["clear"],
        true,
        Box::new(|f, m| {
            if let Some(MavMessage::MISSION_CLEAR_ALL(_)) = m {
                f.send(&mission_ack(MavMissionResult::MAV_MISSION_DENIED));
            }
        }),
    );
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("MAV_MISSION_DENIED"), "{err}");
    let (code, _, err) = against(&["clear"], true, Box::new(|_, _| {}));
    assert_eq!(code, Some(4), "{err}");
    assert!(err.contains("did not answer the clear"), "{err}");
}

/// Runs `ground ARGS` against a fake robot behaving as `behave`, and closes its standard
/// output (`stdout`) or standard error once the first line came there: its status, and what
/// the other stream said.
fn against_closing(args: &[&str], stdout: bool, behave: Behaviour) -> (Option<i32>, String) {
    use std::io::{BufRead, Read};
    let (mut child, stop, h) = spawn_against(args, true, behave);
    let (out, err) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let (closed, mut other): (Box<dyn Read + Send>, Box<dyn Read + Send>) = if stdout {
        (Box::new(out), Box::new(err))
    } else {
        (Box::new(err), Box::new(out))
    };
    let said = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = other.read_to_string(&mut text);
        text
    });
    let mut first = String::new();
    std::io::BufReader::new(closed)
        .read_line(&mut first)
        .unwrap();
    assert!(!first.is_empty(), "no line came before the end");
    // The reader is gone (the line reader dropped it): the rest meets a closed pipe.
    end_within_a_minute(&mut child);
    let status = child.wait().expect("ground's status");
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    (status.code(), said.join().unwrap())
}

#[test]
fn watch_whose_reader_goes_away_ends_quietly() {
    // `ground watch | head -1`: it used to panic on the closed pipe, with a backtrace.
    let (code, err) = against_closing(&["watch"], true, Box::new(|_, _| {}));
    assert_eq!(code, Some(141), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn watch_says_when_the_robot_falls_silent_and_when_it_is_heard_again() {
    // Heard for a second, silent for 6.5 s, then heard again.
    let mut beat = 0;
    let (mut child, stop, h) = spawn_against(
        &["watch"],
        true,
        Box::new(move |f, m| {
            if m.is_none() {
                f.mute = (2..15).contains(&beat);
                beat += 1;
            }
        }),
    );
    let said = lines_until(child.stderr.take().unwrap(), |said| {
        said.iter().any(|l| l.contains("heard again"))
    });
    let _ = child.kill();
    let _ = child.wait();
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    let silent: Vec<_> = said
        .iter()
        .filter(|l| l.contains("no word from the robot"))
        .collect();
    assert_eq!(silent.len(), 1, "{said:?}");
    // Said at the first second's check past 5 s of silence.
    let secs = silent[0].strip_prefix("no word from the robot for ");
    assert!(matches!(secs, Some("5 s" | "6 s")), "{said:?}");
    assert!(
        said.iter().any(|l| l == "the robot is heard again"),
        "{said:?}"
    );
}

#[test]
fn goto_whose_stderr_goes_away_still_drives_to_the_goal() {
    // The progress lines go to standard error; with nobody reading it (a terminal gone, a
    // pipe closed) they are dropped and the goal is still followed to its end. It used to
    // panic at the next progress line.
    let (code, out) = against_closing(
        &["goto", "1", "2", "--timeout", "30"],
        false,
        guided(|f, n| {
            if n == 4 {
                say(f, "goal reached");
            }
        }),
    );
    assert_eq!(code, Some(0), "{out}");
    assert_eq!(out.trim(), "reached 1 2");
}

/// `ground watch` (with `--json` when `json`) against a fake robot behaving as `behave`: the
/// lines printed until `enough` says so (at most 20 s).
fn watch(behave: Behaviour, json: bool, enough: impl Fn(&[String]) -> bool) -> Vec<String> {
    let mut args = vec!["watch"];
    if json {
        args.push("--json");
    }
    let (mut child, stop, h) = spawn_against(&args, true, behave);
    let lines = lines_until(child.stdout.take().unwrap(), enough);
    let _ = child.kill();
    let _ = child.wait();
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    lines
}

/// The lines `ground` writes to `stream` (its stdout or stderr), until `enough` says so (at
/// most 20 s).
fn lines_until(
    stream: impl std::io::Read + Send + 'static,
    enough: impl Fn(&[String]) -> bool,
) -> Vec<String> {
    use std::io::BufRead;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stream).lines() {
            if tx.send(line.expect("a line")).is_err() {
                break;
            }
        }
    });
    let mut lines = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while let Ok(line) = rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
        lines.push(line);
        if enough(&lines) {
            break;
        }
    }
    lines
}

/// `ground watch --json` against a fake robot behaving as `behave`: the JSON lines printed
/// until every type in `wanted` came (at most 20 s).
fn watch_json(behave: Behaviour, wanted: &[&str]) -> Vec<serde_json::Value> {
    let parse = |line: &String| -> serde_json::Value {
        serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
    };
    let lines = watch(behave, true, |lines| {
        let values: Vec<_> = lines.iter().map(parse).collect();
        wanted
            .iter()
            .all(|w| values.iter().any(|v| v["type"] == *w))
    });
    lines.iter().map(parse).collect()
}

#[test]
fn plain_watch_shows_texts_as_written_and_fields_by_name() {
    let lines = watch(
        Box::new(|f, m| {
            if m.is_none() {
                say(f, r#"param "RATE" {kept}: 5 < 10"#);
                f.send(&MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    x: 2.0,
                    y: 1.0,
                    vx: f32::NAN,
                    ..Default::default()
                }));
                f.send(&MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    lat: 473_977_419,
                    lon: -85_455_939,
                    ..Default::default()
                }));
            }
        }),
        false,
        |lines| {
            [
                "STATUSTEXT",
                "LOCAL_POSITION_NED",
                "HEARTBEAT",
                "GLOBAL_POSITION_INT",
            ]
            .iter()
            .all(|t| lines.iter().any(|l| l.starts_with(t)))
        },
    );
    let of = |t: &str| lines.iter().find(|l| l.starts_with(t)).cloned();
    assert_eq!(
        of("STATUSTEXT").as_deref(),
        Some(r#"STATUSTEXT param "RATE" {kept}: 5 < 10"#)
    );
    // North 2 m, east 1 m is x 1, y 2 in the world frame; a NaN speed shows as NaN.
    assert_eq!(
        of("LOCAL_POSITION_NED").as_deref(),
        Some("LOCAL_POSITION_NED x=1.000 y=2.000 vx=0.000 vy=NaN")
    );
    assert_eq!(
        of("HEARTBEAT").as_deref(),
        Some("HEARTBEAT mode=HOLD armed=false")
    );
    // Degrees to 1e-7, a centimetre.
    assert_eq!(
        of("GLOBAL_POSITION_INT").as_deref(),
        Some("GLOBAL_POSITION_INT lat=47.3977419 lon=-8.5455939")
    );
}

#[test]
fn watch_prints_valid_json_for_nan_and_infinite_telemetry() {
    let lines = watch_json(
        Box::new(|f, m| {
            if m.is_some() {
                return;
            }
            f.send(&MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                x: f32::NAN,
                y: f32::INFINITY,
                vx: f32::NEG_INFINITY,
                vy: 1.0,
                ..Default::default()
            }));
            f.send(&MavMessage::ATTITUDE(ATTITUDE_DATA {
                yaw: f32::NAN,
                ..Default::default()
            }));
            let mut t = [b'x'; 50];
            t[..9].copy_from_slice(b"bad \xff\xfe \xc3 ");
            f.send(&MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: MavSeverity::MAV_SEVERITY_INFO,
                text: t.into(),
                id: 0,
                chunk_seq: 0,
            }));
        }),
        &["LOCAL_POSITION_NED", "ATTITUDE", "STATUSTEXT", "HEARTBEAT"],
    );
    let of = |k: &str| lines.iter().find(|v| v["type"] == k).cloned();
    let p = of("LOCAL_POSITION_NED").expect("a position");
    // NaN and infinities print as null; the finite value as it is (east 1 m/s is vx).
    assert!(
        p["x"].is_null() && p["y"].is_null() && p["vy"].is_null(),
        "{p}"
    );
    assert_eq!(p["vx"], 1.0, "{p}");
    let a = of("ATTITUDE").expect("an attitude");
    assert!(a["theta"].is_null(), "{a}");
    let t = of("STATUSTEXT").expect("a text");
    assert!(
        t["text"].as_str().unwrap().starts_with("bad \u{fffd}"),
        "{t}"
    );
}

#[test]
fn a_robot_that_closes_its_tcp_link_ends_watch_and_commands() {
    use std::io::Write;
    for cmd in [&["watch", "--json"][..], &["stop"][..]] {
        let server = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let link = format!("tcpout:127.0.0.1:{}", server.local_addr().unwrap().port());
        let mut child = Command::new(env!("CARGO_BIN_EXE_ground"))
            .args(["--link", &link, "--connect-timeout", "3"])
            .args(cmd)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("ground runs");
        let (mut robot, _) = server.accept().unwrap();
        let (mut fake, _) = Fake::bind();
        let hb = fake.heartbeat();
        robot.write_all(&Encoder::new(1, 1).encode(&hb, 0)).unwrap();
        std::thread::sleep(Duration::from_millis(300));
        drop(robot);
        // It used to spin on the closed stream (a core's worth of CPU), silently, for ever.
        let deadline = Instant::now() + Duration::from_secs(15);
        while child.try_wait().unwrap().is_none() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(4), "{cmd:?}: {err}");
        assert!(
            err.contains("link to the robot") || err.contains("closed the link"),
            "{cmd:?}: {err}"
        );
    }
}

#[test]
fn a_goal_the_robot_ignores_is_a_refusal_with_its_reason() {
    let (code, _, err) = against(
        &["goto", "1", "2", "--no-wait"],
        true,
        Box::new(|f, m| match m {
            Some(MavMessage::COMMAND_LONG(c)) => {
                f.send(&ack(c.command, MavResult::MAV_RESULT_ACCEPTED))
            }
            Some(MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)) => {
                let mut t = [0u8; 50];
                let why = b"target ignored: not in GUIDED";
                t[..why.len()].copy_from_slice(why);
                f.send(&MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                    severity: MavSeverity::MAV_SEVERITY_WARNING,
                    text: t.into(),
                    id: 0,
                    chunk_seq: 0,
                }));
            }
            _ => {}
        }),
    );
    assert_eq!(code, Some(5), "{err}");
    assert!(
        err.contains("refused the goal: target ignored: not in GUIDED"),
        "{err}"
    );
}

#[test]
fn a_datagram_cut_short_does_not_hold_back_the_next_ones() {
    let mut cut_sent = false;
    let (code, _, err) = against(
        &["stop"],
        true,
        Box::new(move |f, m| {
            if !cut_sent && m.is_none() && f.peer.is_some() {
                // A HEARTBEAT frame whose length byte says 255 and whose rest never comes:
                // each datagram holds whole frames, so nothing after it completes it.
                let hb = f.heartbeat();
                let mut b = Encoder::new(1, 1).encode(&hb, 0);
                b[1] = 255;
                f.raw(&b);
                cut_sent = true;
            }
            if let Some(MavMessage::COMMAND_LONG(c)) = m {
                f.send(&ack(c.command, MavResult::MAV_RESULT_ACCEPTED));
            }
        }),
    );
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn replies_to_another_ground_station_are_not_taken() {
    // The robot refuses another ground station's command and accepts this one's.
    let (code, _, err) = against(
        &["stop"],
        true,
        Box::new(|f, m| {
            if let Some(MavMessage::COMMAND_LONG(c)) = m {
                let mut other = ack(c.command, MavResult::MAV_RESULT_DENIED);
                if let MavMessage::COMMAND_ACK(a) = &mut other {
                    a.target_component = 230;
                }
                f.send(&other);
                f.send(&ack(c.command, MavResult::MAV_RESULT_ACCEPTED));
            }
        }),
    );
    assert_eq!(code, Some(0), "{err}");
    // A mission upload beside another station's geofence upload, refused.
    let file = mission_file("others", 1);
    let (code, _, err) = against(
        &["mission", file.to_str().unwrap(), "--no-wait"],
        true,
        Box::new(|f, m| match m {
            Some(MavMessage::MISSION_COUNT(_)) => {
                let mut fence = mission_ack(MavMissionResult::MAV_MISSION_UNSUPPORTED);
                if let MavMessage::MISSION_ACK(a) = &mut fence {
                    a.mission_type = MavMissionType::MAV_MISSION_TYPE_FENCE;
                }
                f.send(&fence);
                let mut other = request(3);
                if let MavMessage::MISSION_REQUEST_INT(r) = &mut other {
                    r.target_system = 254;
                }
                f.send(&other);
                f.send(&request(0));
            }
            Some(MavMessage::MISSION_ITEM_INT(_)) => {
                f.send(&mission_ack(MavMissionResult::MAV_MISSION_ACCEPTED))
            }
            Some(MavMessage::COMMAND_LONG(c)) => {
                f.send(&ack(c.command, MavResult::MAV_RESULT_ACCEPTED))
            }
            _ => {}
        }),
    );
    let _ = std::fs::remove_file(&file);
    assert_eq!(code, Some(0), "{err}");
}

fn param_value(id: &str, index: u16, count: u16, value: f32) -> MavMessage {
    let mut param_id = [0u8; 16];
    param_id[..id.len()].copy_from_slice(id.as_bytes());
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: value,
        param_count: count,
        param_index: index,
        param_id: param_id.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

#[test]
fn a_parameter_list_with_one_missing_ends_though_others_repeat() {
    // The robot has two parameters; the second never comes, the first again and again.
    let (code, _, err) = against(
        &["param"],
        true,
        Box::new(|f, m| {
            if m.is_none() || matches!(m, Some(MavMessage::PARAM_REQUEST_LIST(_))) {
                f.send(&param_value("ONE", 0, 2, 1.0));
            }
        }),
    );
    assert_eq!(code, Some(4), "{err}");
    assert!(err.contains("1 of 2 parameters did not come"), "{err}");
}

/// Sends `s` as the robot's STATUSTEXT, in chunks as the robot sends a long one.
fn say(f: &mut Fake, s: &str) {
    for m in robot::vehicle::status_texts(MavSeverity::MAV_SEVERITY_INFO, s, 1) {
        f.send(&m);
    }
}

/// Accepts command `c`, switching to the mode a DO_SET_MODE names and arming or disarming as
/// a COMPONENT_ARM_DISARM says.
fn obey(f: &mut Fake, c: &COMMAND_LONG_DATA) {
    if c.command == MavCmd::MAV_CMD_DO_SET_MODE {
        f.mode = c.param2 as u32;
    }
    if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM {
        f.armed = c.param1 == 1.0;
    }
    f.send(&ack(c.command, MavResult::MAV_RESULT_ACCEPTED));
}

/// A robot that accepts every command, switches to the mode it is told, takes a goal, and
/// then runs `script` at each of its heartbeats from the goal on (numbered from 0).
fn guided(mut script: impl FnMut(&mut Fake, u32) + Send + 'static) -> Behaviour {
    let mut beats: Option<u32> = None;
    Box::new(move |f, m| match m {
        Some(MavMessage::COMMAND_LONG(c)) => obey(f, c),
        Some(MavMessage::SET_POSITION_TARGET_LOCAL_NED(t)) => {
            f.send(&MavMessage::POSITION_TARGET_LOCAL_NED(
                POSITION_TARGET_LOCAL_NED_DATA {
                    x: t.x,
                    y: t.y,
                    type_mask: t.type_mask,
                    ..Default::default()
                },
            ));
            beats.get_or_insert(0);
        }
        None => {
            if let Some(n) = beats.as_mut() {
                script(f, *n);
                *n += 1;
            }
        }
        _ => {}
    })
}

#[test]
fn a_robot_switched_out_of_guided_ends_goto_with_7() {
    // Another station's stop: the robot holds, and says nothing more.
    let started = Instant::now();
    let (code, _, err) = against(
        &["goto", "1", "2", "--timeout", "30"],
        true,
        guided(|f, n| {
            if n == 2 {
                f.mode = 4;
                let hb = f.heartbeat();
                f.send(&hb);
            }
        }),
    );
    assert_eq!(code, Some(7), "{err}");
    assert!(err.contains("the robot left GUIDED for HOLD"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(20), "{err}");
}

#[test]
fn a_robot_disarmed_by_another_station_ends_goto_and_mission_with_7() {
    // Another station's disarm: the robot stays in its mode, its wheels stopped, and says
    // nothing more; its heartbeats show it disarmed.
    let disarm = |f: &mut Fake| {
        f.armed = false;
        let hb = f.heartbeat();
        f.send(&hb);
    };
    let started = Instant::now();
    let (code, _, err) = against(
        &["goto", "1", "2", "--timeout", "30"],
        true,
        guided(move |f, n| {
            if n == 2 {
                disarm(f);
            }
        }),
    );
    assert_eq!(code, Some(7), "{err}");
    assert!(
        err.contains("the robot was disarmed in GUIDED before it was done"),
        "{err}"
    );
    assert!(started.elapsed() < Duration::from_secs(20), "{err}");
    let file = mission_file("disarmed", 3);
    let started = Instant::now();
    let (code, _, err) = against(
        &["mission", file.to_str().unwrap(), "--timeout", "30"],
        true,
        auto(3, move |f, k| {
            if k == 2 {
                disarm(f);
            }
            f.send(&mission_current(1, 3, MissionState::MISSION_STATE_ACTIVE));
        }),
    );
    let _ = std::fs::remove_file(&file);
    assert_eq!(code, Some(7), "{err}");
    assert!(
        err.contains("the robot was disarmed in AUTO before it was done"),
        "{err}"
    );
    assert!(started.elapsed() < Duration::from_secs(20), "{err}");
}

#[test]
fn a_goal_from_another_station_ends_goto_with_7() {
    // The robot takes another station's goal (east 3, north 4) and echoes it, as it echoes
    // every target it takes.
    let (code, _, err) = against(
        &["goto", "1", "2", "--timeout", "30"],
        true,
        guided(|f, n| {
            if n == 2 {
                f.send(&MavMessage::POSITION_TARGET_LOCAL_NED(
                    POSITION_TARGET_LOCAL_NED_DATA {
                        x: 4.0,
                        y: 3.0,
                        type_mask: PositionTargetTypemask::from_bits_truncate(3576),
                        ..Default::default()
                    },
                ));
            }
        }),
    );
    assert_eq!(code, Some(7), "{err}");
    assert!(
        err.contains("another station sent the robot to 3.00 4.00"),
        "{err}"
    );
}

#[test]
fn a_goal_from_a_station_in_global_coordinates_ends_goto_with_7() {
    // Another station's goal in latitude and longitude (DO_REPOSITION, say) comes with no local
    // echo: the robot only names it. Its own goal named again is no such goal.
    let (code, _, err) = against(
        &["goto", "1", "2", "--timeout", "30"],
        true,
        guided(|f, n| match n {
            1 => say(f, "goal 1.00 2.00"),
            3 => say(f, "goal 2.50 1.60"),
            _ => {}
        }),
    );
    assert_eq!(code, Some(7), "{err}");
    assert!(
        err.contains("another station sent the robot to 2.50 1.60"),
        "{err}"
    );
}

#[test]
fn a_goal_west_and_south_of_the_origin_is_sent_as_typed() {
    // `goto -3 -2.5`: negative coordinates are numbers, not flags (they used to be refused
    // as "unexpected argument '-3'"). The target goes out in NED: north -2.5, east -3.
    let sent = Arc::new(std::sync::Mutex::new(Vec::new()));
    let seen = sent.clone();
    let mut script = guided(|f, n| {
        if n == 1 {
            say(f, "goal reached");
        }
    });
    let (code, out, err) = against(
        &["goto", "-3", "-2.5", "--timeout", "30"],
        true,
        Box::new(move |f, m| {
            if let Some(MavMessage::SET_POSITION_TARGET_LOCAL_NED(t)) = m {
                seen.lock().unwrap().push((t.x, t.y));
            }
            script(f, m);
        }),
    );
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "reached -3 -2.5");
    assert_eq!(sent.lock().unwrap().first(), Some(&(-2.5, -3.0)), "{err}");
}

#[test]
fn a_ground_link_failsafe_pauses_goto_until_the_robot_resumes() {
    // The robot lost this station's heartbeats for a while: it holds, says so, and takes up
    // the goal again beyond the grace for a mode left for good.
    let (code, out, err) = against(
        &["goto", "1", "2", "--timeout", "30"],
        true,
        guided(|f, n| match n {
            1 => {
                f.mode = 4;
                say(f, "failsafe: ground link lost, holding (GUIDED paused)");
            }
            10 => {
                f.mode = 15;
                say(f, "ground link back: GUIDED resumed");
            }
            12 => say(f, "goal reached"),
            _ => {}
        }),
    );
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "reached 1 2");
    assert!(err.contains("holds until it hears this station"), "{err}");
}

#[test]
fn a_hold_given_during_a_ground_link_failsafe_ends_goto_with_7_when_the_link_is_back() {
    // Another station held the robot while this one was not heard: the link comes back with
    // nothing resumed, and goto ends as for any stop rather than wait for its timeout.
    let started = Instant::now();
    let (code, _, err) = against(
        &["goto", "1", "2", "--timeout", "30"],
        true,
        guided(|f, n| match n {
            1 => {
                f.mode = 4;
                say(f, "failsafe: ground link lost, holding (GUIDED paused)");
            }
            4 => say(f, "ground link back"),
            _ => {}
        }),
    );
    assert_eq!(code, Some(7), "{err}");
    assert!(err.contains("holds until it hears this station"), "{err}");
    assert!(err.contains("left GUIDED for HOLD"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(20), "{err}");
}

#[test]
fn a_ground_link_failsafe_that_returns_home_ends_goto_with_7() {
    // With GCS_LOSS_ACT 2 the robot drives home instead of holding: the goal is over, and goto
    // says so rather than waiting for a GUIDED that will not come back.
    let started = Instant::now();
    let (code, _, err) = against(
        &["goto", "1", "2", "--timeout", "30"],
        true,
        guided(|f, n| {
            if n == 1 {
                f.mode = 11;
                say(
                    f,
                    "failsafe: ground link lost, returning home (GUIDED ended)",
                );
            }
        }),
    );
    assert_eq!(code, Some(7), "{err}");
    assert!(err.contains("left GUIDED for RTL"), "{err}");
    assert!(!err.contains("holds until it hears"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(20), "{err}");
}

#[test]
fn a_lost_goal_reached_is_asked_again_near_the_goal() {
    // The robot stands at the goal (east 1, north 2); its first "goal reached" was lost, and
    // it says so again when the goal comes again, as the robot does.
    let targets = Arc::new(std::sync::atomic::AtomicU32::new(0));
    let seen = targets.clone();
    let mut script = guided(move |f, _| {
        f.send(&MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            x: 2.0,
            y: 1.0,
            ..Default::default()
        }));
    });
    let started = Instant::now();
    let (code, out, err) = against(
        &["goto", "1", "2", "--timeout", "30"],
        true,
        Box::new(move |f, m| {
            if let Some(MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)) = m {
                if seen.fetch_add(1, Ordering::Relaxed) > 0 {
                    say(f, "goal reached");
                }
            }
            script(f, m);
        }),
    );
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "reached 1 2");
    assert_eq!(targets.load(Ordering::Relaxed), 2, "{err}");
    assert!(started.elapsed() < Duration::from_secs(20), "{err}");
}

/// A robot that takes an `n`-waypoint mission, starts it in AUTO, and then runs `script` at
/// each of its heartbeats from the start on (numbered from 0).
fn auto(n: u16, mut script: impl FnMut(&mut Fake, u32) + Send + 'static) -> Behaviour {
    let mut beats: Option<u32> = None;
    Box::new(move |f, m| match m {
        Some(MavMessage::MISSION_COUNT(_)) => f.send(&request(0)),
        Some(MavMessage::MISSION_ITEM_INT(i)) if i.seq + 1 < n => f.send(&request(i.seq + 1)),
        Some(MavMessage::MISSION_ITEM_INT(_)) => {
            f.send(&mission_ack(MavMissionResult::MAV_MISSION_ACCEPTED))
        }
        Some(MavMessage::COMMAND_LONG(c)) => {
            obey(f, c);
            if f.mode == 10 {
                beats.get_or_insert(0);
            }
        }
        None => {
            if let Some(k) = beats.as_mut() {
                script(f, *k);
                *k += 1;
            }
        }
        _ => {}
    })
}

fn mission_current(seq: u16, total: u16, state: MissionState) -> MavMessage {
    MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
        seq,
        total,
        mission_state: state,
        ..Default::default()
    })
}

#[test]
fn a_mission_whose_last_item_reached_is_lost_still_completes() {
    // The robot stays in AUTO; its MISSION_CURRENT says complete.
    let file = mission_file("lost", 2);
    let (code, out, err) = against(
        &["mission", file.to_str().unwrap(), "--timeout", "8"],
        true,
        auto(2, |f, k| {
            if k == 0 {
                // Waypoint 0 reached; waypoint 1's MISSION_ITEM_REACHED is lost.
                f.send(&MavMessage::MISSION_ITEM_REACHED(
                    MISSION_ITEM_REACHED_DATA { seq: 0 },
                ));
            }
            f.send(&mission_current(1, 2, MissionState::MISSION_STATE_COMPLETE));
        }),
    );
    let _ = std::fs::remove_file(&file);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "mission complete");
}

#[test]
fn a_mission_shows_the_waypoint_it_drives_to_and_the_distance() {
    // Waypoints (0, 1) and (1, 1); the robot, at (0.5, 1), drives to the second.
    let file = mission_file("progress", 2);
    let (code, out, err) = against(
        &["mission", file.to_str().unwrap(), "--timeout", "20"],
        true,
        auto(2, |f, k| {
            f.send(&MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                x: 1.0,
                y: 0.5,
                ..Default::default()
            }));
            let state = if k < 6 {
                MissionState::MISSION_STATE_ACTIVE
            } else {
                MissionState::MISSION_STATE_COMPLETE
            };
            f.send(&mission_current(1, 2, state));
        }),
    );
    let _ = std::fs::remove_file(&file);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "mission complete");
    assert!(
        err.contains("at 0.50 1.00, 0.50 m to waypoint 1 (1.00 1.00), AUTO"),
        "{err}"
    );
}

#[test]
fn a_mission_that_ends_in_hold_with_its_last_reached_lost_completes() {
    // As the robot does at a mission's end: it holds; its MISSION_CURRENT says complete a
    // heartbeat later. The last MISSION_ITEM_REACHED and the text are lost.
    let file = mission_file("hold", 2);
    let (code, out, err) = against(
        &["mission", file.to_str().unwrap(), "--timeout", "20"],
        true,
        auto(2, |f, k| match k {
            1 => f.send(&MavMessage::MISSION_ITEM_REACHED(
                MISSION_ITEM_REACHED_DATA { seq: 0 },
            )),
            2 => f.mode = 4,
            k if k > 3 => f.send(&mission_current(1, 2, MissionState::MISSION_STATE_COMPLETE)),
            _ => {}
        }),
    );
    let _ = std::fs::remove_file(&file);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out.trim(), "mission complete");
}

#[test]
fn a_mission_whose_robot_is_switched_out_of_auto_ends_with_7() {
    let file = mission_file("paused", 3);
    let (code, _, err) = against(
        &["mission", file.to_str().unwrap(), "--timeout", "30"],
        true,
        auto(3, |f, k| {
            if k == 2 {
                f.mode = 4;
            }
            if k >= 2 {
                f.send(&mission_current(1, 3, MissionState::MISSION_STATE_PAUSED));
            }
        }),
    );
    let _ = std::fs::remove_file(&file);
    assert_eq!(code, Some(7), "{err}");
    assert!(err.contains("the robot left AUTO for HOLD"), "{err}");
}

#[test]
fn a_long_text_during_a_command_is_shown_whole() {
    let long = "mode change to HOLD requested by a station; wheels stop, the goal is kept";
    let (code, _, err) = against(
        &["stop"],
        true,
        Box::new(move |f, m| {
            if let Some(MavMessage::COMMAND_LONG(c)) = m {
                say(f, long);
                f.send(&ack(c.command, MavResult::MAV_RESULT_ACCEPTED));
            }
        }),
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains(&format!("robot: {long}\n")), "{err}");
}

#[test]
fn only_the_robots_unsigned_frames_count_in_the_key_hint() {
    let key = std::env::temp_dir().join(format!("agvnav-misbehaving-{}-key", std::process::id()));
    std::fs::write(&key, "a passphrase for the test\n").unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    let k = key.to_str().unwrap();
    // Another vehicle's unsigned heartbeats, and no robot: no hint about the key.
    let (code, _, err) = against(
        &["--signing-key", k, "stop"],
        false,
        Box::new(|f, m| {
            if m.is_none() {
                let hb = f.heartbeat();
                f.send_as(2, 1, &hb);
            }
        }),
    );
    assert_eq!(code, Some(4), "{err}");
    assert!(!err.contains("signature check"), "{err}");
    // The robot's own unsigned heartbeats: the hint.
    let (code, _, err) = against(&["--signing-key", k, "stop"], true, Box::new(|_, _| {}));
    let _ = std::fs::remove_file(&key);
    assert_eq!(code, Some(4), "{err}");
    assert!(
        err.contains("of its frames failed the signature check"),
        "{err}"
    );
}

/// `ground ARGS` against a fake robot behaving as `behave`, sent `signal` (`-INT` for Ctrl-C,
/// `-TERM`) half a second after it switched the robot to `drive_mode`: its status, what it said
/// on stderr, and the modes it asked for (RTL's command counting as mode 11).
#[cfg(unix)]
fn interrupted(
    args: &[&str],
    signal: &str,
    drive_mode: u32,
    mut behave: Behaviour,
) -> (Option<i32>, Vec<String>, Vec<u32>) {
    let modes = Arc::new(std::sync::Mutex::new(Vec::new()));
    let seen = modes.clone();
    let (mut child, stop, h) = spawn_against(
        args,
        true,
        Box::new(move |f, m| {
            if let Some(MavMessage::COMMAND_LONG(c)) = m {
                if c.command == MavCmd::MAV_CMD_DO_SET_MODE {
                    seen.lock().unwrap().push(c.param2 as u32);
                }
                // RTL (11) asked for by its own command.
                if c.command == MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH {
                    seen.lock().unwrap().push(11);
                }
            }
            behave(f, m);
        }),
    );
    let err = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        use std::io::BufRead;
        let lines = std::io::BufReader::new(err).lines();
        lines.map_while(Result::ok).collect::<Vec<String>>()
    });
    let deadline = Instant::now() + Duration::from_secs(20);
    while !modes.lock().unwrap().contains(&drive_mode) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    let kill = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(kill.success());
    end_within_a_minute(&mut child);
    let status = child.wait().expect("ground's status");
    let said = reader.join().unwrap();
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    let modes = modes.lock().unwrap().clone();
    (status.code(), said, modes)
}

#[cfg(unix)]
#[test]
fn an_interrupted_goto_mission_or_rtl_switches_the_robot_to_hold_and_exits_130_143_or_129() {
    // Ctrl-C during `goto`, SIGTERM (a `timeout` around it) during `mission`, or SIGHUP (the
    // station's terminal closed) during `rtl`: the operator means the robot to stop, not to
    // drive on until its ground-link failsafe (5 s) decides. It used to end the station and
    // nothing more (killed by the signal: no status).
    let (code, said, modes) = interrupted(
        &["goto", "1", "2", "--timeout", "30"],
        "-INT",
        15,
        guided(|_, _| {}),
    );
    assert_eq!(code, Some(130), "{said:?}");
    assert!(said.iter().any(|l| l == "goal 1 2 accepted"), "{said:?}");
    assert_eq!(
        said.last().map(String::as_str),
        Some("interrupted: the robot holds")
    );
    // GUIDED (15) to drive, then HOLD (4) on the interrupt.
    assert_eq!(modes, [15, 4], "{said:?}");
    let file = mission_file("interrupted", 2);
    let (code, said, modes) = interrupted(
        &["mission", file.to_str().unwrap(), "--timeout", "30"],
        "-TERM",
        10,
        auto(2, |_, _| {}),
    );
    let _ = std::fs::remove_file(&file);
    assert_eq!(code, Some(143), "{said:?}");
    assert_eq!(
        said.last().map(String::as_str),
        Some("interrupted: the robot holds")
    );
    // AUTO (10) to follow the mission, then HOLD.
    assert_eq!(modes, [10, 4], "{said:?}");
    // And `rtl`, on a robot that says where home is and drives there.
    let (code, said, modes) = interrupted(
        &["rtl", "--timeout", "30"],
        "-HUP",
        11,
        Box::new(|f, m| {
            if let Some(MavMessage::COMMAND_LONG(c)) = m {
                if c.command == MavCmd::MAV_CMD_GET_HOME_POSITION {
                    f.send(&MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                        x: 0.9,
                        y: 0.9,
                        ..Default::default()
                    }));
                }
                if c.command == MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH {
                    f.mode = 11;
                }
                obey(f, c);
            }
        }),
    );
    assert_eq!(code, Some(129), "{said:?}");
    assert!(
        said.iter().any(|l| l == "returning to 0.90 0.90"),
        "{said:?}"
    );
    assert_eq!(
        said.last().map(String::as_str),
        Some("interrupted: the robot holds")
    );
    assert_eq!(modes, [11, 4], "{said:?}");
}
