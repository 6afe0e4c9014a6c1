//! The thin tokio driver: moves bytes between the board, the ground link and the sans-I/O
//! vehicle core, with one closed event enum and one `select!`. It reads both links all the
//! time (each chunk is decoded and handed to the core at once, so the core never acts on stale
//! buffered data), reopens a board port that went away, checks ground signatures, and logs
//! every frame both ways to a .tlog when asked.

use crate::board::VirtualBoard;
use crate::codec::{signing_timestamp, DecodeStats, Decoder, Encoder, Frame, SigningKey, Verifier};
use crate::conn::{Conn, Link, SEND_TIMEOUT};
use crate::params::RuntimeParams;
use crate::vehicle::{Body, Dest, Vehicle, BOARD_COMPONENT, ROBOT_COMPONENT, SYSTEM_ID};
use anyhow::{Context, Result};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

/// A byte stream to the board.
pub trait BoardIo: AsyncRead + AsyncWrite + Unpin + Send {}
impl<T: AsyncRead + AsyncWrite + Unpin + Send> BoardIo for T {}

/// Where the board is.
pub enum BoardSource {
    /// A serial port (`serial:PATH:BAUD`), reopened when it goes away.
    Conn(Conn),
    /// An in-process stream (the virtual board).
    Stream(Box<dyn BoardIo>),
}

/// What `robot run` needs.
pub struct RunOptions {
    /// Navigator configuration.
    pub cfg: models::config::Config,
    /// Runtime settings.
    pub rt: RuntimeParams,
    /// The board.
    pub board: BoardSource,
    /// The ground link.
    pub ground: Conn,
    /// Signing key for the ground link.
    pub key: Option<SigningKey>,
    /// Write a .tlog here.
    pub tlog: Option<PathBuf>,
    /// Stop after this many seconds (for tests and simulations).
    pub duration: Option<f64>,
    /// Hand back the navigator's map at the end ([`RunSummary::map`]).
    pub keep_map: bool,
    /// Write the navigator's map while the robot runs (`robot run --save-map`).
    pub map_saves: Option<MapSaves>,
}

/// Where the map goes while the robot runs: written every `every_s` seconds, on a thread of its
/// own, so that a slow disk never holds the control loop; a power cut then loses at most that
/// much of the map.
pub struct MapSaves {
    /// Writes the map; called on a blocking thread, one call at a time.
    pub sink: std::sync::Arc<dyn MapSink>,
    /// Seconds between two writes (positive).
    pub every_s: f64,
}

/// Writes a navigator's map (the robot binary's `--save-map` files).
pub trait MapSink: Send + Sync + 'static {
    /// Writes `grid`'s map in place of the last one (nothing while the sonar changed no cell).
    fn save(&self, grid: &models::occupancy::OccupancyGrid) -> std::result::Result<(), String>;
}

/// A write of the map on its way: it hands back the copy it wrote, for the next one to reuse.
type MapWrite = tokio::task::JoinHandle<(
    models::occupancy::OccupancyGrid,
    std::result::Result<(), String>,
)>;

/// The map writes of a run: the one on its way, when the next is due, whether the last failed
/// (said once, until one works again), and the copy of the grid the last one wrote.
struct MapSaving {
    saves: MapSaves,
    next: f64,
    running: Option<MapWrite>,
    failing: bool,
    /// PERF: each write's copy goes into the last one's memory: a new copy of a large grid
    /// (64 MB at 4096 cells a side) costs the control loop mostly in mapping new memory, 22 ms
    /// against 1.9 ms into the last copy for a map of 400 × 400 m.
    spare: Option<models::occupancy::OccupancyGrid>,
}

impl MapSaving {
    /// Hears the write on its way, if it has ended (or, with `wait`, once it ends).
    async fn collect(&mut self, wait: bool) {
        let Some(h) = self.running.take_if(|h| wait || h.is_finished()) else {
            return;
        };
        let r = h.await.map(|(copy, r)| {
            self.spare = Some(copy);
            r
        });
        match r {
            Ok(Ok(())) if self.failing => {
                self.failing = false;
                errln!("robot: the map is written again");
            }
            Ok(Ok(())) => {}
            Ok(Err(e)) if !self.failing => {
                self.failing = true;
                errln!(
                    "robot: {e}; the robot drives on, and tries again every {} s",
                    models::text::Num(self.saves.every_s)
                );
            }
            Ok(Err(_)) => {}
            Err(e) => errln!("robot: the map's writer stopped: {e}"),
        }
    }

