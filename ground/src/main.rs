//! `ground`: the ground station: sends goals and missions to the robot, shows its telemetry, and
//! lists and sets its parameters, over the same framing, signing and links as the robot (robot's
//! library).
//!
//! Exit status: 0 done (goal reached, mission complete, home reached, command accepted), 2 bad
//! usage or input, 3 the robot reported a trap, 4 the robot did not answer, 5 the robot
//! refused, 6 the timeout passed, 7 the robot left the command's mode (GUIDED, AUTO, RTL) or
//! was disarmed before it was done.

#![allow(deprecated)] // MISSION_REQUEST (float) still comes from older peers.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use mavlink::dialects::common::*;
use models::text::{excerpt, Num};
use robot::codec::{signing_timestamp, Decoder, Encoder, Verifier};
use robot::conn::{Conn, Link};
use robot::frames::{enu_to_ned, ned_to_enu, yaw_to_theta, GLOBAL_SCALE, LOCAL_SCALE};
use robot::signals::{stop_requested, StopSignal};
use robot::vehicle::{Mode, ROBOT_COMPONENT, SYSTEM_ID};
use robot::{errln, outln};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant, SystemTime};

#[derive(Parser, Debug)]
#[command(
    name = "ground",
    version,
    about = "agvnav ground station",
    after_help = "Exit status: 0 done; 2 bad input; 3 the robot is trapped; 4 the robot does not \
                  answer; 5 it refuses; 6 timeout; 7 the robot left GUIDED, AUTO or RTL, was \
                  disarmed, or took another station's goal; 130 interrupted (Ctrl-C), 143 terminated (SIGTERM), \
                  129 hung up (SIGHUP): goto, mission and rtl switch the robot to HOLD first; 141 the output closed."
)]
struct Cli {
    // These three go before the command or after it (`ground goto 5 7 --link ...`).
    /// Link to the robot: udpin:ADDR, udpout:ADDR, tcpin:ADDR, tcpout:ADDR, serial:PATH:BAUD.
    #[arg(long, global = true, default_value = "udpin:0.0.0.0:14550")]
    link: String,
    /// MAVLink 2 signing key file (64 hex digits, or a passphrase).
    #[arg(long, global = true)]
    signing_key: Option<PathBuf>,
    /// Seconds to wait for the robot's first heartbeat.
    #[arg(long, global = true, default_value_t = 10.0, value_parser = robot::args::seconds)]
    connect_timeout: f64,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Switch to GUIDED, arm and drive to X Y (world frame, metres).
    ///
    /// Waits until the robot says it reached the goal. Ctrl-C (or SIGTERM, or SIGHUP) switches the
    /// robot to HOLD, then exits with 130 (143, 129).
    Goto {
        /// Goal x (east), m.
        // Any value may start with a minus sign: `-.5` too, which is no number to the
        // parser's check for negative numbers, and `-inf`, which is refused as not finite.
        #[arg(allow_hyphen_values = true, value_parser = coordinate)]
        x: f64,
        /// Goal y (north), m.
        #[arg(allow_hyphen_values = true, value_parser = coordinate)]
        y: f64,
        /// Exit once the robot accepted the goal.
        #[arg(long)]
        no_wait: bool,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 300.0, value_parser = robot::args::seconds)]
        timeout: f64,
    },
    /// Upload waypoints (lines of `x y`, a QGC WPL 110 file or a QGroundControl .plan), start
    /// AUTO and follow it.
    ///
    /// A WPL or .plan file may also hold returns to launch (20), changes of speed (178) and
    /// jumps (177: back over a route, so many times or for ever).
    /// Waits until the robot completes the mission. Ctrl-C (or SIGTERM, or SIGHUP) switches the
    /// robot to HOLD, then exits with 130 (143, 129).
    Mission {
        /// The waypoint file.
        file: PathBuf,
        /// Exit once the mission is uploaded and started.
        #[arg(long)]
        no_wait: bool,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 600.0, value_parser = robot::args::seconds)]
        timeout: f64,
    },
    /// Download the robot's mission to FILE as QGC WPL 110 (`-` for standard output): the
    /// file `mission` uploads again.
    ///
    /// Waypoints come as they were uploaded: in the local NED frame (1), x north and y east in
    /// metres, or in a global frame, latitude and longitude in degrees; returns to launch (20),
    /// changes of speed (178) and jumps (177) in the mission frame (2).
    /// The file is checked before connecting, and written (replaced whole) only once the whole
    /// mission has come: an earlier file there stays as it was until then.
    Download {
        /// Where to write it; `-` for standard output.
        file: PathBuf,
    },
    /// Clear the robot's mission (MISSION_CLEAR_ALL); in AUTO it holds.
    Clear,
    /// Print telemetry as it arrives.
    Watch {
        /// One JSON object a line.
        #[arg(long)]
        json: bool,
    },
    /// Switch to RTL, arm and drive back to the start (the robot's home position).
    ///
    /// Waits until the robot says it is home; it stops there, still in RTL. Ctrl-C (or
    /// SIGTERM, or SIGHUP) switches the robot to HOLD, then exits with 130 (143, 129).
    Rtl {
        /// Exit once the robot has switched to RTL.
        #[arg(long)]
        no_wait: bool,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 300.0, value_parser = robot::args::seconds)]
        timeout: f64,
    },
    /// Switch to HOLD.
    Stop,
    /// Pause (DO_PAUSE_CONTINUE): the robot holds, keeping its goal, mission or way home for
    /// `continue`.
    Pause,
    /// Go on with what `pause` paused (refused when nothing is, or the mode was set since).
    Continue,
    /// Disarm: the wheels stop, in any mode, until a goto or a mission arms the robot again.
    Disarm,
    /// Cap the robot's speed at SPEED m/s (DO_CHANGE_SPEED), in every mode, until the next
    /// change; or, with --lift, lift the cap: the robot's own top speed again.
    Speed {
        /// The speed, m/s: positive.
        #[arg(
            value_parser = speed_value,
            required_unless_present = "lift",
            allow_hyphen_values = true
        )]
        speed: Option<f32>,
        /// Lift the cap instead.
        #[arg(long, conflicts_with = "speed")]
        lift: bool,
    },
    /// Show how often the robot sends a telemetry message, or set it (HZ), turn it off
    /// (--off) or give it its default back (--default), by SET_MESSAGE_INTERVAL.
    ///
    /// MESSAGE is a MAVLink message name (GLOBAL_POSITION_INT, VFR_HUD, ...) or id. The robot
    /// streams SYS_STATUS, MISSION_CURRENT, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE,
    /// NAV_CONTROLLER_OUTPUT and VFR_HUD; it refuses others (status 5) and keeps its heartbeat
    /// at 1 Hz. The rates last until the robot restarts.
    Rate {
        /// The message: its name or its id.
        #[arg(value_parser = message_of)]
        message: (u16, &'static str),
        /// Messages a second: in [1e-9, 10000].
        #[arg(
            value_parser = rate_value,
            conflicts_with_all = ["off", "default"],
            allow_hyphen_values = true
        )]
        hz: Option<f64>,
        /// Stop sending it.
        #[arg(long, conflicts_with = "default")]
        off: bool,
        /// Back to the robot's own rate for it.
        #[arg(long)]
        default: bool,
    },
    /// List the robot's parameters, show one (NAME), or set one (NAME VALUE).
    Param {
        /// The parameter's id, as the list prints it.
        name: Option<String>,
        /// The value to set.
        #[arg(allow_hyphen_values = true, value_parser = param_value)]
        value: Option<f32>,
    },
}

struct Failure(u8, String);

/// A parameter's new value: a finite number within MAVLink's f32 (a parameter's type), checked
/// before connecting. NaN, an infinity or 1e39 (an f32 infinity) would reach the robot, which
/// refuses it, as the robot's refusal (status 5) rather than as bad input.
fn param_value(s: &str) -> std::result::Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!(
            "{s} must be a finite number, within ±3.4e38 (MAVLink's f32)"
        )),
        Err(e) => Err(not_a_number(s, e)),
    }
}

/// Why `s`, which is no number, was refused: an argument that takes a minus sign takes any
/// word starting with one, so a mistyped option comes here and is named as such.
fn not_a_number(s: &str, e: impl std::fmt::Display) -> String {
    if s.starts_with("--") {
        format!("{s} is not a number, nor an option of this command (see its --help)")
    } else {
        format!("{s} is not a number: {e}")
    }
}

/// A goal's coordinate, m (its finiteness is checked with the goal).
fn coordinate(s: &str) -> std::result::Result<f64, String> {
    s.trim().parse::<f64>().map_err(|e| not_a_number(s, e))
}

/// A speed cap: a positive number of m/s, as MAVLink's f32 holds it, checked before connecting.
fn speed_value(s: &str) -> std::result::Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(_) => Err(format!(
            "{s} must be a positive speed in m/s (HOLD stops the robot)"
        )),
        Err(e) => Err(not_a_number(s, e)),
    }
}

/// A message by its MAVLink name (in any case) or its id, with its name: checked before
/// connecting. MESSAGE_INTERVAL, which says a message's rate, holds a 16-bit id.
fn message_of(s: &str) -> std::result::Result<(u16, &'static str), String> {
    use mavlink::Message;
    let t = s.trim();
    let id = match t.parse::<u32>() {
        Ok(id) => id,
        Err(_) => MavMessage::message_id_from_name(&t.to_ascii_uppercase())
            .ok_or_else(|| format!("{s} is not a MAVLink message name or id"))?,
    };
    let name = MavMessage::default_message_from_id(id)
        .map(|m| m.message_name())
        .ok_or_else(|| format!("{s} is not a message of MAVLink's common set"))?;
    let id = u16::try_from(id).map_err(|_| format!("{name}: its id {id} is beyond 65535"))?;
    Ok((id, name))
}

/// Messages a second, as the robot takes them: at most [`robot::args::MAX_RATE_HZ`], and one
/// at least every [`robot::args::MAX_SECONDS`].
fn rate_value(s: &str) -> std::result::Result<f64, String> {
    let (lo, hi) = (1.0 / robot::args::MAX_SECONDS, robot::args::MAX_RATE_HZ);
    match s.trim().parse::<f64>() {
        Ok(v) if (lo..=hi).contains(&v) => Ok(v),
        Ok(_) => Err(format!(
            "{s} must be a rate in [{}, {}] Hz (--off stops the message)",
            Num(lo),
            Num(hi)
        )),
        Err(e) => Err(not_a_number(s, e)),
    }
}

