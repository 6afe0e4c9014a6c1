//! The robot runtime (`robot::runtime::run`, the driver of `robot run`) against links that
//! misbehave: a board that stops reading its line, a tcpout ground station that goes away and
//! comes back or is not there yet when the robot starts, and stray datagrams on a udpin ground
//! port, or a frame cut short in one. The robot must go on serving the other link, reconnect,
//! and keep its replies for the ground station that speaks MAVLink.

use mavlink::dialects::common::*;
use models::config::Config;
use models::plant::world::World;
use models::plant::Plant;
use robot::board::VirtualBoard;
use robot::codec::{Decoder, Encoder};
use robot::gcs::heartbeat;
use robot::params::RuntimeParams;
use robot::runtime::{run, run_board, BoardSource, RunOptions, RunSummary};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, UdpSocket};

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime")
}

/// Options for a robot on `board` and `ground` for `secs` seconds, in the paper world.
fn options(board: BoardSource, ground: &str, secs: f64) -> RunOptions {
    let w = World::builtin("paper", 1).expect("world");
    RunOptions {
        cfg: Config::default(),
        rt: RuntimeParams {
            start: [w.start.x, w.start.y, w.start.theta],
            ..RuntimeParams::default()
        },
        board,
        ground: ground.parse().expect("conn"),
        key: None,
        tlog: None,
        duration: Some(secs),
        keep_map: false,
        map_saves: None,
    }
}

/// The virtual board of the paper world on an in-process stream.
fn virtual_board() -> BoardSource {
    let cfg = Config::default();
    let w = World::builtin("paper", 1).expect("world");
    let plant = Plant::in_world(models::sim::plant_for(&cfg), &w).expect("plant");
    let (a, b) = tokio::io::duplex(1 << 16);
    tokio::spawn(run_board(VirtualBoard::new(plant, 50.0, 0.0), b, None));
    BoardSource::Stream(Box::new(a))
}

/// A robot on the virtual board for `secs` seconds, its ground link udpin on a free port of
/// 127.0.0.1 (returned), given 0.3 s to open it.
async fn udpin_robot(secs: f64) -> (tokio::task::JoinHandle<anyhow::Result<RunSummary>>, u16) {
    let port = {
        let probe = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
        probe.local_addr().expect("addr").port()
    };
    let robot = tokio::spawn(run(options(
        virtual_board(),
        &format!("udpin:127.0.0.1:{port}"),
        secs,
    )));
    tokio::time::sleep(Duration::from_millis(300)).await;
    (robot, port)
}

/// The robot's heartbeats in `bytes`.
fn heartbeats(dec: &mut Decoder, bytes: &[u8]) -> usize {
    dec.push(bytes);
    let mut n = 0;
    while let Some(f) = dec.next_frame() {
        if f.sys() == 1 && f.comp() == 1 && matches!(f.message(), Ok(MavMessage::HEARTBEAT(_))) {
            n += 1;
        }
    }
    n
}

/// Heartbeats that reach `sock` within `secs` (datagrams from anyone).
async fn udp_heartbeats(sock: &UdpSocket, secs: f64) -> usize {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    let (mut dec, mut buf, mut n) = (Decoder::new(), vec![0u8; 65536], 0);
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        if let Ok(Ok((k, _))) = tokio::time::timeout(left, sock.recv_from(&mut buf)).await {
            n += heartbeats(&mut dec, &buf[..k]);
        }
    }
    n
}

/// Whether a heartbeat of the robot's comes on `s` within `secs`.
async fn tcp_heartbeat(s: &mut tokio::net::TcpStream, secs: f64) -> bool {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    let (mut dec, mut buf) = (Decoder::new(), vec![0u8; 65536]);
    while Instant::now() < end {
        let k = tokio::time::timeout(Duration::from_millis(200), s.read(&mut buf)).await;
        if let Ok(Ok(k)) = k {
            if heartbeats(&mut dec, &buf[..k]) > 0 {
                return true;
            }
        }
    }
    false
}