    /// Starts a write of `grid`'s map when one is due at `t` and none is on its way.
    fn tick(&mut self, t: f64, grid: &models::occupancy::OccupancyGrid) {
        if t < self.next || self.running.is_some() {
            return;
        }
        self.next = t + self.saves.every_s;
        let copy = match self.spare.take() {
            Some(mut c) => {
                c.clone_from(grid);
                c
            }
            None => grid.clone(),
        };
        let sink = self.saves.sink.clone();
        self.running = Some(tokio::task::spawn_blocking(move || {
            let r = sink.save(&copy);
            (copy, r)
        }));
    }
}

/// Counters at the end of a run, and where it left the robot.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// The navigator's state at its last step (None when it never stepped: no goal came, or
    /// the robot was never armed with its board up).
    pub nav_state: Option<models::navigator::NavState>,
    /// The goal of that step, world frame.
    pub goal: Option<(f64, f64)>,
    /// The believed pose at the end (dead reckoning), world frame.
    pub believed: models::geom::Pose,
    /// Frames the board's line did not take within [`SEND_TIMEOUT`] (dropped).
    pub board_frames_dropped: u64,
    /// Times the ground link (tcpout or a serial radio) was opened again after it closed.
    pub ground_reopens: u64,
    /// Frames with bad checksums or unknown ids, both links.
    pub bad_frames: u64,
    /// Ground frames refused by the signature check.
    pub refused: u64,
    /// MAVLink 1 frames on the ground link, not taken (the robot speaks MAVLink 2); the first
    /// one is said on standard error, with its sender.
    pub v1_frames: u64,
    /// Times the board port was reopened.
    pub reopens: u64,
    /// Control steps.
    pub steps: u64,
    /// The navigator's map at the end, when [`RunOptions::keep_map`] asked for it.
    pub map: Option<models::occupancy::OccupancyGrid>,
}