/// Whether a tcpout connection failed because nothing answers there (refused, reset, timed
/// out), not because of this machine's set-up.
fn robot_absent(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(
        e.kind(),
        ConnectionRefused | ConnectionReset | ConnectionAborted | TimedOut
    )
}

/// The ground station's system and component ids (a GCS's, as QGroundControl's).
const GCS_SYSTEM: u8 = 255;
const GCS_COMPONENT: u8 = 190;

/// A reply the robot addressed to another ground station (its target neither this one nor
/// broadcast, 0), or for a mission of another type (a geofence upload, say).
fn not_for_us(m: &MavMessage) -> bool {
    let mission = |t: MavMissionType| t != MavMissionType::MAV_MISSION_TYPE_MISSION;
    let (sys, comp) = match m {
        MavMessage::COMMAND_ACK(a) => (a.target_system, a.target_component),
        MavMessage::MISSION_REQUEST_INT(r) if !mission(r.mission_type) => {
            (r.target_system, r.target_component)
        }
        MavMessage::MISSION_REQUEST(r) if !mission(r.mission_type) => {
            (r.target_system, r.target_component)
        }
        MavMessage::MISSION_ACK(a) if !mission(a.mission_type) => {
            (a.target_system, a.target_component)
        }
        MavMessage::MISSION_REQUEST_INT(_)
        | MavMessage::MISSION_REQUEST(_)
        | MavMessage::MISSION_ACK(_) => return true,
        _ => return false,
    };
    (sys != 0 && sys != GCS_SYSTEM) || (comp != 0 && comp != GCS_COMPONENT)
}

fn fail<T>(code: u8, msg: impl Into<String>) -> std::result::Result<T, Failure> {
    Err(Failure(code, msg.into()))
}

struct Station {
    link: Link,
    enc: Encoder,
    dec: Decoder,
    verifier: Option<Verifier>,
    buf: Vec<u8>,
    next_hb: Instant,
    robot: Option<(u8, u8)>,
    mode: Option<u32>,
    refused: u64,
    texts: robot::gcs::TextJoiner,
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

impl Station {
    async fn send(&mut self, msg: &MavMessage) {
        let bytes = self.enc.encode(msg, signing_timestamp(unix_now()));
        let _ = self.link.send(&bytes).await;
    }

    async fn heartbeat_if_due(&mut self) {
        if Instant::now() >= self.next_hb {
            self.next_hb = Instant::now() + Duration::from_secs(1);
            self.send(&robot::gcs::heartbeat()).await;
        }
    }

    /// The text a STATUSTEXT completes (chunks joined again), if any.
    fn text_of(&mut self, m: &MavMessage) -> Option<String> {
        match m {
            MavMessage::STATUSTEXT(t) => self.texts.push(t),
            _ => None,
        }
    }

    /// [`Station::text_of`], shown on stderr as the robot's: every command passes the texts
    /// that come during it to the joiner and the operator, so that one arriving while the
    /// station waits for an answer is neither lost nor cut in two.
    fn shown_text(&mut self, m: &MavMessage) -> Option<String> {
        let t = self.text_of(m)?;
        errln!("robot: {t}");
        Some(t)
    }

    /// The next message from the robot, or `None` at `deadline`; keeps the heartbeat going. A
    /// stream link (tcpout, serial) that closes or fails ends the command (status 4).
    async fn next(
        &mut self,
        deadline: Instant,
    ) -> std::result::Result<Option<MavMessage>, Failure> {
        loop {
            while let Some(f) = self.dec.next_frame() {
                // Only the robot's frames matter, and only they count in the key hint: other
                // systems on the link (another vehicle, a station) need not sign for us.
                if f.sys() != SYSTEM_ID || f.comp() != ROBOT_COMPONENT {
                    continue;
                }
                if let Some(v) = &mut self.verifier {
                    if v.check(&f).is_err() {
                        self.refused += 1;
                        continue;
                    }
                }
                if let Ok(m) = f.message() {
                    if not_for_us(&m) {
                        continue;
                    }
                    // On udpin, replies go to whoever sent the robot's good frames.
                    self.link.confirm_sender();
                    if let MavMessage::HEARTBEAT(h) = &m {
                        self.robot = Some((f.sys(), f.comp()));
                        self.mode = Some(h.custom_mode);
                    }
                    return Ok(Some(m));
                }
            }
            // A UDP datagram holds whole frames: one still incomplete at its end is cut short.
            if matches!(self.link, Link::Udp(..)) && self.dec.give_up_partial() {
                continue;
            }
            self.heartbeat_if_due().await;
            let wake = deadline.min(self.next_hb);
            if Instant::now() >= deadline {
                return Ok(None);
            }
            tokio::select! {
                r = self.link.recv(&mut self.buf) => {
                    // On UDP an empty datagram is no end, and an error (an ICMP report) passes.
                    let udp = matches!(self.link, Link::Udp(..));
                    match r {
                        Ok(0) if !udp => return fail(4, "the robot closed the link"),
                        Err(e) if !udp => return fail(4, format!("the link to the robot failed: {e}")),
                        Ok(n) => {
                            let chunk = self.buf[..n].to_vec();
                            self.dec.push(&chunk);
                        }
                        Err(_) => {}
                    }
                }
                _ = tokio::time::sleep_until(wake.into()) => {}
            }
        }
    }

    async fn connect(&mut self, timeout: f64, what: &str) -> std::result::Result<(), Failure> {
        let deadline = Instant::now() + robot::args::duration(timeout);
        while self.robot.is_none() {
            if self.next(deadline).await?.is_none() {
                let extra = if self.refused > 0 {
                    format!(
                        " ({} of its frames failed the signature check: is the key right?)",
                        self.refused
                    )
                } else {
                    String::new()
                };
                return fail(
                    4,
                    format!("no heartbeat from the robot on {what} within {timeout} s{extra}"),
                );
            }
        }
        Ok(())
    }

    /// Sends a COMMAND_LONG until its COMMAND_ACK comes (3 tries, 1 s each). A temporary
    /// refusal (e.g. arming before the board's first readings) is tried again after the second;
    /// IN_PROGRESS is no answer yet (the final ACK follows).
    async fn command(&mut self, cmd: MavCmd, p1: f32, p2: f32) -> std::result::Result<(), Failure> {
        let mut refused = None;
        let mut in_progress = false;
        for _ in 0..3 {
            self.send(&robot::gcs::command(cmd, p1, p2)).await;
            let deadline = Instant::now() + Duration::from_secs(1);
            while let Some(m) = self.next(deadline).await? {
                self.shown_text(&m);
                if let MavMessage::COMMAND_ACK(a) = m {
                    if a.command != cmd {
                        continue;
                    }
                    match a.result {
                        MavResult::MAV_RESULT_ACCEPTED => return Ok(()),
                        MavResult::MAV_RESULT_IN_PROGRESS => in_progress = true,
                        MavResult::MAV_RESULT_TEMPORARILY_REJECTED => {
                            refused = Some(a.result);
                            // Wait out the second (heartbeats go on), then try again.
                            while let Some(m) = self.next(deadline).await? {
                                self.shown_text(&m);
                            }
                            break;
                        }
                        r => return fail(5, format!("the robot refused {cmd:?}: {r:?}")),
                    }
                }
            }
        }
        match refused {
            Some(r) => fail(5, format!("the robot refused {cmd:?}: {r:?} (3 tries)")),
            None if in_progress => fail(
                4,
                format!("the robot began {cmd:?} but did not say it finished (3 tries)"),
            ),
            None => fail(4, format!("the robot did not answer {cmd:?} (3 tries)")),
        }
    }

    /// The robot's home position (east, north), asked for with GET_HOME_POSITION (3 tries,
    /// 1 s each).
    /// Sends `ask` until `answer` takes one of the robot's messages (3 tries, 1 s each; the
    /// robot's texts are shown on the way): `answer` gives `Some(Ok(v))` for the reply,
    /// `Some(Err(..))` for a refusal that ends the command, `None` to wait on. Without a reply,
    /// status 4, with `what` (which the robot did not do).
    async fn ask<T>(
        &mut self,
        ask: &MavMessage,
        what: &str,
        mut answer: impl FnMut(MavMessage) -> Option<std::result::Result<T, Failure>>,
    ) -> std::result::Result<T, Failure> {
        for _ in 0..3 {
            self.send(ask).await;
            let deadline = Instant::now() + Duration::from_secs(1);
            while let Some(m) = self.next(deadline).await? {
                self.shown_text(&m);
                if let Some(r) = answer(m) {
                    return r;
                }
            }
        }
        fail(4, format!("the robot did not {what} (3 tries)"))
    }

    async fn home(&mut self) -> std::result::Result<(f64, f64), Failure> {
        let ask = robot::gcs::command(MavCmd::MAV_CMD_GET_HOME_POSITION, 0.0, 0.0);
        self.ask(&ask, "say where its home is", |m| match m {
            MavMessage::HOME_POSITION(h) if h.x.is_finite() && h.y.is_finite() => {
                Some(Ok(ned_to_enu(f64::from(h.x), f64::from(h.y))))
            }
            _ => None,
        })
        .await
    }

    /// The interval in µs at which the robot sends message `id` (−1 off, 0 not sent), asked for
    /// as a MESSAGE_INTERVAL with REQUEST_MESSAGE (3 tries, 1 s each); a refusal is status 5.
    async fn interval(&mut self, id: u16) -> std::result::Result<i32, Failure> {
        let ask = robot::gcs::command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 244.0, f32::from(id));
        self.ask(&ask, "say the message's interval", |m| match m {
            MavMessage::MESSAGE_INTERVAL(i) if i.message_id == id => Some(Ok(i.interval_us)),
            MavMessage::COMMAND_ACK(a)
                if a.command == MavCmd::MAV_CMD_REQUEST_MESSAGE
                    && a.result != MavResult::MAV_RESULT_ACCEPTED =>
            {
                Some(fail(
                    5,
                    format!("the robot refused to say the interval: {:?}", a.result),
                ))
            }
            _ => None,
        })
        .await
    }

