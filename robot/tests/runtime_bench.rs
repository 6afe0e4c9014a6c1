//! Measurement, not a check (`#[ignore]`d; results in BENCHMARKS.md, "MAVLink runtime"): the
//! release `robot run` on a pseudo-terminal, with this test playing the virtual board on the
//! pty's master side and the ground station on UDP 127.0.0.1, the robot driving to the paper
//! world's goal in GUIDED. For every board cycle it times from the moment the cycle's last
//! frame (WHEEL_DISTANCE) has been written to the pty until the robot's
//! SET_ACTUATOR_CONTROL_TARGET is read back (a pty has no baud rate, so no line transmission
//! time is included), and it reads the robot process's CPU time from /proc over the window.
//!
//! `cargo test --release -p robot --test runtime_bench -- --ignored --nocapture`

use mavlink::dialects::common::*;
use models::config::Config;
use models::plant::world::World;
use models::plant::Plant;
use robot::board::VirtualBoard;
use robot::codec::{Decoder, Encoder};
use robot::gcs::command;
use robot::pty::PtyMaster;
use robot::vehicle::{BOARD_COMPONENT, SYSTEM_ID};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::UdpSocket;

const WARMUP_S: f64 = 3.0;
const WINDOW_S: f64 = 20.0;

struct Kill(Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A temporary folder (the robot's configuration and tlog), removed when dropped.
struct Scratch(std::path::PathBuf);
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// utime + stime of a process, in seconds.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("stat");
    // Fields after the command name in parentheses; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')').expect("comm") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().expect("utime") + f[12].parse::<f64>().expect("stime");
    let out = Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .expect("getconf");
    let hz: f64 = String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .expect("CLK_TCK");
    ticks / hz
}

/// From a .tlog (8-byte big-endian µs + frame), the time from each board WHEEL_DISTANCE to the
/// robot's next SET_ACTUATOR_CONTROL_TARGET, s, sorted.
fn in_robot_latencies(log: &[u8]) -> Vec<f64> {
    let mut dec = Decoder::new();
    let mut out = Vec::new();
    let mut last_wheel = None;
    let mut i = 0;
    while i + 8 < log.len() {
        let us = u64::from_be_bytes(log[i..i + 8].try_into().expect("8 bytes"));
        i += 8;
        // A MAVLink 2 frame: 10-byte header, payload, 2-byte checksum, 13-byte signature.
        let (Some(&len), Some(&flags)) = (log.get(i + 1), log.get(i + 2)) else {
            break;
        };
        let n = 12 + len as usize + if flags & 1 != 0 { 13 } else { 0 };
        let Some(frame) = log.get(i..i + n) else {
            break;
        };
        i += n;
        dec.push(frame);
        while let Some(f) = dec.next_frame() {
            match (f.comp(), f.msg_id()) {
                (BOARD_COMPONENT, 9000) => last_wheel = Some(us),
                (1, 139) => {
                    if let Some(w) = last_wheel.take() {
                        out.push(us.saturating_sub(w) as f64 * 1e-6);
                    }
                }
                _ => {}
            }
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[test]
#[ignore = "a measurement for BENCHMARKS.md; run with --release -- --ignored --nocapture"]
fn wheel_command_latency_and_cpu_over_a_pty() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(async {
        let mut pty = PtyMaster::open().expect("pty");
        let ground = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let port = ground.local_addr().expect("addr").port();
        let scratch = Scratch(std::env::temp_dir().join(format!("agvnav-bench-{port}")));
        let dir = scratch.0.clone();
        std::fs::create_dir_all(&dir).expect("dir");
        let cfg_file = dir.join("robot.toml");
        std::fs::write(
            &cfg_file,
            "[runtime]\nstart = [0.9, 0.9, 1.5707963267948966]\ncontrol_rate_hz = 50.0\n",
        )
        .expect("cfg");
        let total = WARMUP_S + WINDOW_S + 2.0;
        let robot = Kill(
            Command::new(env!("CARGO_BIN_EXE_robot"))
                .arg("run")
                .arg("--board")
                .arg(format!("serial:{}:115200", pty.path()))
                .arg("--ground")
                .arg(format!("udpout:127.0.0.1:{port}"))
                .arg("--config")
                .arg(&cfg_file)
                .arg("--duration")
                .arg(format!("{total}"))
                .arg("--tlog")
                .arg(dir.join("bench.tlog"))
                .stderr(Stdio::null())
                .spawn()
                .expect("robot run"),
        );
        let pid = robot.0.id();
        let cfg = Config::default();
        let w = World::builtin("paper", 1).expect("world");
        let plant = Plant::in_world(models::sim::plant_for(&cfg), &w).expect("plant");
        let t0 = Instant::now();
        let now = || t0.elapsed().as_secs_f64();
        let mut board = VirtualBoard::new(plant, 50.0, 0.0);
        let mut enc = Encoder::new(SYSTEM_ID, BOARD_COMPONENT);
        let mut genc = Encoder::new(255, 190);
        let mut dec = Decoder::new();
        let mut gdec = Decoder::new();
        let (mut buf, mut gbuf) = (vec![0u8; 4096], vec![0u8; 65536]);
        let mut robot_addr = None;
        let mut next_hb = 0.0;
        let mut guided = false;
        // When the last cycle's frames were written, while no command answered it yet.
        let mut pending: Option<f64> = None;
        let mut lat = Vec::new();
        let (mut cpu0, mut win_start, mut missed) = (None, 0.0, 0u64);
        loop {
            let t = now();
            if t > total - 1.0 {
                break;
            }
            if cpu0.is_none() && t >= WARMUP_S {
                cpu0 = Some(cpu_seconds(pid));
                win_start = t;
                lat.clear();
                missed = 0;
            }
            let wake = t0 + Duration::from_secs_f64(board.poll_timeout().max(t));
            tokio::select! {
                r = pty.read(&mut buf) => {
                    let n = r.expect("pty read");
                    let t = now();
                    dec.push(&buf[..n]);
                    while let Some(f) = dec.next_frame() {
                        if let Ok(m) = f.message() {
                            if matches!(m, MavMessage::SET_ACTUATOR_CONTROL_TARGET(_)) {
                                if let Some(s) = pending.take() {
                                    lat.push(t - s);
                                }
                            }
                            board.handle_message(t, &m);
                        }
                    }
                }
                r = ground.recv_from(&mut gbuf) => {
                    if let Ok((n, from)) = r {
                        robot_addr = Some(from);
                        gdec.push(&gbuf[..n]);
                        while gdec.next_frame().is_some() {}
                    }
                }
                _ = tokio::time::sleep_until(wake.into()) => {
                    board.handle_timeout(now());
                    let mut out = Vec::new();
                    let mut cycle = false;
                    while let Some(m) = board.poll_transmit() {
                        cycle |= matches!(m, MavMessage::WHEEL_DISTANCE(_));
                        out.extend(enc.encode(&m, 0));
                    }
                    if !out.is_empty() {
                        pty.write_all(&out).await.expect("pty write");
                        if cycle {
                            if pending.is_some() {
                                missed += 1;
                            }
                            pending = Some(now());
                        }
                    }
                }
            }
            // The ground: heartbeat at 1 Hz; GUIDED, armed and the goal once the robot is heard.
            if let Some(to) = robot_addr {
                if now() >= next_hb {
                    next_hb = now() + 1.0;
                    let hb = robot::gcs::heartbeat();
                    let _ = ground.send_to(&genc.encode(&hb, 0), to).await;
                }
                if !guided && now() > 1.0 {
                    guided = true;
                    let goal = robot::gcs::position_target(w.goal.0, w.goal.1);
                    for m in [
                        command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0),
                        command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
                        goal,
                    ] {
                        let _ = ground.send_to(&genc.encode(&m, 0), to).await;
                    }
                }
            }
        }
        let cpu = cpu_seconds(pid) - cpu0.expect("the window started");
        let wall = now() - win_start;
        let moved = board.plant().true_pose().distance_to(w.start.x, w.start.y);
        lat.sort_by(f64::total_cmp);
        assert!(lat.len() > 500, "only {} commands answered cycles", lat.len());
        println!(
            "runtime bench: {} cycles answered, {} unanswered, latency median {:.3} ms, p99 {:.3} ms, max {:.3} ms; robot CPU {:.2} s over {:.1} s = {:.1} % of one core; robot moved {:.2} m",
            lat.len(),
            missed,
            1e3 * percentile(&lat, 0.5),
            1e3 * percentile(&lat, 0.99),
            1e3 * lat[lat.len() - 1],
            cpu,
            wall,
            100.0 * cpu / wall,
            moved
        );
        assert!(moved > 1.0, "the robot did not drive ({moved} m)");
        // Let the robot end by itself, so that its tlog is complete.
        let mut robot = robot;
        let end = Instant::now() + Duration::from_secs(10);
        while robot.0.try_wait().expect("wait").is_none() && Instant::now() < end {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let inside = in_robot_latencies(&std::fs::read(dir.join("bench.tlog")).expect("tlog"));
        assert!(inside.len() > 500, "only {} commands in the tlog", inside.len());
        println!(
            "inside the robot (tlog, WHEEL_DISTANCE decoded to command encoded): {} steps, median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
            inside.len(),
            1e3 * percentile(&inside, 0.5),
            1e3 * percentile(&inside, 0.99),
            1e3 * inside[inside.len() - 1]
        );
    });
}