enum Event {
    Board(std::io::Result<usize>),
    Ground(std::io::Result<usize>),
    GroundOpened(std::io::Result<Link>),
    Timeout,
    Reopen,
    Stop,
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

struct Tlog(Option<std::io::BufWriter<std::fs::File>>);

impl Tlog {
    fn frame(&mut self, bytes: &[u8]) {
        if let Some(w) = &mut self.0 {
            let us = (unix_now() * 1e6) as u64;
            if w.write_all(&us.to_be_bytes())
                .and_then(|_| w.write_all(bytes))
                .is_err()
            {
                errln!("robot: cannot write the tlog any more; logging stops");
                self.0 = None;
            }
        }
    }
    fn flush(&mut self) {
        if let Some(w) = &mut self.0 {
            let _ = w.flush();
        }
    }
}

async fn open_board(conn: &Conn) -> std::io::Result<Box<dyn BoardIo>> {
    match Link::open(conn).await? {
        Link::Serial(p) => Ok(Box::new(p)),
        _ => Err(std::io::Error::other("not a serial port")),
    }
}

/// A ground link being opened: a future of its own, polled beside the links, so that a
/// connect that takes seconds (a far ground station) or minutes (a host that does not answer)
/// never holds the board link.
type Opening = std::pin::Pin<Box<dyn std::future::Future<Output = std::io::Result<Link>> + Send>>;

fn open_ground(conn: &Conn) -> Opening {
    let conn = conn.clone();
    Box::pin(async move { Link::open(&conn).await })
}

/// The ground link's opening, when one is under way.
async fn opened(opening: &mut Option<Opening>) -> std::io::Result<Link> {
    match opening {
        Some(f) => f.await,
        None => std::future::pending().await,
    }
}

async fn read_board(
    board: &mut Option<Box<dyn BoardIo>>,
    buf: &mut [u8],
) -> std::io::Result<usize> {
    match board {
        Some(b) => b.read(buf).await,
        None => std::future::pending().await,
    }
}

async fn recv_ground(ground: &mut Option<Link>, buf: &mut [u8]) -> std::io::Result<usize> {
    match ground {
        Some(g) => g.recv(buf).await,
        None => std::future::pending().await,
    }
}

/// The links and encoders that the core's frames go out on, with the .tlog.
struct Out {
    board: Option<Box<dyn BoardIo>>,
    ground: Option<Link>,
    board_enc: Encoder,
    ground_enc: Encoder,
    tlog: Tlog,
    /// The board's line is not taking frames (said once until it takes one again).
    board_stalled: bool,
    board_dropped: u64,
}

impl Out {
    /// Sends what the core handed out, wheel commands first in line as they came.
    async fn flush(&mut self, vehicle: &mut Vehicle) {
        let ts = signing_timestamp(unix_now());
        while let Some(tx) = vehicle.poll_transmit() {
            let enc = match tx.dest {
                Dest::Board => &mut self.board_enc,
                Dest::Ground => &mut self.ground_enc,
            };
            let bytes = match &tx.body {
                Body::Msg(m) => enc.encode(m, ts),
                Body::Raw { msg_id, payload } => enc.encode_raw(*msg_id, payload, ts),
            };
            self.tlog.frame(&bytes);
            match tx.dest {
                Dest::Board => {
                    let Some(b) = &mut self.board else { continue };
                    match tokio::time::timeout(SEND_TIMEOUT, b.write_all(&bytes)).await {
                        Ok(Ok(())) => {
                            if self.board_stalled {
                                self.board_stalled = false;
                                errln!("robot: the board takes frames again");
                            }
                        }
                        Ok(Err(_)) => {
                            self.board = None;
                            errln!("robot: board port lost; reopening");
                        }
                        Err(_) => {
                            // The board does not read its line: the frame is lost (its parser
                            // skips what part of it went out), the loop goes on.
                            self.board_dropped += 1;
                            if !self.board_stalled {
                                self.board_stalled = true;
                                errln!("robot: the board does not take frames; dropping them");
                            }
                        }
                    }
                }
                Dest::Ground => {
                    // A ground link that cannot take a frame loses it; the next one follows.
                    if let Some(g) = &mut self.ground {
                        let _ = g.send(&bytes).await;
                    }
                }
            }
        }
    }
}

/// Runs the robot until Ctrl-C, SIGTERM or `duration`.
pub async fn run(opts: RunOptions) -> Result<RunSummary> {
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    let mut vehicle = Vehicle::new(opts.cfg, opts.rt, 0.0).map_err(anyhow::Error::msg)?;
    let board_conn = match &opts.board {
        BoardSource::Conn(c) => {
            if !matches!(c, Conn::Serial(..)) {
                anyhow::bail!("--board must be a serial connection (serial:PATH:BAUD)");
            }
            Some(c.clone())
        }
        BoardSource::Stream(_) => None,
    };
    let board: Option<Box<dyn BoardIo>> = match opts.board {
        BoardSource::Stream(s) => Some(s),
        BoardSource::Conn(c) => match open_board(&c).await {
            Ok(b) => Some(b),
            Err(e) => {
                let path = match &c {
                    Conn::Serial(path, _) => path.as_str(),
                    _ => "",
                };
                errln!("robot: cannot open the board port {path}: {e}; retrying every 0.5 s");
                None
            }
        },
    };
    // A stream (tcpout, a serial radio) is opened beside the event loop, at the start and
    // again every 0.5 s after it closed or failed to open: a ground station or a radio that is
    // not there yet (the robot booted first) is waited for while the robot holds. Meanwhile no
    // ground heartbeat comes, and the ground-loss failsafe acts as configured. A socket that
    // cannot be bound (udpin, udpout, tcpin) is a set-up error.
    let ground_is_stream = matches!(opts.ground, Conn::TcpOut(_) | Conn::Serial(..));
    let (ground, mut opening) = if ground_is_stream {
        (None, Some(open_ground(&opts.ground)))
    } else {
        let g = Link::open(&opts.ground)
            .await
            .with_context(|| format!("cannot open the ground link {}", opts.ground))?;
        (Some(g), None)
    };
    // Whether the stream was ever open (its later openings are counted as reopens), and
    // whether the robot said that it is opening it again (once: when it closed, or at the
    // first failure to open).
    let mut ground_was_open = !ground_is_stream;
    let mut reopening_said = false;
    let tlog = Tlog(match &opts.tlog {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p)
                .with_context(|| format!("cannot create the tlog {}", p.display()))?,
        )),
        None => None,
    });
    let mut ground_enc = Encoder::new(SYSTEM_ID, ROBOT_COMPONENT);
    let mut verifier = None;
    if let Some(k) = opts.key {
        ground_enc = ground_enc.with_signing(k.clone(), 0);
        verifier = Some(Verifier::new(k, signing_timestamp(unix_now())));
    }
    let mut out = Out {
        board,
        ground,
        board_enc: Encoder::new(SYSTEM_ID, ROBOT_COMPONENT),
        ground_enc,
        tlog,
        board_stalled: false,
        board_dropped: 0,
    };
    let mut board_dec = Decoder::new();
    let mut ground_dec = Decoder::noting_v1();
    // What of each decoder's counters the summary holds already: a decoder made anew when its
    // link opens again starts from zero.
    let (mut board_counted, mut ground_counted) = (DecodeStats::default(), DecodeStats::default());
    let mut summary = RunSummary::default();
    let mut bbuf = vec![0u8; 4096];
    let mut gbuf = vec![0u8; 65536];
    let mut reopen = tokio::time::interval(Duration::from_millis(500));
    let end = opts.duration.map(|d| t0 + crate::args::duration(d));
    let mut saving = opts.map_saves.map(|saves| MapSaving {
        next: saves.every_s,
        saves,
        running: None,
        failing: false,
        spare: None,
    });
    let stop = crate::signals::stop_requested();
    tokio::pin!(stop);
    loop {
        let wake = t0 + crate::args::duration(vehicle.poll_timeout().max(now() + 2e-4));
        let wake = end.map_or(wake, |e| wake.min(e));
        let closed = (out.board.is_none() && board_conn.is_some())
            || (out.ground.is_none() && opening.is_none());
        let event = tokio::select! {
            r = read_board(&mut out.board, &mut bbuf) => Event::Board(r),
            r = recv_ground(&mut out.ground, &mut gbuf) => Event::Ground(r),
            r = opened(&mut opening), if opening.is_some() => Event::GroundOpened(r),
            _ = tokio::time::sleep_until(wake.into()) => Event::Timeout,
            _ = reopen.tick(), if closed => Event::Reopen,
            _ = &mut stop => Event::Stop,
        };
        let t = now();
        match event {
            Event::Stop => break,
            Event::Board(Ok(n)) if n > 0 => {
                board_dec.push(&bbuf[..n]);
                while let Some(f) = board_dec.next_frame() {
                    out.tlog.frame(f.bytes());
                    if let Ok(m) = f.message() {
                        vehicle.handle_board(t, f.sys(), f.comp(), &m);
                    }
                }
            }
            Event::Board(_) => {
                // End of stream or an error: the port went away.
                out.board = None;
                if board_conn.is_none() {
                    errln!("robot: the board stream closed");
                } else {
                    errln!("robot: board port lost; reopening");
                }
            }
            Event::Reopen => {
                if let (None, Some(c)) = (&out.board, &board_conn) {
                    if let Ok(b) = open_board(c).await {
                        out.board = Some(b);
                        summary.reopens += 1;
                        board_dec = Decoder::new();
                        board_counted = DecodeStats::default();
                        errln!("robot: board port open");
                    }
                }
                if out.ground.is_none() && opening.is_none() {
                    opening = Some(open_ground(&opts.ground));
                }
            }
            Event::GroundOpened(r) => {
                opening = None;
                match r {
                    Ok(g) => {
                        out.ground = Some(g);
                        ground_dec = Decoder::noting_v1();
                        ground_counted = DecodeStats::default();
                        if ground_was_open {
                            summary.ground_reopens += 1;
                            errln!("robot: ground link open again");
                        } else if reopening_said {
                            errln!("robot: ground link open");
                        }
                        ground_was_open = true;
                        reopening_said = false;
                    }
                    Err(e) if !reopening_said => {
                        reopening_said = true;
                        errln!(
                            "robot: cannot open the ground link {}: {e}; retrying every 0.5 s",
                            opts.ground
                        );
                    }
                    Err(_) => {}
                }
            }
            Event::Ground(Ok(0)) if ground_is_stream => {
                out.ground = None;
                reopening_said = true;
                errln!("robot: the ground link closed; reopening every 0.5 s");
            }
            Event::Ground(Ok(n)) => {
                ground_dec.push(&gbuf[..n]);
                // On UDP a datagram holds whole frames: one still incomplete at its end was cut
                // short, and is given up so that the frames behind it are read now (it would
                // hold them back until enough bytes came to fail its checksum, seconds of a
                // ground station's heartbeats).
                let udp = matches!(out.ground, Some(Link::Udp(..)));
                loop {
                    while let Some(f) = ground_dec.next_frame() {
                        out.tlog.frame(f.bytes());
                        if !accept(&mut verifier, &f) {
                            summary.refused += 1;
                            vehicle.add_link_errors(1);
                            continue;
                        }
                        // A good (and, with a key, well signed) frame: on udpin its sender is
                        // where replies go.
                        if let Some(g) = &mut out.ground {
                            g.confirm_sender();
                        }
                        match f.message() {
                            Ok(m) => vehicle.handle_ground(t, f.sys(), f.comp(), &m),
                            Err(_) => vehicle.handle_ground_undecoded(
                                t,
                                f.sys(),
                                f.comp(),
                                f.msg_id(),
                                f.payload(),
                            ),
                        }
                    }
                    if !(udp && ground_dec.give_up_partial()) {
                        break;
                    }
                }
            }
            Event::Ground(Err(e)) => {
                // UDP reports a peer's closed port as an error on the next receive; carry on.
                if ground_is_stream {
                    out.ground = None;
                    reopening_said = true;
                    errln!("robot: ground link: {e}; reopening every 0.5 s");
                }
            }
            Event::Timeout => {
                if end.is_some_and(|e| Instant::now() >= e) {
                    break;
                }
                vehicle.handle_timeout(t);
                out.tlog.flush();
            }
        }
        let (b, g) = (board_dec.stats(), ground_dec.stats());
        let bad =
            (b.bad_frames - board_counted.bad_frames) + (g.bad_frames - ground_counted.bad_frames);
        if bad > 0 {
            vehicle.add_link_errors(bad);
            summary.bad_frames += bad;
        }
        let v1 = g.v1_frames - ground_counted.v1_frames;
        if v1 > 0 {
            if summary.v1_frames == 0 {
                if let Some((sys, comp)) = g.v1_sender {
                    errln!(
                        "robot: ground link: MAVLink 1 frames from system {sys}, component {comp}, not taken: the robot speaks MAVLink 2 (pymavlink: set MAVLINK20=1 before importing it)"
                    );
                }
            }
            summary.v1_frames += v1;
        }
        (board_counted, ground_counted) = (b, g);
        out.flush(&mut vehicle).await;
        if let Some(m) = &mut saving {
            m.collect(false).await;
            m.tick(t, vehicle.navigator().map());
        }
    }
    // Stopped (Ctrl-C, SIGTERM or the duration): the wheels are commanded to zero on the way
    // out.
    vehicle.shutdown(now());
    out.flush(&mut vehicle).await;
    // Then (a slow disk must not hold the stop) the last map write on its way ends before the
    // run does: the caller writes the map at the end, to the same files.
    if let Some(m) = &mut saving {
        m.collect(true).await;
    }
    out.tlog.flush();
    summary.board_frames_dropped = out.board_dropped;
    summary.steps = vehicle.stats().steps;
    summary.nav_state = vehicle.last_nav().map(|n| n.state);
    summary.goal = vehicle.last_goal();
    summary.believed = vehicle.pose();
    if opts.keep_map {
        summary.map = Some(vehicle.navigator().map().clone());
    }
    Ok(summary)
}