    async fn set_mode(&mut self, m: Mode) -> std::result::Result<(), Failure> {
        self.command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, m.custom_mode() as f32)
            .await
    }
}

/// How long [`follow`] waits, once the robot has left the command's mode or been disarmed, for
/// the news that explains it (a trap, the mission's end, which a MISSION_CURRENT repeats within
/// a second) or for the mode or the arming to come back, before it gives up on the command.
const LEFT_MODE_GRACE: Duration = Duration::from_secs(3);

/// How near the goal the robot's reported position must be for `goto` to send the goal again
/// (see [`follow`]), in metres: beyond any goal tolerance a robot would use.
const NEAR_GOAL_M: f64 = 1.0;

/// How often `goto` sends the goal again while the robot is near it.
const RESEND_NEAR_GOAL: Duration = Duration::from_secs(5);

/// How long the robot may say nothing before `goto`, `mission` and `watch` say so: its
/// heartbeat comes every second.
const SILENCE: Duration = Duration::from_secs(5);

/// The start of the robot's text when the ground-link failsafe holds it: it resumes the mode
/// when it hears a ground station again, so the command is paused, not over.
const GROUND_LOSS_TEXT: &str = "failsafe: ground link lost, holding";

/// Shows the robot's progress in `mode` (GUIDED for a goal, AUTO for a mission, RTL for home)
/// on stderr, once a second, until `done` says the command is over. Fails with 3 on a trap, 6 at the
/// timeout, and 7 when the robot leaves `mode` for good (another station's command, a mode
/// switch on the robot) or is disarmed for good (another station's disarm: the robot stays in
/// `mode` but its wheels stop until it is armed again), each after [`LEFT_MODE_GRACE`].
///
/// A goal that another station gives the robot meanwhile ends `goto` with 7 too.
///
/// For a mission, `waypoints` are its items' positions (east, north; `None` for a global one),
/// and the progress line names the waypoint that the robot's MISSION_CURRENT says it drives to,
/// with the distance to it.
///
/// With a `goal` and its `target` message, the target is sent again every
/// [`RESEND_NEAR_GOAL`] while the robot reports itself within [`NEAR_GOAL_M`] of the goal: a
/// robot that reached it says "goal reached" again, so a lost text costs seconds, not the
/// timeout.
async fn follow(
    st: &mut Station,
    timeout: f64,
    goal: Option<((f64, f64), &MavMessage)>,
    waypoints: &[Option<(f64, f64)>],
    mode: Mode,
    mut done: impl FnMut(&MavMessage, Option<&str>) -> bool,
) -> std::result::Result<(), Failure> {
    let (goal, target) = (goal.map(|g| g.0), goal.map(|g| g.1));
    let mut last_sent = Instant::now();
    let deadline = Instant::now() + robot::args::duration(timeout);
    let mut last_print = Instant::now();
    let mut last_heard = Instant::now();
    let mut pos = None;
    let mut current: Option<u16> = None;
    // Whether a heartbeat showed the robot in `mode` (one sent before the switch may still say
    // otherwise), since when and for which mode its heartbeats say it has left it, and whether
    // it said it holds for the ground-link failsafe.
    let mut seen_in_mode = false;
    let mut left: Option<(Instant, u32)> = None;
    let mut paused = false;
    // Likewise whether a heartbeat showed the robot armed (this command armed it), and since
    // when its heartbeats say it is disarmed.
    let mut seen_armed = false;
    let mut disarmed: Option<Instant> = None;
    loop {
        if disarmed.is_some_and(|since| since.elapsed() >= LEFT_MODE_GRACE) {
            return fail(
                7,
                format!(
                    "the robot was disarmed in {} before it was done (another station's \
                     command): its wheels stay stopped until it is armed again",
                    mode.name()
                ),
            );
        }
        if let Some((since, m)) = left {
            if since.elapsed() >= LEFT_MODE_GRACE {
                let now_in =
                    Mode::from_custom(m).map_or_else(|| format!("mode {m}"), |m| m.name().into());
                return fail(
                    7,
                    format!(
                        "the robot left {} for {now_in} before it was done \
                         (another station's command, or a switch on the robot)",
                        mode.name()
                    ),
                );
            }
        }
        let soon = (Instant::now() + Duration::from_secs(1)).min(deadline);
        let soon = left.map_or(soon, |(since, _)| soon.min(since + LEFT_MODE_GRACE));
        let soon = disarmed.map_or(soon, |since| soon.min(since + LEFT_MODE_GRACE));
        let Some(m) = st.next(soon).await? else {
            if Instant::now() >= deadline {
                return fail(6, format!("timeout: {timeout} s passed"));
            }
            if last_heard.elapsed() > SILENCE {
                errln!(
                    "no word from the robot for {:.0} s",
                    last_heard.elapsed().as_secs_f64()
                );
            }
            continue;
        };
        last_heard = Instant::now();
        if let MavMessage::HEARTBEAT(h) = &m {
            if h.custom_mode == mode.custom_mode() {
                seen_in_mode = true;
                left = None;
                paused = false;
            } else if seen_in_mode && !paused {
                let since = left.map_or_else(Instant::now, |(t, _)| t);
                left = Some((since, h.custom_mode));
            }
            if h.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
            {
                seen_armed = true;
                disarmed = None;
            } else if seen_armed {
                disarmed.get_or_insert_with(Instant::now);
            }
        }
        if let MavMessage::MISSION_CURRENT(c) = &m {
            current = Some(c.seq);
        }
        if let MavMessage::LOCAL_POSITION_NED(p) = &m {
            let (x, y) = ned_to_enu(p.x as f64, p.y as f64);
            pos = Some((x, y));
            if let (Some((gx, gy)), Some(t)) = (goal, target) {
                if models::fmath::hypot(gx - x, gy - y) <= NEAR_GOAL_M
                    && last_sent.elapsed() >= RESEND_NEAR_GOAL
                {
                    st.send(t).await;
                    last_sent = Instant::now();
                }
            }
        }
        // The robot echoes every target it takes: one that is not ours came from another
        // station, and the goal followed here is no longer the robot's.
        if let (
            MavMessage::POSITION_TARGET_LOCAL_NED(p),
            Some(MavMessage::SET_POSITION_TARGET_LOCAL_NED(ours)),
        ) = (&m, target)
        {
            if (p.x, p.y) != (ours.x, ours.y) {
                let (x, y) = ned_to_enu(p.x as f64, p.y as f64);
                return fail(
                    7,
                    format!("another station sent the robot to {x:.2} {y:.2}"),
                );
            }
        }
        let text = st.shown_text(&m);
        if let Some(t) = &text {
            if t.starts_with("trapped") {
                return fail(3, t.clone());
            }
            // The robot names every goal it takes (to the centimetre, of the f32 it got): a goal
            // in global coordinates from another station comes with no local echo, only that.
            if let (Some((gx, gy)), Some((x, y))) = (goal, goal_named(t)) {
                let (gx, gy) = (f64::from(gx as f32), f64::from(gy as f32));
                if (x - gx).abs() > 0.006 || (y - gy).abs() > 0.006 {
                    return fail(
                        7,
                        format!("another station sent the robot to {x:.2} {y:.2}"),
                    );
                }
            }
            if t.starts_with(GROUND_LOSS_TEXT) {
                errln!("the robot holds until it hears this station again");
                paused = true;
                left = None;
            }
            // The link back with nothing resumed: a HOLD or a pause came meanwhile (another
            // station's), and the robot stays; the hold is then a mode left like any other.
            if paused && t.starts_with("ground link back") && !t.ends_with(" resumed") {
                paused = false;
            }
        }
        if done(&m, text.as_deref()) {
            return Ok(());
        }
        if last_print.elapsed() >= Duration::from_secs(1) {
            last_print = Instant::now();
            let mode = st
                .mode
                .and_then(Mode::from_custom)
                .map_or("?", |m| m.name());
            let next = current.and_then(|k| Some((k, *waypoints.get(usize::from(k))?)));
            match (pos, goal, next) {
                (Some((x, y)), Some((gx, gy)), _) => errln!(
                    "at {x:.2} {y:.2}, {:.2} m to go, {mode}",
                    models::fmath::hypot(gx - x, gy - y)
                ),
                (Some((x, y)), None, Some((k, Some((wx, wy))))) => errln!(
                    "at {x:.2} {y:.2}, {:.2} m to waypoint {k} ({wx:.2} {wy:.2}), {mode}",
                    models::fmath::hypot(wx - x, wy - y)
                ),
                (Some((x, y)), None, Some((k, None))) => {
                    errln!("at {x:.2} {y:.2}, to waypoint {k}, {mode}")
                }
                (Some((x, y)), None, None) => errln!("at {x:.2} {y:.2}, {mode}"),
                _ => {}
            }
        }
    }
}

/// The goal a robot's "goal X Y" text names (world frame, metres).
fn goal_named(text: &str) -> Option<(f64, f64)> {
    let mut words = text.strip_prefix("goal ")?.split(' ');
    let x = words.next()?.parse::<f64>().ok()?;
    let y = words.next()?.parse::<f64>().ok()?;
    words.next().is_none().then_some((x, y))
}

/// A coordinate as MISSION_ITEM_INT's scaled i32 (`scale` 1e4 for metres, 1e7 for degrees),
/// refused beyond ±`max` so that it neither saturates nor wraps.
fn scaled(v: f64, scale: f64, what: &str, max: f64) -> Result<i32> {
    if v.is_nan() || v.abs() > max {
        bail!("{what} {} must be within ±{max}", Num(v));
    }
    Ok((v * scale).round() as i32)
}

/// Metres as i32 × 1e4 reach about 214 km.
const LOCAL_MAX_M: f64 = i32::MAX as f64 / LOCAL_SCALE;

