//! MAVLink 2 signing end to end through the robot runtime (`robot::runtime::run`, the driver of
//! `robot run`) with the virtual board on an in-process stream and the ground on UDP
//! 127.0.0.1: with a key, an unsigned goal is ignored, a signed one accepted, a replayed signed
//! frame refused, and every refusal counted.

use mavlink::dialects::common::*;
use models::config::Config;
use models::plant::world::World;
use models::plant::Plant;
use robot::board::VirtualBoard;
use robot::codec::{signing_timestamp, Decoder, Encoder, SigningKey};
use robot::gcs::{command, heartbeat, position_target};
use robot::params::RuntimeParams;
use robot::runtime::{run, run_board, BoardSource, RunOptions};
use std::net::SocketAddr;
use std::time::{Duration, Instant, SystemTime};
use tokio::net::UdpSocket;

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .expect("clock")
        .as_secs_f64()
}

struct Ground {
    sock: UdpSocket,
    robot: Option<SocketAddr>,
    dec: Decoder,
    signed: Encoder,
    unsigned: Encoder,
    buf: Vec<u8>,
    unsigned_from_robot: usize,
}

impl Ground {
    async fn send(&mut self, bytes: &[u8]) {
        let to = self.robot.expect("heard the robot");
        self.sock.send_to(bytes, to).await.expect("send");
    }
    fn signed_frame(&mut self, m: &MavMessage) -> Vec<u8> {
        self.signed.encode(m, signing_timestamp(unix_now()))
    }
    /// The first robot message that `want` picks within `secs`.
    async fn wait<T>(&mut self, secs: f64, want: impl Fn(&MavMessage) -> Option<T>) -> Option<T> {
        let end = Instant::now() + Duration::from_secs_f64(secs);
        loop {
            while let Some(f) = self.dec.next_frame() {
                if f.sys() != 1 || f.comp() != 1 {
                    continue;
                }
                if !f.signed() {
                    self.unsigned_from_robot += 1;
                }
                if let Some(t) = f.message().ok().as_ref().and_then(&want) {
                    return Some(t);
                }
            }
            let left = end.checked_duration_since(Instant::now())?;
            if let Ok(Ok((n, from))) =
                tokio::time::timeout(left, self.sock.recv_from(&mut self.buf)).await
            {
                self.robot = Some(from);
                let chunk = self.buf[..n].to_vec();
                self.dec.push(&chunk);
            }
        }
    }
}

fn echo_of(m: &MavMessage) -> Option<(f32, f32)> {
    match m {
        MavMessage::POSITION_TARGET_LOCAL_NED(t) => Some((t.x, t.y)),
        _ => None,
    }
}

fn ack_of(cmd: MavCmd) -> impl Fn(&MavMessage) -> Option<MavResult> {
    move |m| match m {
        MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
        _ => None,
    }
}

#[test]
fn with_a_key_unsigned_goals_are_ignored_signed_ones_taken_and_replays_refused() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(async {
        let key = SigningKey::from_text("the test's passphrase").expect("key");
        let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let port = sock.local_addr().expect("addr").port();
        let cfg = Config::default();
        let w = World::builtin("paper", 1).expect("world");
        let params = RuntimeParams {
            start: [w.start.x, w.start.y, w.start.theta],
            ..RuntimeParams::default()
        };
        let plant = Plant::in_world(models::sim::plant_for(&cfg), &w).expect("plant");
        let board = VirtualBoard::new(plant, 50.0, 0.0);
        let (a, b) = tokio::io::duplex(1 << 16);
        let board_task = tokio::spawn(run_board(board, b, None));
        let robot = tokio::spawn(run(RunOptions {
            cfg,
            rt: params,
            board: BoardSource::Stream(Box::new(a)),
            ground: format!("udpout:127.0.0.1:{port}").parse().expect("conn"),
            key: Some(key.clone()),
            tlog: None,
            duration: Some(6.0),
            keep_map: false,
            map_saves: None,
        }));
        let mut g = Ground {
            sock,
            robot: None,
            dec: Decoder::new(),
            signed: Encoder::new(255, 190).with_signing(key, 0),
            unsigned: Encoder::new(255, 190),
            buf: vec![0; 65536],
            unsigned_from_robot: 0,
        };
        let hb = |m: &MavMessage| matches!(m, MavMessage::HEARTBEAT(_)).then_some(());
        assert!(g.wait(3.0, hb).await.is_some(), "no heartbeat");
        let f = g.signed_frame(&heartbeat());
        g.send(&f).await;
        // Unsigned GUIDED is refused: no answer at all.
        let f = g
            .unsigned
            .encode(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0), 0);
        g.send(&f).await;
        let nack = g.wait(0.7, ack_of(MavCmd::MAV_CMD_DO_SET_MODE)).await;
        assert_eq!(nack, None, "an unsigned command was answered");
        // Signed: answered.
        for (cmd, p1, p2) in [
            (MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0),
            (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
        ] {
            let f = g.signed_frame(&command(cmd, p1, p2));
            g.send(&f).await;
            assert_eq!(
                g.wait(2.0, ack_of(cmd)).await,
                Some(MavResult::MAV_RESULT_ACCEPTED)
            );
        }
        // An unsigned goal in GUIDED is ignored…
        let f = g.unsigned.encode(&position_target(2.5, 1.6), 0);
        g.send(&f).await;
        assert_eq!(g.wait(0.7, echo_of).await, None, "unsigned goal taken");
        // …a signed one taken (the robot echoes the target it drives to)…
        let first = g.signed_frame(&position_target(2.5, 1.6));
        g.send(&first).await;
        assert_eq!(g.wait(2.0, echo_of).await, Some((1.6, 2.5)));
        let f = g.signed_frame(&position_target(2.0, 2.0));
        g.send(&f).await;
        assert_eq!(g.wait(2.0, echo_of).await, Some((2.0, 2.0)));
        // …and the first signed goal sent again, byte for byte, is a replay: refused.
        g.send(&first).await;
        assert_eq!(
            g.wait(0.7, echo_of).await,
            None,
            "a replayed goal was taken"
        );
        // A fresh signed frame still goes through after the refusals.
        let f = g.signed_frame(&position_target(2.5, 1.6));
        g.send(&f).await;
        assert_eq!(g.wait(2.0, echo_of).await, Some((1.6, 2.5)));
        // Everything the robot sent was signed.
        assert_eq!(g.unsigned_from_robot, 0);
        let summary = robot.await.expect("robot task").expect("robot run");
        assert_eq!(summary.refused, 3, "unsigned mode, unsigned goal, replay");
        drop(board_task);
    });
}