fn accept(verifier: &mut Option<Verifier>, f: &Frame) -> bool {
    match verifier {
        Some(v) => v.check(f).is_ok(),
        None => true,
    }
}

/// Runs the virtual board on a byte stream in real time until the stream fails or `duration`
/// passes.
pub async fn run_board<S: AsyncRead + AsyncWrite + Unpin>(
    mut board: VirtualBoard,
    mut io: S,
    duration: Option<f64>,
) -> Result<VirtualBoard> {
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    let mut enc = Encoder::new(SYSTEM_ID, BOARD_COMPONENT);
    let mut dec = Decoder::new();
    let mut buf = vec![0u8; 4096];
    let end = duration.map(|d| t0 + crate::args::duration(d));
    loop {
        let wake = t0 + crate::args::duration(board.poll_timeout().max(now()));
        let wake = end.map_or(wake, |e| wake.min(e));
        tokio::select! {
            r = io.read(&mut buf) => {
                let n = r.context("board line")?;
                if n == 0 {
                    break;
                }
                dec.push(&buf[..n]);
                let t = now();
                while let Some(f) = dec.next_frame() {
                    if let Ok(m) = f.message() {
                        board.handle_message(t, &m);
                    }
                }
            }
            _ = tokio::time::sleep_until(wake.into()) => {
                if end.is_some_and(|e| Instant::now() >= e) {
                    break;
                }
                board.handle_timeout(now());
            }
        }
        let mut out = Vec::new();
        while let Some(m) = board.poll_transmit() {
            out.extend(enc.encode(&m, 0));
        }
        if !out.is_empty() {
            // Nobody reading the line: the bytes are lost, as on a real serial line.
            let _ = tokio::time::timeout(Duration::from_millis(50), io.write_all(&out)).await;
        }
    }
    Ok(board)
}