/// A waypoint's frame and scaled coordinates: frame 1 (local NED, metres north and east) or
/// 0, 3, 5 and 6 (global, latitude and longitude in degrees: 5 and 6 are the integer forms of
/// 0 and 3, which a download gives back as a station uploaded them), as QGC WPL and `.plan`
/// files number them.
fn frame_xy(frame: u64, a: f64, b: f64) -> Result<(MavFrame, i32, i32)> {
    Ok(match frame {
        1 => (
            MavFrame::MAV_FRAME_LOCAL_NED,
            scaled(a, LOCAL_SCALE, "x (north, m)", LOCAL_MAX_M)?,
            scaled(b, LOCAL_SCALE, "y (east, m)", LOCAL_MAX_M)?,
        ),
        0 | 3 | 5 | 6 => (
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            scaled(a, GLOBAL_SCALE, "latitude", 90.0)?,
            scaled(b, GLOBAL_SCALE, "longitude", 180.0)?,
        ),
        other => bail!("frame {other} is not supported (1 local NED; 0, 3, 5 or 6 global)"),
    })
}

/// The `seq`-th NAV_WAYPOINT of an upload; MISSION_COUNT's u16 counts at most 65535 of them
/// (seq 0 to 65534).
fn waypoint(seq: usize, (frame, x, y): (MavFrame, i32, i32)) -> Result<MISSION_ITEM_INT_DATA> {
    Ok(robot::gcs::waypoint(item_seq(seq)?, frame, x, y))
}

/// The `seq`-th item of an upload as a u16 (see [`waypoint`]).
fn item_seq(seq: usize) -> Result<u16> {
    u16::try_from(seq)
        .ok()
        .filter(|&s| s < u16::MAX)
        .context("a mission holds at most 65535 waypoints")
}

/// The mission commands a file may hold: NAV_WAYPOINT (16); NAV_RETURN_TO_LAUNCH (20), which
/// drives home (a ground station's "return at the end" item; its frame and position are
/// ignored); and DO_CHANGE_SPEED (178), which sets the speed from there on (a ground station's
/// mission speed), with its type in param 1 and its speed in param 2.
const NAV_WAYPOINT: u64 = 16;
const NAV_RETURN_TO_LAUNCH: u64 = 20;
const DO_JUMP: u64 = 177;
const DO_CHANGE_SPEED: u64 = 178;
const ONLY_THESE: &str = "only NAV_WAYPOINT (16), NAV_RETURN_TO_LAUNCH (20), DO_JUMP (177) and \
                          DO_CHANGE_SPEED (178) items are supported";

/// The `seq`-th item of an upload: a DO_CHANGE_SPEED of type `kind` (0 airspeed or 1 ground
/// speed: the same to a rover) to `speed` m/s, or −1 (no change) or −2 (the cap lifted).
fn change_speed(seq: usize, kind: f64, speed: f64) -> Result<MISSION_ITEM_INT_DATA> {
    if !robot::gcs::speed_type_taken(kind as f32) {
        bail!("a DO_CHANGE_SPEED's type (param 1) must be 0 or 1, ground speed (got {kind})");
    }
    // Beyond f32, a speed becomes an infinity, which is not taken.
    if !robot::gcs::speed_taken(speed as f32) {
        bail!("a DO_CHANGE_SPEED's speed (param 2) must be positive, -1 or -2 (got {speed})");
    }
    Ok(robot::gcs::change_speed(item_seq(seq)?, speed as f32))
}

/// The `seq`-th item of an upload: a DO_JUMP to item `to` (its seq in the upload), `repeat`
/// times (−1: for ever). Whether `to` is another item of the mission is checked once the file
/// is read whole ([`check_jumps`]).
fn jump(seq: usize, to: f64, repeat: f64) -> Result<MISSION_ITEM_INT_DATA> {
    if !(to.fract() == 0.0 && (0.0..f64::from(u16::MAX)).contains(&to)) {
        bail!("a DO_JUMP's target (param 1) must be an item's number (got {to})");
    }
    // Beyond f32, a repeat becomes an infinity, which is not taken.
    if !robot::gcs::jump_repeat_taken(repeat as f32) {
        bail!("a DO_JUMP's repeat (param 2) must be -1 (for ever) or 0 to 32767 (got {repeat})");
    }
    Ok(robot::gcs::jump(item_seq(seq)?, to as u16, repeat as i32))
}

/// Every DO_JUMP of `items` goes to another item of them.
fn check_jumps(items: &[MISSION_ITEM_INT_DATA]) -> Result<()> {
    // At most 65535 items: their seqs are u16 (`item_seq`).
    let count = items.len() as u16;
    for it in items
        .iter()
        .filter(|i| i.command == MavCmd::MAV_CMD_DO_JUMP)
    {
        if !robot::gcs::jump_target_taken(it.param1, it.seq, count) {
            bail!(
                "item {} jumps to item {}, which is not another item of the {count} the mission \
                 holds",
                it.seq,
                it.param1
            );
        }
    }
    Ok(())
}

/// Whether a mission item drives somewhere (a waypoint, or home), not only changes the speed or
/// jumps.
fn drives(item: &MISSION_ITEM_INT_DATA) -> bool {
    !matches!(
        item.command,
        MavCmd::MAV_CMD_DO_CHANGE_SPEED | MavCmd::MAV_CMD_DO_JUMP
    )
}

/// The mission file at `path`, whose text is `text`: [`parse_mission`], except that a file
/// named `.plan` is QGroundControl's whatever it starts with (when it is not JSON, that is what
/// is wrong with it, not that its lines are no waypoints).
fn parse_mission_file(path: &std::path::Path, text: &str) -> Result<Vec<MISSION_ITEM_INT_DATA>> {
    if path
        .extension()
        .is_some_and(|x| x.eq_ignore_ascii_case("plan"))
    {
        parse_plan(text)
    } else {
        parse_mission(text)
    }
}