#[test]
fn a_board_that_stops_reading_costs_frames_not_the_ground_link_nor_the_stop() {
    runtime().block_on(async {
        let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let port = sock.local_addr().expect("addr").port();
        // A board line of 256 bytes whose far end is never read: full within the first second.
        let (a, _never_read) = tokio::io::duplex(256);
        let start = Instant::now();
        let robot = tokio::spawn(run(options(
            BoardSource::Stream(Box::new(a)),
            &format!("udpout:127.0.0.1:{port}"),
            3.0,
        )));
        // Heartbeats keep coming to the ground in the last two seconds.
        tokio::time::sleep(Duration::from_secs(1)).await;
        let late = udp_heartbeats(&sock, 1.8).await;
        let summary: RunSummary = tokio::time::timeout(Duration::from_secs(5), robot)
            .await
            .expect("the robot stopped at its duration")
            .expect("join")
            .expect("run");
        assert!(
            late >= 1,
            "{late} heartbeats to the ground with the board line full"
        );
        assert!(summary.board_frames_dropped > 0, "{summary:?}");
        assert!(start.elapsed() < Duration::from_secs(5));
    });
}

#[test]
fn a_tcpout_ground_that_goes_away_is_reconnected_and_the_robot_carries_on() {
    runtime().block_on(async {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let port = listener.local_addr().expect("addr").port();
        let robot = tokio::spawn(run(options(
            virtual_board(),
            &format!("tcpout:127.0.0.1:{port}"),
            5.0,
        )));
        // The first connection: heartbeats, then the ground station closes it.
        let (mut s, _) = tokio::time::timeout(Duration::from_secs(2), listener.accept())
            .await
            .expect("the robot connects")
            .expect("accept");
        assert!(
            tcp_heartbeat(&mut s, 1.5).await,
            "no heartbeat on the first connection"
        );
        drop(s);
        // The robot connects again and heartbeats go on.
        let (mut s, _) = tokio::time::timeout(Duration::from_secs(2), listener.accept())
            .await
            .expect("the robot connects again")
            .expect("accept");
        s.write_all(&Encoder::new(255, 190).encode(&heartbeat(), 0))
            .await
            .expect("write");
        assert!(
            tcp_heartbeat(&mut s, 1.5).await,
            "no heartbeat on the second connection"
        );
        let summary = tokio::time::timeout(Duration::from_secs(6), robot)
            .await
            .expect("the robot stopped at its duration")
            .expect("join")
            .expect("the run ends well, not with the closed link");
        assert_eq!(summary.ground_reopens, 1, "{summary:?}");
    });
}

#[test]
fn a_robot_started_before_its_tcpout_ground_station_connects_when_it_comes() {
    runtime().block_on(async {
        // The ground station's port, with nobody listening on it yet.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .expect("bind")
            .local_addr()
            .expect("addr")
            .port();
        let robot = tokio::spawn(run(options(
            virtual_board(),
            &format!("tcpout:127.0.0.1:{port}"),
            4.0,
        )));
        // The robot keeps trying (it used to end at once, with the refusal as its error),
        // and serves its board meanwhile.
        tokio::time::sleep(Duration::from_millis(1200)).await;
        assert!(!robot.is_finished(), "the robot gave up on its ground link");
        let listener = TcpListener::bind(("127.0.0.1", port)).await.expect("bind");
        let (mut s, _) = tokio::time::timeout(Duration::from_secs(2), listener.accept())
            .await
            .expect("the robot connects")
            .expect("accept");
        assert!(tcp_heartbeat(&mut s, 1.5).await, "no heartbeat");
        let summary = tokio::time::timeout(Duration::from_secs(5), robot)
            .await
            .expect("the robot stopped at its duration")
            .expect("join")
            .expect("the run ends well");
        // The first opening is no reopen; the board ran all along.
        assert_eq!(summary.ground_reopens, 0, "{summary:?}");
        assert!(summary.steps > 0, "{summary:?}");
    });
}