/// A mission file: a QGroundControl `.plan` (JSON), a QGC WPL 110 file, or lines of `x y`
/// (metres, world frame); `#` starts a comment line.
fn parse_mission(text: &str) -> Result<Vec<MISSION_ITEM_INT_DATA>> {
    if text.trim_start().starts_with('{') {
        return parse_plan(text);
    }
    let mut items = Vec::new();
    let mut lines = text.lines().enumerate().peekable();
    let wpl = lines
        .peek()
        .is_some_and(|(_, l)| l.trim().starts_with("QGC WPL"));
    if wpl {
        lines.next();
    }
    for (i, line) in lines {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        let item = || -> Result<MISSION_ITEM_INT_DATA> {
            let num = |k: usize| -> Result<f64> {
                f.get(k)
                    .and_then(|s| s.parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .with_context(|| format!("field {} is not a number: {:?}", k + 1, excerpt(l)))
            };
            let fxy = if wpl {
                if f.len() < 12 {
                    bail!("a QGC WPL line has 12 fields: {:?}", excerpt(l));
                }
                match num(3)? {
                    c if c == NAV_RETURN_TO_LAUNCH as f64 => {
                        return Ok(robot::gcs::return_to_launch(item_seq(items.len())?))
                    }
                    c if c == DO_CHANGE_SPEED as f64 => {
                        return change_speed(items.len(), num(4)?, num(5)?)
                    }
                    c if c == DO_JUMP as f64 => return jump(items.len(), num(4)?, num(5)?),
                    c if c == NAV_WAYPOINT as f64 => {}
                    c => bail!("{ONLY_THESE} (got {c})"),
                }
                frame_xy(num(2)? as u64, num(8)?, num(9)?)?
            } else {
                if f.len() != 2 {
                    bail!("expected `x y` (metres, world frame): {:?}", excerpt(l));
                }
                let (n, e) = enu_to_ned(num(0)?, num(1)?);
                (
                    MavFrame::MAV_FRAME_LOCAL_NED,
                    scaled(n, LOCAL_SCALE, "y (north, m)", LOCAL_MAX_M)?,
                    scaled(e, LOCAL_SCALE, "x (east, m)", LOCAL_MAX_M)?,
                )
            };
            waypoint(items.len(), fxy)
        };
        items.push(item().with_context(|| format!("line {}", i + 1))?);
    }
    if !items.iter().any(drives) {
        bail!("the mission file has no waypoints");
    }
    check_jumps(&items)?;
    Ok(items)
}

/// A QGroundControl `.plan` file: the SimpleItem NAV_WAYPOINTs (command 16) of its mission, in a
/// global (0, 3) or local NED (1) frame, latitude and longitude (or x, y) in `params[4..6]`,
/// and its NAV_RETURN_TO_LAUNCH (20), DO_CHANGE_SPEED (178) and DO_JUMP (177) items; a jump's
/// target is the `doJumpId` of an item of the plan, as QGroundControl writes it.
/// Its geofence and rally points are not sent (the robot keeps none).
fn parse_plan(text: &str) -> Result<Vec<MISSION_ITEM_INT_DATA>> {
    let v: serde_json::Value = serde_json::from_str(text).context("not a JSON .plan file")?;
    if v["fileType"] != "Plan" {
        bail!("a .plan file says \"fileType\": \"Plan\"");
    }
    let plan_items = v["mission"]["items"]
        .as_array()
        .context("the .plan file has no mission.items")?;
    // QGroundControl numbers a plan's items by `doJumpId`, which its jumps name.
    let jump_ids: Vec<Option<u64>> = plan_items
        .iter()
        .map(|it| it["doJumpId"].as_u64())
        .collect();
    let mut items = Vec::new();
    for (k, it) in plan_items.iter().enumerate() {
        let item = || -> Result<MISSION_ITEM_INT_DATA> {
            if it["type"] != "SimpleItem" {
                bail!(
                    "only SimpleItem waypoints are supported (got {})",
                    it["type"]
                );
            }
            match it["command"].as_u64() {
                Some(NAV_RETURN_TO_LAUNCH) => {
                    return Ok(robot::gcs::return_to_launch(item_seq(items.len())?))
                }
                Some(NAV_WAYPOINT) | Some(DO_CHANGE_SPEED) | Some(DO_JUMP) => {}
                _ => bail!("{ONLY_THESE} (got {})", it["command"]),
            }
            let frame = it["frame"].as_u64().context("no frame")?;
            let p = it["params"].as_array().filter(|p| p.len() == 7);
            let coord = |i: usize| {
                p.and_then(|p| p[i].as_f64())
                    .filter(|v| v.is_finite())
                    .context("params must be 7 numbers, [4] and [5] the position")
            };
            if it["command"].as_u64() == Some(DO_JUMP) {
                let id = p
                    .and_then(|p| p[0].as_u64())
                    .context("a DO_JUMP's params [0] is the doJumpId of the item it jumps to")?;
                let Some(to) = jump_ids.iter().position(|&j| j == Some(id)) else {
                    bail!("a DO_JUMP's target doJumpId {id} is no item's of the plan");
                };
                let repeat = p
                    .and_then(|p| p[1].as_f64())
                    .context("a DO_JUMP's params [1] is its repeat count")?;
                return jump(items.len(), to as f64, repeat);
            }
            if it["command"].as_u64() == Some(DO_CHANGE_SPEED) {
                // No position: its type and speed (QGroundControl writes null for params it
                // leaves unset, as the position here).
                let param = |i: usize| {
                    p.and_then(|p| p[i].as_f64())
                        .filter(|v| v.is_finite())
                        .context("a DO_CHANGE_SPEED's params [0] and [1] are its type and speed")
                };
                return change_speed(items.len(), param(0)?, param(1)?);
            }
            waypoint(items.len(), frame_xy(frame, coord(4)?, coord(5)?)?)
        };
        items.push(item().with_context(|| format!("mission item {}", k + 1))?);
    }
    if !items.iter().any(drives) {
        bail!("the .plan file's mission has no waypoints");
    }
    check_jumps(&items)?;
    Ok(items)
}

/// A mission as a QGC WPL 110 file, one tab-separated line an item (seq, current, frame,
/// command, params 1 to 4, x, y, z, autocontinue), with positions in metres (local NED) or
/// degrees (global frames), as [`parse_mission`] reads them.
fn wpl_text(items: &[MISSION_ITEM_INT_DATA]) -> String {
    let mut out = String::from("QGC WPL 110\n");
    for it in items {
        // Divided, not multiplied by 1e-4: the quotient is the double nearest the decimal, so
        // it prints as typed.
        let xy = |v: i32| match it.frame {
            MavFrame::MAV_FRAME_LOCAL_NED => f64::from(v) / LOCAL_SCALE,
            MavFrame::MAV_FRAME_MISSION => 0.0,
            _ => f64::from(v) / GLOBAL_SCALE,
        };
        out += &format!(
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\n",
            it.seq,
            it.current,
            it.frame as u32,
            it.command as u32,
            it.param1,
            it.param2,
            it.param3,
            it.param4,
            xy(it.x),
            xy(it.y),
            it.z,
            it.autocontinue
        );
    }
    out
}

/// The robot's mission, downloaded: MISSION_REQUEST_LIST, then each item by MISSION_REQUEST_INT
/// (3 tries, 1 s each, for the count and for every item), then MISSION_ACK. A refusal is
/// status 5, silence 4.
async fn download(st: &mut Station) -> std::result::Result<Vec<MISSION_ITEM_INT_DATA>, Failure> {
    let mission = MavMissionType::MAV_MISSION_TYPE_MISSION;
    let ask = robot::gcs::mission_request_list();
    let count = st
        .ask(&ask, "say how many mission items it holds", |m| match m {
            MavMessage::MISSION_COUNT(c) if c.mission_type == mission => Some(Ok(c.count)),
            _ => None,
        })
        .await?;
    let mut items = Vec::with_capacity(usize::from(count));
    for seq in 0..count {
        let ask = robot::gcs::mission_request_int(seq);
        let what = format!("send mission item {seq} of {count}");
        let item = st
            .ask(&ask, &what, |m| match m {
                MavMessage::MISSION_ITEM_INT(i) if i.seq == seq && i.mission_type == mission => {
                    Some(Ok(i))
                }
                MavMessage::MISSION_ACK(a) => Some(fail(
                    5,
                    format!(
                        "the robot ended the download at item {seq}: {:?}",
                        a.mavtype
                    ),
                )),
                _ => None,
            })
            .await?;
        items.push(item);
    }
    st.send(&robot::gcs::mission_ack(
        MavMissionResult::MAV_MISSION_ACCEPTED,
    ))
    .await;
    Ok(items)
}

/// MISSION_CLEAR_ALL until the robot's MISSION_ACK (3 tries, 1 s each); a refusal is status 5.
async fn clear(st: &mut Station) -> std::result::Result<(), Failure> {
    let ask = robot::gcs::mission_clear_all();
    st.ask(&ask, "answer the clear", |m| match m {
        MavMessage::MISSION_ACK(a) => Some(match a.mavtype {
            MavMissionResult::MAV_MISSION_ACCEPTED => Ok(()),
            r => fail(5, format!("the robot refused to clear its mission: {r:?}")),
        }),
        _ => None,
    })
    .await
}

/// How often one item of an upload is sent on request before the upload is given up: a robot
/// asks again for an item it did not get, but one that asks on and on would hold the upload
/// forever.
const MAX_SENDS_PER_ITEM: u32 = 5;

async fn upload(
    st: &mut Station,
    items: &[MISSION_ITEM_INT_DATA],
) -> std::result::Result<(), Failure> {
    // Items sent at least once, over all attempts: an acceptance before the last one went out
    // would leave the robot with part of the mission.
    let mut ever_sent = vec![false; items.len()];
    for attempt in 0..3 {
        let mut sent = vec![0u32; items.len()];
        if attempt > 0 {
            errln!("no answer to the mission upload; trying again");
        }
        let count = items.len() as u16;
        st.send(&robot::gcs::mission_count(
            count,
            MavMissionType::MAV_MISSION_TYPE_MISSION,
        ))
        .await;
        let mut deadline = Instant::now() + Duration::from_secs(3);
        while let Some(m) = st.next(deadline).await? {
            st.shown_text(&m);
            let seq = match &m {
                MavMessage::MISSION_REQUEST_INT(r) => r.seq,
                MavMessage::MISSION_REQUEST(r) => r.seq,
                MavMessage::MISSION_ACK(a) => {
                    if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED {
                        let k = ever_sent.iter().filter(|&&s| s).count();
                        if k < items.len() {
                            return fail(
                                5,
                                format!(
                                    "the robot accepted the mission when {k} of its {} items \
                                     had been sent: it holds part of it at most",
                                    items.len()
                                ),
                            );
                        }
                        errln!("mission of {} waypoints uploaded", items.len());
                        return Ok(());
                    }
                    return fail(5, format!("the robot refused the mission: {:?}", a.mavtype));
                }
                _ => continue,
            };
            let Some(item) = items.get(seq as usize) else {
                return fail(
                    5,
                    format!("the robot asked for item {seq} of {}", items.len()),
                );
            };
            let times = &mut sent[seq as usize];
            if *times == MAX_SENDS_PER_ITEM {
                return fail(
                    4,
                    format!(
                        "the robot asked for item {seq} more than {MAX_SENDS_PER_ITEM} times \
                         (the items do not reach it)"
                    ),
                );
            }
            *times += 1;
            ever_sent[seq as usize] = true;
            st.send(&MavMessage::MISSION_ITEM_INT(item.clone())).await;
            deadline = Instant::now() + Duration::from_secs(3);
        }
    }
    fail(4, "the robot did not answer the mission upload (3 tries)")
}

async fn run(cli: Cli) -> std::result::Result<(), Failure> {
    if let Cmd::Param { name: Some(n), .. } = &cli.command {
        if n.is_empty() || n.len() > 16 || !n.is_ascii() {
            return fail(
                2,
                format!("parameter id {n:?} must be 1 to 16 ASCII characters"),
            );
        }
    }
    if let Cmd::Goto { x, y, .. } = cli.command {
        // Checked before connecting. The goal goes out as MAVLink's f32: 1e39 m is finite
        // here but not there.
        if !((x as f32).is_finite() && (y as f32).is_finite()) {
            return fail(
                2,
                format!(
                    "the goal ({}, {}) must be finite, within ±3.4e38 m (MAVLink's f32)",
                    Num(x),
                    Num(y)
                ),
            );
        }
    }
    // The mission file is read and checked before connecting, so that a bad one fails at once.
    let mission = match &cli.command {
        Cmd::Mission { file, .. } => {
            let text =
                robot::files::read_text(file, "mission file", robot::files::MAX_MISSION_BYTES)
                    .or_else(|e| fail(2, format!("{e:#}")))?;
            let items = parse_mission_file(file, &text)
                .or_else(|e| fail(2, format!("{}: {e:#}", file.display())))?;
            Some(items)
        }
        _ => None,
    };
    // And the file a download goes to, so that one that cannot be written is said before the
    // download rather than after it.
    let download_to = match &cli.command {
        Cmd::Download { file } if file.as_os_str() != "-" => Some(
            robot::files::OutputFile::open(file, "the mission")
                .or_else(|e| fail(2, format!("{e:#}")))?,
        ),
        _ => None,
    };
    let conn: Conn = cli.link.parse().or_else(|e: String| fail(2, e))?;
    // A tcpout link is the robot's own listening socket: a refusal or no answer within the
    // connect timeout is the robot not answering (4), like a missing heartbeat.
    let opened = tokio::time::timeout(
        robot::args::duration(cli.connect_timeout),
        Link::open(&conn),
    )
    .await;
    let link = match opened {
        Ok(Ok(link)) => link,
        Ok(Err(e)) if matches!(conn, Conn::TcpOut(_)) && robot_absent(&e) => {
            return fail(4, format!("the robot does not answer on {}: {e}", cli.link));
        }
        Ok(Err(e)) => return fail(2, format!("cannot open {}: {e}", cli.link)),
        Err(_) => {
            return fail(
                4,
                format!(
                    "the robot does not answer on {} within {} s",
                    cli.link, cli.connect_timeout
                ),
            )
        }
    };
    let mut enc = Encoder::new(GCS_SYSTEM, GCS_COMPONENT);
    let mut verifier = None;
    if let Some(p) = &cli.signing_key {
        let key = robot_key(p).or_else(|e| fail(2, format!("{e:#}")))?;
        enc = enc.with_signing(key.clone(), 0);
        verifier = Some(Verifier::new(key, signing_timestamp(unix_now())));
    }
    let mut st = Station {
        link,
        enc,
        dec: Decoder::new(),
        verifier,
        buf: vec![0u8; 65536],
        next_hb: Instant::now(),
        robot: None,
        mode: None,
        refused: 0,
        texts: robot::gcs::TextJoiner::default(),
    };
    st.connect(cli.connect_timeout, &cli.link).await?;
    // A goto, a mission or an rtl drives the robot: interrupted (Ctrl-C, or SIGTERM from a
    // `timeout` around it), the station switches it to HOLD before it exits, as an operator who
    // stops the command means the robot to stop. Every other command just ends.
    let drives = matches!(
        cli.command,
        Cmd::Goto { .. } | Cmd::Mission { .. } | Cmd::Rtl { .. }
    );
    let done = {
        let work = perform(&mut st, cli.command, mission, download_to);
        tokio::pin!(work);
        if drives {
            tokio::select! {
                r = &mut work => Ok(r),
                signal = stop_requested() => Err(signal),
            }
        } else {
            Ok(work.await)
        }
    };
    match done {
        Ok(r) => r,
        Err(signal) => hold_when_interrupted(&mut st, signal.exit_status()).await,
    }
}

/// After a Ctrl-C, a SIGTERM or a SIGHUP during a goto, a mission or an rtl: HOLD (with the usual
/// tries), then `status` (130, 143 or 129). A second signal ends at once.
async fn hold_when_interrupted(st: &mut Station, status: u8) -> std::result::Result<(), Failure> {
    errln!("interrupted: switching the robot to HOLD (Ctrl-C again to leave it as it is)");
    tokio::select! {
        r = st.set_mode(Mode::Hold) => match r {
            Ok(()) => fail(status, "interrupted: the robot holds"),
            Err(Failure(_, why)) => fail(
                status,
                format!("interrupted, and the robot was not switched to HOLD: {why}"),
            ),
        },
        again = stop_requested() => fail(
            again.exit_status(),
            "interrupted again: the robot was left as it is, not known to hold",
        ),
    }
}

/// The command itself, on a station that has heard the robot.
async fn perform(
    st: &mut Station,
    command: Cmd,
    mission: Option<Vec<MISSION_ITEM_INT_DATA>>,
    download_to: Option<robot::files::OutputFile>,
) -> std::result::Result<(), Failure> {
    match command {
        Cmd::Goto {
            x,
            y,
            no_wait,
            timeout,
        } => {
            st.set_mode(Mode::Guided).await?;
            st.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
                .await?;
            let target = robot::gcs::position_target(x, y);
            let mut accepted = false;
            for _ in 0..3 {
                st.send(&target).await;
                let deadline = Instant::now() + Duration::from_secs(1);
                while let Some(m) = st.next(deadline).await? {
                    if matches!(m, MavMessage::POSITION_TARGET_LOCAL_NED(_)) {
                        accepted = true;
                        break;
                    }
                    // The robot says why it ignores a target (not in GUIDED, ...).
                    if let Some(t) = st.shown_text(&m) {
                        if t.starts_with("target ignored") {
                            return fail(5, format!("the robot refused the goal: {t}"));
                        }
                    }
                }
                if accepted {
                    break;
                }
            }
            if !accepted {
                return fail(4, "the robot did not confirm the goal (3 tries)");
            }
            errln!("goal {x} {y} accepted");
            if no_wait {
                return Ok(());
            }
            follow(
                st,
                timeout,
                Some(((x, y), &target)),
                &[],
                Mode::Guided,
                |_, text| text.is_some_and(|t| t.starts_with("goal reached")),
            )
            .await?;
            outln!("reached {x} {y}");
            Ok(())
        }
        Cmd::Mission {
            no_wait, timeout, ..
        } => {
            let items = mission.unwrap_or_default();
            upload(st, &items).await?;
            st.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
                .await?;
            st.set_mode(Mode::Auto).await?;
            if no_wait {
                return Ok(());
            }
            let last = items.len() as u16 - 1;
            // Where the local waypoints are (east, north), for the progress line.
            let places: Vec<_> = items
                .iter()
                .map(|i| {
                    (i.frame == MavFrame::MAV_FRAME_LOCAL_NED).then(|| {
                        ned_to_enu(f64::from(i.x) / LOCAL_SCALE, f64::from(i.y) / LOCAL_SCALE)
                    })
                })
                .collect();
            follow(st, timeout, None, &places, Mode::Auto, |m, text| match m {
                MavMessage::MISSION_ITEM_REACHED(r) => {
                    errln!("reached waypoint {}", r.seq);
                    r.seq == last
                }
                // The robot's MISSION_CURRENT, once a second, says so too, and so does its
                // text: the last MISSION_ITEM_REACHED may be lost on the way (and the robot
                // then holds, which is no failure).
                MavMessage::MISSION_CURRENT(c) => {
                    c.mission_state == MissionState::MISSION_STATE_COMPLETE && c.total == last + 1
                }
                _ => text == Some("mission complete"),
            })
            .await?;
            outln!("mission complete");
            Ok(())
        }
        Cmd::Rtl { no_wait, timeout } => {
            let home = st.home().await?;
            st.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
                .await?;
            st.command(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0)
                .await?;
            errln!("returning to {:.2} {:.2}", home.0, home.1);
            if no_wait {
                return Ok(());
            }
            // Near home the command goes again, so that a lost "home reached" is said again.
            let again = robot::gcs::command(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0);
            follow(
                st,
                timeout,
                Some((home, &again)),
                &[],
                Mode::Rtl,
                |_, text| text == Some("home reached"),
            )
            .await?;
            outln!("home reached");
            Ok(())
        }
        Cmd::Download { .. } => {
            let items = download(st).await?;
            let text = wpl_text(&items);
            if let Some(out) = &download_to {
                out.replace(text.as_bytes()).or_else(|e| {
                    // Piped to a reader that went away: quietly, as for standard output.
                    let code = if robot::files::output_closed(&e) {
                        robot::console::CLOSED_OUTPUT_STATUS as u8
                    } else {
                        2
                    };
                    fail(code, format!("{e:#}"))
                })?;
                outln!(
                    "{} mission items written to {}",
                    items.len(),
                    out.path().display()
                );
            } else {
                outln!("{}", text.trim_end());
            }
            if items.is_empty() {
                errln!("the robot holds no mission");
            }
            Ok(())
        }
        Cmd::Clear => {
            clear(st).await?;
            outln!("mission cleared");
            Ok(())
        }
        Cmd::Stop => {
            st.set_mode(Mode::Hold).await?;
            outln!("holding");
            Ok(())
        }
        Cmd::Disarm => {
            st.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0)
                .await?;
            outln!("disarmed");
            Ok(())
        }
        Cmd::Pause => {
            st.command(MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, 0.0, 0.0)
                .await?;
            outln!("paused");
            Ok(())
        }
        Cmd::Continue => {
            st.command(MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, 1.0, 0.0)
                .await?;
            outln!("continuing");
            Ok(())
        }
        Cmd::Speed { speed, lift } => {
            // Ground speed (type 1); −2 is MAVLink's "back to the vehicle's default".
            let v = if lift { -2.0 } else { speed.unwrap_or(-2.0) };
            st.command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, 1.0, v).await?;
            if v > 0.0 {
                outln!("speed limit {v} m/s");
            } else {
                outln!("speed limit lifted");
            }
            Ok(())
        }
        Cmd::Rate {
            message: (id, name),
            hz,
            off,
            default,
        } => {
            let us = match (hz, off, default) {
                (Some(hz), _, _) => Some((1e6 / hz) as f32),
                (None, true, _) => Some(-1.0),
                (None, _, true) => Some(0.0),
                _ => None,
            };
            if let Some(us) = us {
                st.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, f32::from(id), us)
                    .await?;
            }
            let shown = match st.interval(id).await? {
                -1 => "off".to_string(),
                0 => "not sent".to_string(),
                us => format!("{} Hz", Num(1e6 / f64::from(us))),
            };
            outln!("{name} {shown}");
            Ok(())
        }
        Cmd::Param { name: None, .. } => {
            for (id, value) in param_list(st).await? {
                outln!("{id:<16} {value}");
            }
            Ok(())
        }
        Cmd::Param {
            name: Some(name),
            value,
        } => {
            let (id, v) = param_one(st, &name, value).await?;
            outln!("{id:<16} {v}");
            Ok(())
        }
        Cmd::Watch { json } => {
            // A robot that falls silent is said once on stderr, and again when it is heard.
            let mut last_heard = Instant::now();
            let mut silent = false;
            loop {
                match st.next(Instant::now() + Duration::from_secs(1)).await? {
                    Some(m) => {
                        if silent {
                            errln!("the robot is heard again");
                            silent = false;
                        }
                        last_heard = Instant::now();
                        let text = st.text_of(&m);
                        print_telemetry(&m, text, json);
                    }
                    None if !silent && last_heard.elapsed() >= SILENCE => {
                        silent = true;
                        errln!(
                            "no word from the robot for {} s",
                            last_heard.elapsed().as_secs()
                        );
                    }
                    None => {}
                }
            }
        }
    }
}

/// Every parameter, by index: the list asked for, then the missing ones one by one (3 tries).
async fn param_list(st: &mut Station) -> std::result::Result<Vec<(String, f32)>, Failure> {
    let mut got: Vec<Option<(String, f32)>> = Vec::new();
    for attempt in 0..3 {
        let missing: Vec<usize> = (0..got.len()).filter(|&i| got[i].is_none()).collect();
        if attempt == 0 || got.is_empty() {
            st.send(&robot::gcs::param_request_list()).await;
        } else {
            for i in missing {
                st.send(&robot::gcs::param_request_read(i as i16, "")).await;
            }
        }
        // Until a second passes with no new value.
        let mut deadline = Instant::now() + Duration::from_secs(1);
        while let Some(m) = st.next(deadline).await? {
            st.shown_text(&m);
            if let MavMessage::PARAM_VALUE(p) = m {
                let n = p.param_count as usize;
                if got.len() != n {
                    got.resize(n, None);
                }
                if let Some(slot) = got.get_mut(p.param_index as usize) {
                    if slot.is_none() {
                        // Only a new value extends the wait: one the robot sends again and
                        // again (a broadcast on change, another station's reads) would hold
                        // the list for ever.
                        deadline = Instant::now() + Duration::from_secs(1);
                    }
                    *slot = Some((p.param_id.to_str().unwrap_or("").to_string(), p.param_value));
                }
            }
            if !got.is_empty() && got.iter().all(Option::is_some) {
                return Ok(got.into_iter().flatten().collect());
            }
        }
    }
    match got.iter().filter(|g| g.is_none()).count() {
        n if got.is_empty() || n == got.len() => fail(4, "the robot sent no parameters (3 tries)"),
        n => fail(
            4,
            format!("{n} of {} parameters did not come (3 tries)", got.len()),
        ),
    }
}