#[test]
fn stray_datagrams_on_udpin_do_not_take_the_replies_from_the_ground_station() {
    runtime().block_on(async {
        let (robot, port) = udpin_robot(4.0).await;
        let ground = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let stray = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let to = format!("127.0.0.1:{port}");
        let hb = Encoder::new(255, 190).encode(&heartbeat(), 0);
        ground.send_to(&hb, &to).await.expect("send");
        // A byte that is no MAVLink from another sender every 0.2 s, while the ground listens.
        let noise = async {
            for _ in 0..12 {
                stray.send_to(&[0x42], &to).await.expect("send");
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        };
        let (_, heard) = tokio::join!(noise, udp_heartbeats(&ground, 2.4));
        assert!(heard >= 2, "{heard} heartbeats reached the ground station");
        assert_eq!(
            udp_heartbeats(&stray, 0.1).await,
            0,
            "the stray sender got heartbeats"
        );
        tokio::time::timeout(Duration::from_secs(5), robot)
            .await
            .expect("the robot stopped at its duration")
            .expect("join")
            .expect("run");
    });
}

#[test]
fn a_frame_cut_short_in_a_datagram_does_not_hold_back_the_frames_after_it() {
    runtime().block_on(async {
        let (robot, port) = udpin_robot(3.0).await;
        let ground = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let mut enc = Encoder::new(255, 190);
        // One datagram: a frame whose length byte says 255 (cut short: its datagram ends long
        // before), then the ground station's heartbeat. Held back behind the cut frame until
        // some 270 more bytes came, the heartbeat would leave the robot without a ground
        // station to answer.
        let mut datagram = enc.encode(&heartbeat(), 0);
        datagram[1] = 255;
        datagram.extend(enc.encode(&heartbeat(), 0));
        ground
            .send_to(&datagram, format!("127.0.0.1:{port}"))
            .await
            .expect("send");
        let heard = udp_heartbeats(&ground, 1.5).await;
        assert!(heard >= 1, "{heard} heartbeats reached the ground station");
        let summary: RunSummary = tokio::time::timeout(Duration::from_secs(5), robot)
            .await
            .expect("the robot stopped at its duration")
            .expect("join")
            .expect("run");
        assert!(summary.bad_frames >= 1, "{summary:?}");
    });
}

#[test]
fn a_station_speaking_mavlink_1_is_counted_and_not_served_and_a_mavlink_2_one_is() {
    runtime().block_on(async {
        let (robot, port) = udpin_robot(3.0).await;
        let old = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let to = format!("127.0.0.1:{port}");
        // pymavlink without MAVLINK20: MAVLink 1 heartbeats from 255/190.
        let header = mavlink::MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let mut v1 = Vec::new();
        mavlink::write_v1_msg(&mut v1, header, &heartbeat()).expect("a MAVLink 1 frame");
        for _ in 0..3 {
            old.send_to(&v1, &to).await.expect("send");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        assert_eq!(
            udp_heartbeats(&old, 1.2).await,
            0,
            "the MAVLink 1 station was taken for the ground station"
        );
        let ground = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let hb = Encoder::new(255, 190).encode(&heartbeat(), 0);
        ground.send_to(&hb, &to).await.expect("send");
        assert!(
            udp_heartbeats(&ground, 1.2).await >= 1,
            "no heartbeat for the MAVLink 2 station"
        );
        let summary = tokio::time::timeout(Duration::from_secs(5), robot)
            .await
            .expect("the robot stopped at its duration")
            .expect("join")
            .expect("run");
        assert_eq!(summary.v1_frames, 3, "{summary:?}");
        assert_eq!(summary.bad_frames, 0, "{summary:?}");
    });
}