/// One parameter read (`value` None) or set, as the robot then holds it; a set the robot
/// refuses fails with its reason (status 5).
async fn param_one(
    st: &mut Station,
    name: &str,
    value: Option<f32>,
) -> std::result::Result<(String, f32), Failure> {
    let request = match value {
        None => robot::gcs::param_request_read(-1, name),
        Some(v) => robot::gcs::param_set(name, v),
    };
    let mut reason = None;
    for _ in 0..3 {
        st.send(&request).await;
        let deadline = Instant::now() + Duration::from_secs(1);
        while let Some(m) = st.next(deadline).await? {
            if let Some(t) = st.shown_text(&m) {
                if t.starts_with(name) {
                    reason = Some(t);
                }
            }
            let MavMessage::PARAM_VALUE(p) = m else {
                continue;
            };
            if p.param_id.to_str().unwrap_or("") != name {
                continue;
            }
            return match value {
                Some(v) if p.param_value.to_bits() != v.to_bits() && p.param_value != v => {
                    // The refusal's STATUSTEXT goes out just before the answer.
                    let why = reason.unwrap_or_else(|| "no reason given".into());
                    fail(
                        5,
                        format!("the robot kept {name} = {}: {why}", p.param_value),
                    )
                }
                _ => Ok((name.to_string(), p.param_value)),
            };
        }
    }
    fail(
        4,
        format!(
            "the robot did not answer for parameter {name} (3 tries; an unknown id gets no answer)"
        ),
    )
}

fn robot_key(p: &std::path::Path) -> Result<robot::codec::SigningKey> {
    let text = robot::files::read_text(p, "signing key file", robot::files::MAX_CONFIG_BYTES)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        if std::fs::metadata(p).is_ok_and(|m| m.permissions().mode() & 0o077 != 0) {
            errln!(
                "warning: signing key file {} is readable by others (chmod 600 it)",
                p.display()
            );
        }
    }
    robot::codec::SigningKey::from_text(&text)
        .with_context(|| format!("signing key file {} is empty", p.display()))
}

/// A telemetry field's value, printed as JSON (a NaN or an infinity as null) or plain.
enum Field {
    Num(f64),
    /// Degrees of latitude or longitude, shown to 1e-7 (about a centimetre).
    Deg(f64),
    Int(i64),
    Bool(bool),
    Str(String),
}

impl Field {
    fn json(&self) -> serde_json::Value {
        match self {
            Field::Num(v) | Field::Deg(v) => serde_json::json!(v),
            Field::Int(v) => serde_json::json!(v),
            Field::Bool(v) => serde_json::json!(v),
            Field::Str(v) => serde_json::json!(v),
        }
    }
    fn plain(&self) -> String {
        match self {
            // Millimetres and milliradians: what an operator reads.
            Field::Num(v) => format!("{v:.3}"),
            Field::Deg(v) => format!("{v:.7}"),
            Field::Int(v) => v.to_string(),
            Field::Bool(v) => v.to_string(),
            Field::Str(v) => v.clone(),
        }
    }
}

/// The fields `watch` shows of a message from the robot, in the order it prints them; `None`
/// for a STATUSTEXT that is one chunk of a text still incomplete.
fn telemetry(m: &MavMessage, text: Option<String>) -> Option<Vec<(&'static str, Field)>> {
    use Field::*;
    Some(match m {
        MavMessage::HEARTBEAT(h) => vec![
            (
                "mode",
                Str(Mode::from_custom(h.custom_mode)
                    .map_or("?", |m| m.name())
                    .into()),
            ),
            (
                "armed",
                Bool(
                    h.base_mode
                        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                ),
            ),
        ],
        MavMessage::LOCAL_POSITION_NED(p) => {
            let (x, y) = ned_to_enu(p.x as f64, p.y as f64);
            let (vx, vy) = ned_to_enu(p.vx as f64, p.vy as f64);
            vec![
                ("x", Num(x)),
                ("y", Num(y)),
                ("vx", Num(vx)),
                ("vy", Num(vy)),
            ]
        }
        MavMessage::ATTITUDE(a) => vec![("theta", Num(yaw_to_theta(a.yaw as f64)))],
        MavMessage::GLOBAL_POSITION_INT(g) => vec![
            ("lat", Deg(f64::from(g.lat) / GLOBAL_SCALE)),
            ("lon", Deg(f64::from(g.lon) / GLOBAL_SCALE)),
        ],
        MavMessage::NAV_CONTROLLER_OUTPUT(n) => vec![
            ("wp_dist", Int(n.wp_dist.into())),
            ("nav_bearing", Int(n.nav_bearing.into())),
            ("target_bearing", Int(n.target_bearing.into())),
        ],
        MavMessage::VFR_HUD(h) => vec![
            ("speed", Num(h.groundspeed.into())),
            ("heading", Int(h.heading.into())),
            ("throttle", Int(h.throttle.into())),
        ],
        MavMessage::STATUSTEXT(_) => vec![("text", Str(text?))],
        MavMessage::MISSION_CURRENT(c) => vec![
            ("seq", Int(c.seq.into())),
            ("total", Int(c.total.into())),
            (
                "state",
                Str(format!("{:?}", c.mission_state)
                    .trim_start_matches("MISSION_STATE_")
                    .to_lowercase()),
            ),
        ],
        MavMessage::MISSION_ITEM_REACHED(r) => vec![("seq", Int(r.seq.into()))],
        MavMessage::SYS_STATUS(s) => vec![
            ("errors_comm", Int(s.errors_comm.into())),
            ("board_failsafes", Int(s.errors_count1.into())),
            ("ground_failsafes", Int(s.errors_count2.into())),
            ("unknown_sonar_ids", Int(s.errors_count3.into())),
            ("odometry_refused", Int(s.errors_count4.into())),
        ],
        _ => vec![],
    })
}

/// Prints one message from the robot: a JSON object with its `type` (`json`), or a line of
/// the type and `name=value` pairs, a text as the robot wrote it; a STATUSTEXT once its text is
/// whole (`text`), not chunk by chunk.
fn print_telemetry(m: &MavMessage, text: Option<String>, json: bool) {
    let Some(fields) = telemetry(m, text) else {
        return;
    };
    let kind = m.message_name();
    if json {
        let mut o = serde_json::Map::new();
        o.insert("type".into(), kind.into());
        for (k, v) in &fields {
            o.insert((*k).into(), v.json());
        }
        outln!("{}", serde_json::Value::Object(o));
    } else if let (MavMessage::STATUSTEXT(_), [(_, t)]) = (m, fields.as_slice()) {
        outln!("{kind} {}", t.plain());
    } else {
        let mut line = kind.to_string();
        for (k, v) in &fields {
            line += &format!(" {k}={}", v.plain());
        }
        outln!("{line}");
    }
}

use mavlink::Message;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            errln!("error: cannot start the async runtime: {e}");
            return ExitCode::from(2);
        }
    };
    match rt.block_on(run(cli)) {
        Ok(()) => ExitCode::SUCCESS,
        // Ended by a signal: what happened, not an error.
        Err(Failure(code, msg)) if StopSignal::ALL.iter().any(|s| s.exit_status() == code) => {
            errln!("{msg}");
            ExitCode::from(code)
        }
        // A file piped to a reader that went away: nothing to say to anyone.
        Err(Failure(code, _)) if i32::from(code) == robot::console::CLOSED_OUTPUT_STATUS => {
            ExitCode::from(code)
        }
        Err(Failure(code, msg)) => {
            errln!("error: {msg}");
            ExitCode::from(code)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plan as QGroundControl saves it: two waypoints of a rover mission, an empty geofence.
    const PLAN: &str = r#"{
    "fileType": "Plan",
    "geoFence": { "circles": [], "polygons": [], "version": 2 },
    "groundStation": "QGroundControl",
    "mission": {
        "cruiseSpeed": 1,
        "firmwareType": 3,
        "globalPlanAltitudeMode": 1,
        "hoverSpeed": 5,
        "items": [
            { "AMSLAltAboveTerrain": null, "Altitude": 0, "AltitudeMode": 1, "autoContinue": true,
              "command": 16, "doJumpId": 1, "frame": 3,
              "params": [0, 0, 0, null, 47.3977419, 8.5455939, 0], "type": "SimpleItem" },
            { "autoContinue": true, "command": 16, "doJumpId": 2, "frame": 3,
              "params": [0, 0, 0, null, 47.3978, 8.5457, 0], "type": "SimpleItem" }
        ],
        "plannedHomePosition": [47.3977, 8.5456, 0],
        "vehicleType": 10,
        "version": 2
    },
    "rallyPoints": { "points": [], "version": 2 },
    "version": 1
}"#;

    #[test]
    fn a_downloaded_mission_written_as_wpl_reads_back_as_the_same_items() {
        let wpl = "QGC WPL 110\n0\t1\t1\t16\t0\t0\t0\t0\t1.5\t-2.5\t0\t1\n\
                   1\t0\t2\t178\t1\t0.12\t-1\t0\t0\t0\t0\t1\n\
                   2\t0\t3\t16\t0\t0\t0\t0\t47.3977419\t8.5455939\t0\t1\n\
                   3\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1\n";
        let items = parse_mission(wpl).expect("the file parses");
        let again = parse_mission(&wpl_text(&items)).expect("the written file parses");
        assert_eq!(again, items);
        // Metres to the 1e-4 of MISSION_ITEM_INT, degrees to the 1e-7, as typed.
        let text = wpl_text(&items);
        assert!(text.contains("\t1.5\t-2.5\t"), "{text}");
        assert!(text.contains("\t47.3977419\t8.5455939\t"), "{text}");
        assert!(text.contains("\t178\t1\t0.12\t"), "{text}");
        assert_eq!(wpl_text(&[]), "QGC WPL 110\n");
        // The integer global frames a download gives back as another station uploaded them
        // (5 and 6) read as 0 and 3 do.
        for frame in ["5", "6"] {
            let line = format!(
                "QGC WPL 110\n0\t1\t{frame}\t16\t0\t0\t0\t0\t47.3977419\t8.5455939\t0\t1\n"
            );
            let items = parse_mission(&line).expect("the file parses");
            assert_eq!(items[0].frame, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT);
            assert_eq!((items[0].x, items[0].y), (473_977_419, 85_455_939));
        }
        let e = format!(
            "{:#}",
            parse_mission("QGC WPL 110\n0\t1\t4\t16\t0\t0\t0\t0\t1\t2\t0\t1\n").unwrap_err()
        );
        assert!(
            e.contains("frame 4 is not supported (1 local NED; 0, 3, 5 or 6 global)"),
            "{e}"
        );
    }

    /// [`PLAN`] with `item` (JSON) after its two waypoints.
    fn plan_ending_with(item: &str) -> String {
        PLAN.replacen("\n        ],", &format!(",\n{item}\n        ],"), 1)
    }

    #[test]
    fn a_qgroundcontrol_plan_gives_its_waypoints() {
        let items = parse_mission(PLAN).expect("the plan parses");
        assert_eq!(items.len(), 2);
        assert_eq!(items[0].frame, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT);
        assert_eq!((items[0].x, items[0].y), (473_977_419, 85_455_939));
        assert_eq!((items[1].seq, items[1].current), (1, 0));
        assert_eq!(items[0].current, 1);
    }

    #[test]
    fn a_return_to_launch_item_ends_a_plan_or_a_wpl_file_as_it_does_in_a_ground_station() {
        // The item QGroundControl writes for "return at the end": frame 2, no position.
        let rtl = r#"{ "autoContinue": true, "command": 20, "doJumpId": 3, "frame": 2,
              "params": [0, 0, 0, 0, 0, 0, 0], "type": "SimpleItem" }"#;
        let plan = plan_ending_with(rtl);
        let items = parse_mission(&plan).expect("the plan parses");
        assert_eq!(items.len(), 3);
        assert_eq!(
            (items[2].seq, items[2].command, items[2].frame),
            (
                2,
                MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
                MavFrame::MAV_FRAME_MISSION
            )
        );
        let wpl = "QGC WPL 110\n0\t1\t1\t16\t0\t0\t0\t0\t1.5\t2.5\t0\t1\n\
                   1\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1\n";
        let items = parse_mission(wpl).expect("the file parses");
        assert_eq!(
            items.iter().map(|i| i.command).collect::<Vec<_>>(),
            [
                MavCmd::MAV_CMD_NAV_WAYPOINT,
                MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH
            ]
        );
        let loiter = wpl.replace("\t20\t", "\t17\t");
        let e = format!("{:#}", parse_mission(&loiter).unwrap_err());
        assert!(
            e.contains("line 3") && e.contains("NAV_RETURN_TO_LAUNCH (20)") && e.contains("got 17"),
            "{e}"
        );
    }

    #[test]
    fn a_change_of_speed_item_in_a_plan_or_a_wpl_file_goes_to_the_robot_as_it_is() {
        // The item QGroundControl writes for a mission's speed: frame 2, type 1 (ground
        // speed), the speed, throttle −1 and the unset params as null.
        let speed = r#"{ "autoContinue": true, "command": 178, "doJumpId": 1, "frame": 2,
              "params": [1, 0.25, -1, 0, null, null, null], "type": "SimpleItem" }"#;
        let plan = PLAN.replacen("\"items\": [", &format!("\"items\": [\n{speed},"), 1);
        let items = parse_mission(&plan).expect("the plan parses");
        assert_eq!(items.len(), 3);
        let first = &items[0];
        assert_eq!(
            (
                first.seq,
                first.command,
                first.frame,
                first.param1,
                first.param2
            ),
            (
                0,
                MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                MavFrame::MAV_FRAME_MISSION,
                1.0,
                0.25
            )
        );
        assert_eq!(items[1].command, MavCmd::MAV_CMD_NAV_WAYPOINT);
        let wpl = "QGC WPL 110\n0\t1\t1\t16\t0\t0\t0\t0\t1.5\t2.5\t0\t1\n\
                   1\t0\t2\t178\t0\t-2\t-1\t0\t0\t0\t0\t1\n";
        let items = parse_mission(wpl).expect("the file parses");
        assert_eq!(
            (items[1].command, items[1].param1, items[1].param2),
            (MavCmd::MAV_CMD_DO_CHANGE_SPEED, 1.0, -2.0)
        );
        for (bad, why) in [
            (
                "\t178\t0\t0\t",
                "speed (param 2) must be positive, -1 or -2 (got 0)",
            ),
            ("\t178\t0\t-3\t", "got -3"),
            ("\t178\t2\t0.5\t", "type (param 1) must be 0 or 1"),
        ] {
            let e = format!(
                "{:#}",
                parse_mission(&wpl.replace("\t178\t0\t-2\t", bad)).unwrap_err()
            );
            assert!(e.contains("line 3") && e.contains(why), "{bad:?}: {e}");
        }
        // Speeds alone drive nowhere.
        let only = "QGC WPL 110\n0\t1\t2\t178\t1\t0.3\t-1\t0\t0\t0\t0\t1\n";
        assert!(format!("{:#}", parse_mission(only).unwrap_err()).contains("no waypoints"));
    }

    #[test]
    fn a_jump_in_a_plan_names_its_target_by_do_jump_id_and_in_a_wpl_file_by_seq() {
        // QGroundControl's "jump to item 1, 3 times" after the plan's two waypoints.
        let jump = r#"{ "autoContinue": true, "command": 177, "doJumpId": 3, "frame": 2,
              "params": [1, 3, 0, 0, 0, 0, 0], "type": "SimpleItem" }"#;
        let plan = plan_ending_with(jump);
        let items = parse_mission(&plan).expect("the plan parses");
        assert_eq!(items.len(), 3);
        let j = &items[2];
        assert_eq!(
            (j.seq, j.command, j.frame, j.param1, j.param2),
            (
                2,
                MavCmd::MAV_CMD_DO_JUMP,
                MavFrame::MAV_FRAME_MISSION,
                0.0,
                3.0
            )
        );
        let e = format!(
            "{:#}",
            parse_mission(&plan.replacen("[1, 3, 0", "[7, 3, 0", 1)).unwrap_err()
        );
        assert!(
            e.contains("mission item 3") && e.contains("doJumpId 7"),
            "{e}"
        );
        // In a WPL file the target is the item's number: 0 here, for ever.
        let wpl = "QGC WPL 110\n0\t1\t1\t16\t0\t0\t0\t0\t1.5\t2.5\t0\t1\n\
                   1\t0\t1\t16\t0\t0\t0\t0\t2.5\t2.5\t0\t1\n\
                   2\t0\t2\t177\t0\t-1\t0\t0\t0\t0\t0\t1\n";
        let items = parse_mission(wpl).expect("the file parses");
        assert_eq!(
            (items[2].command, items[2].param1, items[2].param2),
            (MavCmd::MAV_CMD_DO_JUMP, 0.0, -1.0)
        );
        assert_eq!(
            parse_mission(&wpl_text(&items)).expect("written back"),
            items
        );
        for (bad, why) in [
            ("\t177\t2\t-1\t", "item 2 jumps to item 2"),
            (
                "\t177\t3\t-1\t",
                "item 2 jumps to item 3, which is not another item of the 3",
            ),
            (
                "\t177\t0.5\t-1\t",
                "target (param 1) must be an item's number",
            ),
            (
                "\t177\t0\t-2\t",
                "repeat (param 2) must be -1 (for ever) or 0 to 32767",
            ),
            ("\t177\t0\t2.5\t", "got 2.5"),
        ] {
            let e = format!(
                "{:#}",
                parse_mission(&wpl.replace("\t177\t0\t-1\t", bad)).unwrap_err()
            );
            assert!(e.contains(why), "{bad:?}: {e}");
        }
        // Jumps drive nowhere.
        let only = "QGC WPL 110\n0\t1\t2\t178\t1\t0.3\t-1\t0\t0\t0\t0\t1\n\
                    1\t0\t2\t177\t0\t1\t0\t0\t0\t0\t0\t1\n";
        assert!(format!("{:#}", parse_mission(only).unwrap_err()).contains("no waypoints"));
    }

    #[test]
    fn a_mission_holds_at_most_65535_waypoints() {
        // 65536 of them made MISSION_COUNT 0 (u16), which clears the robot's mission.
        let most: String = "1 2\n".repeat(65535);
        assert_eq!(parse_mission(&most).expect("65535 parse").len(), 65535);
        let e = match parse_mission(&format!("{most}3 4\n")) {
            Ok(items) => panic!("{} waypoints parsed", items.len()),
            Err(e) => format!("{e:#}"),
        };
        assert!(
            e.contains("line 65536: a mission holds at most 65535 waypoints"),
            "{e}"
        );
    }

    #[test]
    fn plan_errors_name_the_item() {
        let survey = PLAN.replacen("\"SimpleItem\"", "\"ComplexItem\"", 1);
        let e = format!("{:#}", parse_mission(&survey).unwrap_err());
        assert!(
            e.contains("mission item 1") && e.contains("SimpleItem"),
            "{e}"
        );
        let loiter = PLAN.replacen("\"command\": 16", "\"command\": 17", 1);
        let e = format!("{:#}", parse_mission(&loiter).unwrap_err());
        assert!(
            e.contains("mission item 1") && e.contains("NAV_WAYPOINT"),
            "{e}"
        );
        let far = PLAN.replacen("47.3978", "147.3978", 1);
        let e = format!("{:#}", parse_mission(&far).unwrap_err());
        assert!(
            e.contains("mission item 2: latitude 147.3978 must be within ±90"),
            "{e}"
        );
        let e = format!(
            "{:#}",
            parse_mission("{ \"fileType\": \"Plan\" ").unwrap_err()
        );
        assert!(e.contains("not a JSON .plan file"), "{e}");
        let e = format!(
            "{:#}",
            parse_mission("{\"fileType\": \"Other\"}").unwrap_err()
        );
        assert!(e.contains("fileType"), "{e}");
        let empty = r#"{"fileType": "Plan", "mission": {"items": []}}"#;
        assert!(format!("{:#}", parse_mission(empty).unwrap_err()).contains("no waypoints"));
    }
}
