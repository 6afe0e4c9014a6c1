//! The vehicle core: the robot's MAVLink behaviour as a sans-I/O state machine.
//!
//! Messages from the board and the ground come in through `handle_board` and `handle_ground`,
//! the passing of time through `handle_timeout`, all with `now` (seconds on a monotonic clock)
//! passed in; the messages to send come out of `poll_transmit`, and `poll_timeout` says when the
//! core next wants `handle_timeout`. Nothing here reads a clock or touches a port, so tests drive
//! it by plain calls in virtual time.
//!
//! A control step runs when a WHEEL_DISTANCE arrives (the board sends it last in each of its
//! cycles), at most at the control rate by the board's clock: dead reckoning, then the navigator
//! with the sonar readings that came since the last step (each is integrated once), then
//! SET_ACTUATOR_CONTROL_TARGET. When the board's readings or its
//! heartbeat stop, `handle_timeout` commands zero speed at the control rate until they return.

// MAVProxy and pymavlink still send SET_MODE, MISSION_ITEM and MISSION_REQUEST, and ask with the
// older commands: the robot answers them, deprecated or not.
#![allow(deprecated)]

use crate::frames::{
    enu_to_ned, ned_to_enu, theta_to_yaw, wrap, GeoOrigin, GLOBAL_SCALE, LOCAL_SCALE,
};
use crate::gcs::{jump_repeat_taken, jump_target_taken, speed_taken, speed_type_taken};
use crate::mavparams::{self, PARAMS};
use crate::params::{GroundLossAction, RuntimeParams};
use crate::streams::{self, Interval, Stream, Streams};
use mavlink::dialects::common::*;
use mavlink::Message;
use models::config::Config;
use models::geom::Pose;
use models::navigator::{NavInputs, NavOutputs, NavState, Navigator};
use models::odometry::Odometry;
use std::collections::VecDeque;

/// The robot's system id (board and robot share it).
pub const SYSTEM_ID: u8 = 1;
/// The robot's component id.
pub const ROBOT_COMPONENT: u8 = 1;
/// The board's component id.
pub const BOARD_COMPONENT: u8 = 158;
const COMMAND_LONG_ID: u32 = 76;
/// Wheel travel allowed between two WHEEL_DISTANCE readings on top of what the top speed
/// explains, m: readings that arrive together, and the encoders' own steps.
pub const WHEEL_TRAVEL_SLACK: f64 = 0.05;

/// Driving modes, with ArduPilot Rover's custom_mode numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Wheels from MANUAL_CONTROL.
    Manual,
    /// Wheels stopped.
    Hold,
    /// The uploaded mission.
    Auto,
    /// The goal from SET_POSITION_TARGET_LOCAL_NED.
    Guided,
    /// Back to the start (the home position), then stopped there.
    Rtl,
}

impl Mode {
    /// ArduPilot Rover's number for the mode.
    pub fn custom_mode(self) -> u32 {
        match self {
            Mode::Manual => 0,
            Mode::Hold => 4,
            Mode::Auto => 10,
            Mode::Rtl => 11,
            Mode::Guided => 15,
        }
    }
    /// The mode of an ArduPilot Rover number.
    pub fn from_custom(n: u32) -> Option<Mode> {
        match n {
            0 => Some(Mode::Manual),
            4 => Some(Mode::Hold),
            10 => Some(Mode::Auto),
            11 => Some(Mode::Rtl),
            15 => Some(Mode::Guided),
            _ => None,
        }
    }
    /// The mode's name, as ground stations show it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Manual => "MANUAL",
            Mode::Hold => "HOLD",
            Mode::Auto => "AUTO",
            Mode::Guided => "GUIDED",
            Mode::Rtl => "RTL",
        }
    }
}

/// An item of the uploaded mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MissionItem {
    /// NAV_WAYPOINT: drive to (x, y), world frame.
    Waypoint(f64, f64),
    /// NAV_RETURN_TO_LAUNCH: drive home, where home is when the robot gets to the item.
    Home,
    /// DO_CHANGE_SPEED: the speed as the command takes it (m/s; −1 no change, −2 the cap
    /// lifted), set when the mission gets to the item, which then goes on to the next.
    Speed(f32),
    /// DO_JUMP: on to item `.0` (another item's seq), `.1` times (−1: for ever), then on to the
    /// next item: a route driven again and again.
    Jump(u16, i32),
}

/// The most items without a position (changes of speed, jumps) a mission passes at one control
/// step: jumps that loop among such items alone would hold the step for ever, so past this the
/// mission stops.
pub const MAX_ITEMS_PASSED: usize = 256;

/// Which link a message goes out on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    /// The motor-and-sonar board (serial).
    Board,
    /// The ground station.
    Ground,
}

/// What a message to send holds.
// Messages are the common case and are sent at once; boxing them would cost an allocation each.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Body {
    /// A common-dialect message.
    Msg(MavMessage),
    /// A payload already serialised (a COMMAND_ACK for a command id outside the dialect).
    Raw {
        /// Message id.
        msg_id: u32,
        /// Payload bytes.
        payload: Vec<u8>,
    },
}

/// A message to send.
#[derive(Debug, Clone, PartialEq)]
pub struct Transmit {
    /// The link.
    pub dest: Dest,
    /// The message.
    pub body: Body,
}

/// Counters for SYS_STATUS, logs and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Control steps run.
    pub steps: u64,
    /// Board messages taken.
    pub board_messages: u64,
    /// Ground messages taken.
    pub ground_messages: u64,
    /// Times the board failsafe stopped the wheels.
    pub board_failsafes: u64,
    /// Times the ground failsafe acted.
    pub ground_failsafes: u64,
    /// Link errors reported by the driver (bad frames, refused signatures).
    pub link_errors: u64,
    /// DISTANCE_SENSOR readings with an id outside the sonar layout.
    pub unknown_sonar_ids: u64,
    /// WHEEL_DISTANCE readings refused by dead reckoning: not finite, or more travel since the
    /// last one than the wheels can make (a glitch, a board that restarted its counters).
    pub odometry_refused: u64,
}

#[derive(Debug, Clone)]
struct Upload {
    from: (u8, u8),
    count: u16,
    items: Vec<MissionItem>,
    /// Each item's position as sent, when in a global frame (see [`AsSent`]).
    as_sent: Vec<Option<AsSent>>,
    deadline: f64,
    tries_left: u32,
}

/// A waypoint in a global frame as the station sent it: its frame, latitude and longitude,
/// and altitude (m). The robot drives to it in its own frame, and gives it back as it came when
/// a station downloads the mission: a station that placed it on its map by latitude and
/// longitude reads it back there, not as metres of a local frame it may not show.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AsSent {
    frame: MavFrame,
    at: SentAt,
    z: f32,
}

/// Latitude and longitude in the form they came in, given back exactly in that form.
#[derive(Debug, Clone, Copy, PartialEq)]
enum SentAt {
    /// MISSION_ITEM_INT: 1e-7 degrees.
    E7(i32, i32),
    /// MISSION_ITEM: degrees.
    Degrees(f32, f32),
}

impl SentAt {
    /// In 1e-7 degrees, for MISSION_ITEM_INT.
    fn e7(self) -> (i32, i32) {
        let e7 = |deg: f32| (f64::from(deg) * GLOBAL_SCALE).round() as i32;
        match self {
            SentAt::E7(lat, lon) => (lat, lon),
            SentAt::Degrees(lat, lon) => (e7(lat), e7(lon)),
        }
    }

    /// In degrees, for MISSION_ITEM.
    fn degrees(self) -> (f32, f32) {
        let deg = |e7: i32| (f64::from(e7) / GLOBAL_SCALE) as f32;
        match self {
            SentAt::E7(lat, lon) => (deg(lat), deg(lon)),
            SentAt::Degrees(lat, lon) => (lat, lon),
        }
    }
}

/// The vehicle core.
#[derive(Debug)]
pub struct Vehicle {
    cfg: Config,
    rt: RuntimeParams,
    origin: GeoOrigin,
    /// Where RTL drives to and HOME_POSITION says: the start, until DO_SET_HOME moves it.
    home: Pose,
    nav: Navigator,
    odo: Odometry,
    ranges: Vec<f64>,
    range_time: Vec<f64>,
    /// When each sonar last gave a valid reading (an echo or no echo): a sonar silent or
    /// invalid for the board timeout leaves a sector unseen, and the wheels stop.
    range_valid_time: Vec<f64>,
    /// Sonars with a reading that no control step has integrated yet (bit = id).
    fresh: u64,
    /// The board's clock (WHEEL_DISTANCE.time_usec, s) at the last control step.
    last_step_board: Option<f64>,
    last_wheel: Option<f64>,
    /// When the last WHEEL_DISTANCE that dead reckoning took arrived: refused ones do not count
    /// as fresh readings, so a board whose wheel readings are all refused stops the wheels.
    last_wheel_taken: Option<f64>,
    /// A refused WHEEL_DISTANCE's totals, taken as the reference if the next reading follows
    /// on from them (the board restarted its counters).
    odo_candidate: Option<(f64, f64)>,
    /// The id of the last STATUSTEXT sent in chunks.
    text_id: u16,
    /// Where the mission stands when not in AUTO: not started, paused or complete.
    mission_phase: MissionState,
    last_sonar: Option<f64>,
    last_board_hb: Option<f64>,
    board_ok: bool,
    mode: Mode,
    armed: bool,
    guided_goal: Option<(f64, f64)>,
    mission: Vec<MissionItem>,
    /// The global waypoints of the mission as sent (`None` for the other items).
    mission_as_sent: Vec<Option<AsSent>>,
    /// How often each DO_JUMP of the mission has jumped (0 for the other items).
    jumps_done: Vec<u32>,
    mission_seq: usize,
    /// The item after which the mission ends, as MISSION_START's param 2 gave it (`None`: at
    /// the end of the list).
    mission_last: Option<usize>,
    upload: Option<Upload>,
    /// The uploader and last item's seq of the upload completed last, until another mission
    /// transaction starts: a station that lost the MISSION_ACK sends that item again, and hears
    /// the ACK again.
    uploaded: Option<((u8, u8), u16)>,
    announced: bool,
    last_ground_hb: Option<f64>,
    ground_clock_start: f64,
    ground_lost: bool,
    resume_mode: Option<Mode>,
    /// The mode a DO_PAUSE_CONTINUE paused, to go on in when it says continue; forgotten at any
    /// other change of mode.
    paused: Option<Mode>,
    manual: Option<(f64, f64, f64)>,
    last_step: Option<f64>,
    last_cmd: Option<f64>,
    last_nav: Option<NavOutputs>,
    /// The goal of the last navigator step.
    last_goal: Option<(f64, f64)>,
    velocity: (f64, f64, f64),
    prev_pose: Option<(f64, Pose)>,
    next_heartbeat: f64,
    /// The telemetry streams: their intervals and when each is next due.
    streams: Streams,
    /// The last wheel command's mean, in percent of the top speed (VFR_HUD's throttle).
    throttle: u16,
    outbox: VecDeque<Transmit>,
    stats: Stats,
}

/// STATUSTEXT messages that carry `s`: one when it fits the 50 bytes, else chunks of 50 under
/// the non-zero `id`, numbered by `chunk_seq`, the last one ended by a NUL (MAVLink 2), which
/// ground stations join again.
pub fn status_texts(severity: MavSeverity, s: &str, id: u16) -> Vec<MavMessage> {
    let b = s.as_bytes();
    let chunk = |part: &[u8], id: u16, seq: u8| {
        let mut t = [0u8; 50];
        t[..part.len()].copy_from_slice(part);
        MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: t.into(),
            id,
            chunk_seq: seq,
        })
    };
    if b.len() <= 50 {
        return vec![chunk(b, 0, 0)];
    }
    // A text that fills its last chunk gets an empty one to carry the NUL; at most 256 chunks.
    let parts: Vec<&[u8]> = b.chunks(50).take(255).collect();
    let mut out: Vec<MavMessage> = (0..)
        .zip(&parts)
        .map(|(seq, p)| chunk(p, id, seq))
        .collect();
    if parts.last().is_some_and(|p| p.len() == 50) {
        out.push(chunk(&[], id, parts.len() as u8));
    }
    out
}

/// The mission type of a mission-protocol message when it is not the mission (geofence,
/// rally points; "all" only matters for a clear, which clears the mission too).
fn non_mission_type(msg: &MavMessage) -> Option<MavMissionType> {
    use MavMissionType::*;
    let t = match msg {
        MavMessage::MISSION_COUNT(m) => m.mission_type,
        MavMessage::MISSION_REQUEST_LIST(m) => m.mission_type,
        MavMessage::MISSION_ITEM_INT(m) => m.mission_type,
        MavMessage::MISSION_ITEM(m) => m.mission_type,
        MavMessage::MISSION_REQUEST_INT(m) => m.mission_type,
        MavMessage::MISSION_REQUEST(m) => m.mission_type,
        MavMessage::MISSION_CLEAR_ALL(m) if m.mission_type == MAV_MISSION_TYPE_ALL => return None,
        MavMessage::MISSION_CLEAR_ALL(m) => m.mission_type,
        _ => return None,
    };
    (t != MAV_MISSION_TYPE_MISSION).then_some(t)
}

fn finite_or(v: f64, d: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        d
    }
}

impl Vehicle {
    /// A vehicle at `now`, disarmed in HOLD, waiting for its board.
    pub fn new(cfg: Config, rt: RuntimeParams, now: f64) -> Result<Vehicle, String> {
        rt.validate()?;
        let nav = Navigator::new(cfg.clone()).map_err(|e| e.to_string())?;
        let start = Pose::new(rt.start[0], rt.start[1], rt.start[2]);
        let n = cfg.sonar.mounts.len();
        Ok(Vehicle {
            odo: Odometry::new(start, cfg.robot.wheel_base),
            home: start,
            origin: GeoOrigin {
                lat_deg: rt.origin[0],
                lon_deg: rt.origin[1],
            },
            nav,
            ranges: vec![f64::NAN; n],
            range_time: vec![f64::NEG_INFINITY; n],
            range_valid_time: vec![f64::NEG_INFINITY; n],
            fresh: 0,
            last_step_board: None,
            last_wheel: None,
            last_wheel_taken: None,
            odo_candidate: None,
            text_id: 0,
            mission_phase: MissionState::MISSION_STATE_NOT_STARTED,
            last_sonar: None,
            last_board_hb: None,
            board_ok: false,
            mode: Mode::Hold,
            armed: false,
            guided_goal: None,
            mission: Vec::new(),
            mission_as_sent: Vec::new(),
            jumps_done: Vec::new(),
            mission_seq: 0,
            mission_last: None,
            upload: None,
            uploaded: None,
            announced: false,
            last_ground_hb: None,
            ground_clock_start: now,
            ground_lost: false,
            resume_mode: None,
            paused: None,
            manual: None,
            last_step: None,
            last_cmd: None,
            last_nav: None,
            last_goal: None,
            velocity: (0.0, 0.0, 0.0),
            prev_pose: None,
            next_heartbeat: now,
            streams: Streams::new(now),
            throttle: 0,
            outbox: VecDeque::new(),
            stats: Stats::default(),
            cfg,
            rt,
        })
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }
    /// Whether the robot is armed.
    pub fn armed(&self) -> bool {
        self.armed
    }
    /// The believed pose (dead reckoning), world frame.
    pub fn pose(&self) -> Pose {
        self.odo.pose()
    }
    /// The goal being driven to, world frame.
    pub fn goal(&self) -> Option<(f64, f64)> {
        match self.mode {
            Mode::Guided => self.guided_goal,
            Mode::Auto => match self.mission.get(self.mission_seq)? {
                MissionItem::Waypoint(x, y) => Some((*x, *y)),
                MissionItem::Home => Some(self.home()),
                // Passed at the next control step.
                MissionItem::Speed(_) | MissionItem::Jump(..) => None,
            },
            Mode::Rtl => Some(self.home()),
            _ => None,
        }
    }
    /// The uploaded mission, world frame.
    pub fn mission(&self) -> &[MissionItem] {
        &self.mission
    }
    /// The board's readings and heartbeat are fresh.
    pub fn board_ok(&self) -> bool {
        self.board_ok
    }
    /// The ground failsafe is active.
    pub fn ground_lost(&self) -> bool {
        self.ground_lost
    }
    /// The navigator's outputs of the last control step.
    pub fn last_nav(&self) -> Option<&NavOutputs> {
        self.last_nav.as_ref()
    }
    /// The goal the navigator drove to at its last step (kept once it was reached, or given up
    /// as trapped, when [`Vehicle::goal`] may be gone).
    pub fn last_goal(&self) -> Option<(f64, f64)> {
        self.last_goal
    }
    /// The navigator (its map memory and last window, for figures).
    pub fn navigator(&self) -> &Navigator {
        &self.nav
    }
    /// The latest sonar readings by id, m (NaN where none came, or it was invalid or stale at
    /// the last control step).
    pub fn ranges(&self) -> &[f64] {
        &self.ranges
    }
    /// Counters.
    pub fn stats(&self) -> Stats {
        self.stats
    }
    /// Adds link errors found by the driver (bad frames, refused signatures) to SYS_STATUS.
    pub fn add_link_errors(&mut self, n: u64) {
        self.stats.link_errors += n;
    }

    /// The next message to send.
    pub fn poll_transmit(&mut self) -> Option<Transmit> {
        self.outbox.pop_front()
    }

    /// When `handle_timeout` should next be called.
    pub fn poll_timeout(&self) -> f64 {
        let period = 1.0 / self.rt.control_rate_hz;
        let mut t = self.next_heartbeat.min(self.streams.next_due());
        // The failsafe checks and the zero commands run at the control rate.
        // While steps run, the next check is when one would be overdue; otherwise the zero
        // commands go out at the control rate.
        let overdue = match (self.board_ok, self.last_step) {
            (true, Some(s)) => s + 1.5 * period,
            _ => f64::NEG_INFINITY,
        };
        t = t.min(
            self.last_cmd
                .map_or(f64::NEG_INFINITY, |c| c + period)
                .max(overdue),
        );
        if let (true, Some(w)) = (self.board_ok, self.last_wheel_taken) {
            // Just past the deadline, so that the check sees the readings as stale.
            t = t.min(w + self.rt.board_timeout_s + 1e-6);
        }
        if let Some(heard) = self.ground_deadline_base() {
            t = t.min(heard + self.rt.ground_timeout_s + 1e-6);
        }
        if let Some(u) = &self.upload {
            t = t.min(u.deadline);
        }
        t
    }

    fn send(&mut self, dest: Dest, msg: MavMessage) {
        self.outbox.push_back(Transmit {
            dest,
            body: Body::Msg(msg),
        });
    }

    fn say(&mut self, severity: MavSeverity, s: &str) {
        // Ids of chunked texts run 1, 2, ... 65535, 1, ...: 0 means "not chunked".
        if s.len() > 50 {
            self.text_id = self.text_id % u16::MAX + 1;
        }
        for m in status_texts(severity, s, self.text_id) {
            self.send(Dest::Ground, m);
        }
    }

    fn set_mode(&mut self, mode: Mode) {
        if mode != self.mode {
            if self.mode == Mode::Auto && self.mission_phase != MissionState::MISSION_STATE_COMPLETE
            {
                self.mission_phase = MissionState::MISSION_STATE_PAUSED;
            }
            self.mode = mode;
            self.announced = false;
            self.resume_mode = None;
            self.paused = None;
            self.send_heartbeat(Dest::Ground);
        }
    }

    // ----- board -----

    /// Takes a message from the board link (frames from other senders are ignored).
    pub fn handle_board(&mut self, now: f64, sys: u8, comp: u8, msg: &MavMessage) {
        if sys != SYSTEM_ID || comp != BOARD_COMPONENT {
            return;
        }
        self.stats.board_messages += 1;
        match msg {
            MavMessage::HEARTBEAT(_) => {
                self.last_board_hb = Some(now);
                self.check_board(now);
            }
            MavMessage::DISTANCE_SENSOR(d) => {
                let id = d.id as usize;
                if id >= self.ranges.len() {
                    self.stats.unknown_sonar_ids += 1;
                    return;
                }
                // cm → m; max_distance + 1 or more = no echo, read as the configured max range.
                // A reading under min_distance is invalid (ignored and counted by the navigator).
                // A valid one closer than the configured sonar.min_range, which the navigator
                // would drop as no reading, is an echo there, as close as the navigator sees:
                // an object against the robot stops it at once (at 3 cm from a board whose
                // minimum is 2 cm, the robot drove into it unseen).
                let r = if d.current_distance as u32 > d.max_distance as u32 {
                    self.cfg.sonar.max_range
                } else if d.current_distance < d.min_distance {
                    f64::NAN
                } else {
                    (d.current_distance as f64 / 100.0).max(self.cfg.sonar.min_range)
                };
                self.ranges[id] = r;
                self.range_time[id] = now;
                if !r.is_nan() {
                    self.range_valid_time[id] = now;
                }
                // The layout holds at most 64 sonars (checked with the configuration).
                self.fresh |= 1u64 << id;
                self.last_sonar = Some(now);
            }
            MavMessage::WHEEL_DISTANCE(w) => {
                if w.count < 2 {
                    return;
                }
                if self.take_wheel_distances(now, w.distance[0], w.distance[1]) {
                    self.last_wheel_taken = Some(now);
                }
                self.last_wheel = Some(now);
                self.check_board(now);
                // Steps follow the board's cycles by its own clock, so that two cycles that
                // arrive together (a late read) still make two steps, each with its own dt;
                // a board that sends no time (0) or restarted its clock falls back to the
                // arrival time.
                let period = 1.0 / self.rt.control_rate_hz;
                let board_t = w.time_usec as f64 * 1e-6;
                let (due, dt) = match (self.last_step_board, self.last_step) {
                    (Some(b), _) if w.time_usec > 0 && board_t > b => {
                        (board_t - b >= 0.5 * period, board_t - b)
                    }
                    (_, Some(t)) => (now - t >= 0.5 * period, now - t),
                    (_, None) => (true, period),
                };
                if due {
                    self.last_step_board = (w.time_usec > 0).then_some(board_t);
                    self.control_step(now, dt);
                }
            }
            _ => {}
        }
    }

    /// Dead reckoning from the cumulative wheel distances `l`, `r`, refusing travel that no
    /// wheel could make. A refused reading becomes a candidate reference: when the next
    /// reading is plausible from the candidate and not from the reference, the board restarted
    /// its counters and the candidate is taken (the pose kept); a single glitch loses nothing.
    /// Whether the reading was taken.
    fn take_wheel_distances(&mut self, now: f64, l: f64, r: f64) -> bool {
        let limit = self.max_wheel_travel(now);
        let plausible = |(l0, r0): (f64, f64)| {
            let (dl, dr) = (l - l0, r - r0);
            dl.is_finite() && dr.is_finite() && dl.abs().max(dr.abs()) <= limit
        };
        match self.odo.reference() {
            Some(reference) if !plausible(reference) => match self.odo_candidate.take() {
                Some(c) if plausible(c) => {
                    self.odo.rebase(c.0, c.1);
                    self.say(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        "odometry: wheel counts restarted, pose kept",
                    );
                    self.odo.update(l, r)
                }
                _ => {
                    self.stats.odometry_refused += 1;
                    self.odo_candidate = (l.is_finite() && r.is_finite()).then_some((l, r));
                    false
                }
            },
            _ => {
                self.odo_candidate = None;
                self.odo.update(l, r)
            }
        }
    }

    /// The farthest a wheel can have turned since the last WHEEL_DISTANCE taken arrived: twice
    /// the top wheel speed over the time since then, plus [`WHEEL_TRAVEL_SLACK`] for readings
    /// that arrive together. By arrival time, not the board's clock, which a faulty board may
    /// jump (readings delayed on the line come with the travel of their own cycles only); since
    /// the last reading taken, as a refused one says nothing of where the wheels were.
    fn max_wheel_travel(&self, now: f64) -> f64 {
        let elapsed = self.last_wheel_taken.map_or(0.0, |t| now - t).max(0.0);
        2.0 * self.cfg.robot.max_wheel_speed * elapsed + WHEEL_TRAVEL_SLACK
    }

    /// Whether everything but the wheel readings is fresh.
    fn readings_fresh_but_wheels(&self, now: f64) -> bool {
        let hb = self
            .last_board_hb
            .is_some_and(|t| now - t <= self.rt.board_heartbeat_timeout_s);
        hb && self.unseen_sonar(now).is_none()
    }

    /// The first sonar with no valid reading for the board timeout, if any.
    fn unseen_sonar(&self, now: f64) -> Option<usize> {
        let to = self.rt.board_timeout_s;
        self.range_valid_time.iter().position(|&t| now - t > to)
    }

    fn readings_fresh(&self, now: f64) -> bool {
        let wheel = self
            .last_wheel_taken
            .is_some_and(|t| now - t <= self.rt.board_timeout_s);
        wheel && self.readings_fresh_but_wheels(now)
    }

    fn check_board(&mut self, now: f64) {
        let ok = self.readings_fresh(now);
        if ok && !self.board_ok {
            self.board_ok = true;
            self.say(
                MavSeverity::MAV_SEVERITY_NOTICE,
                "board readings back: wheels resume",
            );
        } else if !ok && self.board_ok {
            self.board_ok = false;
            self.stats.board_failsafes += 1;
            // Wheel readings that come but are all refused are no readings either.
            let refused = self
                .last_wheel
                .is_some_and(|t| now - t <= self.rt.board_timeout_s)
                && self.readings_fresh_but_wheels(now);
            let hb = self
                .last_board_hb
                .is_some_and(|t| now - t <= self.rt.board_heartbeat_timeout_s);
            let wheels = self
                .last_wheel_taken
                .is_some_and(|t| now - t <= self.rt.board_timeout_s);
            let any_sonar = self
                .last_sonar
                .is_some_and(|t| now - t <= self.rt.board_timeout_s);
            let text = match self.unseen_sonar(now) {
                _ if refused => "failsafe: wheel readings refused, wheels stopped".to_string(),
                Some(k) if hb && wheels && any_sonar => {
                    format!("failsafe: sonar {k} gives no valid reading, wheels stopped")
                }
                // What stopped, when the rest still comes ("board silent" said for each).
                _ if !hb && (wheels || any_sonar) => {
                    "failsafe: board heartbeat lost, wheels stopped".to_string()
                }
                _ if hb && any_sonar && !wheels => {
                    "failsafe: no wheel readings, wheels stopped".to_string()
                }
                _ if hb && wheels && !any_sonar => {
                    "failsafe: no sonar readings, wheels stopped".to_string()
                }
                _ => "failsafe: board silent, wheels stopped".to_string(),
            };
            self.say(MavSeverity::MAV_SEVERITY_CRITICAL, &text);
            self.command_wheels(now, 0.0, 0.0);
        }
    }

    /// Before the runtime exits: commands the wheels to zero and says so (the board would stop
    /// them only after its own timeout, with the last command running until then).
    pub fn shutdown(&mut self, now: f64) {
        self.command_wheels(now, 0.0, 0.0);
        self.say(
            MavSeverity::MAV_SEVERITY_NOTICE,
            "shutting down: wheels stopped",
        );
    }

    fn command_wheels(&mut self, now: f64, left: f64, right: f64) {
        let max = self.cfg.robot.max_wheel_speed;
        let f = |v: f64| finite_or(v / max, 0.0).clamp(-1.0, 1.0) as f32;
        let mut controls = [0.0f32; 8];
        controls[0] = f(left);
        controls[1] = f(right);
        self.throttle = (50.0 * (controls[0] + controls[1]).abs()).round() as u16;
        self.last_cmd = Some(now);
        self.send(
            Dest::Board,
            MavMessage::SET_ACTUATOR_CONTROL_TARGET(SET_ACTUATOR_CONTROL_TARGET_DATA {
                time_usec: (now.max(0.0) * 1e6) as u64,
                controls,
                group_mlx: 0,
                target_system: SYSTEM_ID,
                target_component: BOARD_COMPONENT,
            }),
        );
    }

    fn control_step(&mut self, now: f64, dt: f64) {
        let dt = dt.clamp(1e-3, 0.1);
        self.last_step = Some(now);
        self.stats.steps += 1;
        // Readings older than the board timeout are not used.
        for (r, &t) in self.ranges.iter_mut().zip(&self.range_time) {
            if now - t > self.rt.board_timeout_s {
                *r = f64::NAN;
            }
        }
        let pose = self.odo.pose();
        if let Some((t0, p0)) = self.prev_pose {
            let h = now - t0;
            if h > 0.0 {
                self.velocity = (
                    (pose.x - p0.x) / h,
                    (pose.y - p0.y) / h,
                    wrap(pose.theta - p0.theta) / h,
                );
            }
        }
        self.prev_pose = Some((now, pose));
        let (mut left, mut right) = (0.0, 0.0);
        self.pass_items_without_position();
        let goal = self.goal();
        let driving = self.armed && self.board_ok && goal.is_some();
        if driving {
            self.last_goal = goal;
            // Each reading is integrated once, at the pose of the step after it came.
            let out = self.nav.step_with_fresh(
                &NavInputs {
                    pose,
                    goal,
                    ranges: &self.ranges,
                },
                self.fresh,
                dt,
            );
            if out.newly_invalid != 0 {
                for k in 0..64 {
                    if out.newly_invalid & (1 << k) != 0 {
                        self.say(
                            MavSeverity::MAV_SEVERITY_WARNING,
                            &format!("sonar {k}: invalid reading, ignored"),
                        );
                    }
                }
            }
            left = out.left;
            right = out.right;
            self.last_nav = Some(out);
            self.after_step(out);
        } else if self.mode == Mode::Manual && self.armed && self.board_ok {
            if let Some((t, x, r)) = self.manual {
                if now - t <= self.rt.manual_timeout_s {
                    let max = self.cfg.robot.max_wheel_speed;
                    left = ((x + r).clamp(-1.0, 1.0)) * max;
                    right = ((x - r).clamp(-1.0, 1.0)) * max;
                }
            }
        }
        self.fresh = 0;
        if !self.board_ok {
            left = 0.0;
            right = 0.0;
        }
        self.command_wheels(now, left, right);
    }

    /// In AUTO, the mission's items without a position from the current one on: a
    /// DO_CHANGE_SPEED sets the speed, and the mission goes on to the next item (it is complete
    /// after the last); a DO_JUMP goes on to its target while it has jumps left. Past
    /// [`MAX_ITEMS_PASSED`] of them the mission stops, in HOLD.
    fn pass_items_without_position(&mut self) {
        let mut passed = 0;
        while self.mode == Mode::Auto {
            let seq = self.mission_seq;
            let next = match self.mission.get(seq) {
                Some(&MissionItem::Speed(v)) => {
                    // Checked when it was uploaded: always taken.
                    self.change_speed(1.0, v);
                    self.next_in_order(seq)
                }
                Some(&MissionItem::Jump(to, repeat)) => {
                    // A jump for ever counts nothing (a patrol of years would overflow).
                    let done = &mut self.jumps_done[seq];
                    if repeat < 0 {
                        Some(usize::from(to))
                    } else if i64::from(*done) < i64::from(repeat) {
                        *done += 1;
                        Some(usize::from(to))
                    } else {
                        self.next_in_order(seq)
                    }
                }
                _ => return,
            };
            passed += 1;
            if passed > MAX_ITEMS_PASSED {
                self.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!(
                        "mission stopped at item {seq}: more than {MAX_ITEMS_PASSED} items \
                         without a position in a row (jumps that never reach a waypoint)"
                    ),
                );
                self.set_mode(Mode::Hold);
                return;
            }
            match next.filter(|&n| n < self.mission.len()) {
                Some(next) => {
                    self.mission_seq = next;
                    self.announced = false;
                    self.send_mission_current();
                }
                None => self.complete_mission(),
            }
        }
    }

    /// The item the mission goes on to after item `seq` in the order of the list; `None` when
    /// it ends there: at the list's last item, or at the last one MISSION_START gave (a jump
    /// from that item still jumps while it has jumps left).
    fn next_in_order(&self, seq: usize) -> Option<usize> {
        (seq + 1 < self.mission.len() && self.mission_last != Some(seq)).then_some(seq + 1)
    }

    fn complete_mission(&mut self) {
        self.say(MavSeverity::MAV_SEVERITY_INFO, "mission complete");
        self.mission_phase = MissionState::MISSION_STATE_COMPLETE;
        self.set_mode(Mode::Hold);
    }

    fn after_step(&mut self, out: NavOutputs) {
        match out.state {
            NavState::Reached if !self.announced => {
                self.announced = true;
                if self.mode == Mode::Auto {
                    let seq = self.mission_seq;
                    self.send(
                        Dest::Ground,
                        MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA {
                            seq: seq as u16,
                        }),
                    );
                    self.say(
                        MavSeverity::MAV_SEVERITY_INFO,
                        &format!("reached waypoint {seq}"),
                    );
                    match self.next_in_order(seq) {
                        Some(next) => {
                            self.mission_seq = next;
                            self.announced = false;
                            self.send_mission_current();
                        }
                        None => self.complete_mission(),
                    }
                } else if self.mode == Mode::Rtl {
                    self.say(MavSeverity::MAV_SEVERITY_INFO, "home reached");
                } else {
                    self.say(MavSeverity::MAV_SEVERITY_INFO, "goal reached");
                }
            }
            NavState::Trapped(reason) => {
                self.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("trapped: {}", reason.describe()),
                );
                self.guided_goal = None;
                self.set_mode(Mode::Hold);
            }
            _ => {}
        }
    }

    // ----- time -----

    /// Lets time pass: failsafes, zero commands while stopped, retries, telemetry.
    pub fn handle_timeout(&mut self, now: f64) {
        self.check_board(now);
        let period = 1.0 / self.rt.control_rate_hz;
        // Without control steps (board silent, or not yet heard) the wheels get zero commands.
        let stepping = self.board_ok
            && self
                .last_step
                .is_some_and(|s| now - s < 1.5 * period - 1e-9);
        if !stepping && self.last_cmd.is_none_or(|c| now - c >= period - 1e-9) {
            self.command_wheels(now, 0.0, 0.0);
        }
        self.check_ground(now);
        self.check_upload(now);
        if now >= self.next_heartbeat {
            self.next_heartbeat = crate::streams::due_again(self.next_heartbeat, now, 1.0);
            self.send_heartbeat(Dest::Ground);
            self.send_heartbeat(Dest::Board);
        }
        for s in self.streams.take_due(now, self.rt.telemetry_rate_hz) {
            self.send_stream(s, now);
        }
    }

    /// The time the ground timeout counts from, when the ground failsafe is armed: in GUIDED
    /// and AUTO, lost link or not. A station that sets one of them again while no heartbeat
    /// comes (a script that sends none) starts the clock with its command: the robot drives
    /// for the ground timeout at most, then holds again.
    fn ground_deadline_base(&self) -> Option<f64> {
        if !matches!(self.mode, Mode::Guided | Mode::Auto)
            || self.rt.ground_loss_action == GroundLossAction::Continue
        {
            return None;
        }
        Some(
            self.last_ground_hb
                .unwrap_or(f64::NEG_INFINITY)
                .max(self.ground_clock_start),
        )
    }

    /// Starts the ground link's clock again at `now`, for a mode the station set. While the
    /// link is lost, the failsafe then counts from here, and a STATUSTEXT says so.
    fn restart_ground_clock(&mut self, now: f64) {
        self.ground_clock_start = now;
        if self.ground_lost && self.ground_deadline_base().is_some() {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!(
                    "ground link still lost: {} for {} s at most without a heartbeat",
                    self.mode.name(),
                    models::text::Num(self.rt.ground_timeout_s)
                ),
            );
        }
    }

    fn check_ground(&mut self, now: f64) {
        let Some(heard) = self.ground_deadline_base() else {
            return;
        };
        if now - heard > self.rt.ground_timeout_s {
            let m = self.mode;
            self.stats.ground_failsafes += 1;
            if self.rt.ground_loss_action == GroundLossAction::Rtl {
                // Home, for good: the command the station gave ends here.
                self.set_mode(Mode::Rtl);
                self.ground_lost = true;
                self.say(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    &format!(
                        "failsafe: ground link lost, returning home ({} ended)",
                        m.name()
                    ),
                );
                return;
            }
            self.set_mode(Mode::Hold);
            self.ground_lost = true;
            self.resume_mode = Some(m);
            self.say(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                &format!("failsafe: ground link lost, holding ({} paused)", m.name()),
            );
        }
    }

    fn check_upload(&mut self, now: f64) {
        let Some(u) = &mut self.upload else {
            return;
        };
        if now < u.deadline {
            return;
        }
        if u.tries_left == 0 {
            let from = u.from;
            self.upload = None;
            self.mission_ack(from, MavMissionResult::MAV_MISSION_OPERATION_CANCELLED);
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "mission upload timed out: kept the old mission",
            );
            return;
        }
        u.tries_left -= 1;
        u.deadline = now + self.rt.mission_item_timeout_s;
        let (from, seq) = (u.from, u.items.len() as u16);
        self.request_item(from, seq);
    }

    fn send_heartbeat(&mut self, dest: Dest) {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        let status = if !self.board_ok && self.armed {
            MavState::MAV_STATE_CRITICAL
        } else if self.armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        self.send(
            dest,
            MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: self.mode.custom_mode(),
                mavtype: MavType::MAV_TYPE_GROUND_ROVER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
                base_mode: base,
                system_status: status,
                mavlink_version: 3,
            }),
        );
    }

    fn send_sys_status(&mut self) {
        let s = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_PROXIMITY
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
        // A sensor the robot does not have is reported as not in error (health bit set), as
        // ground stations read a cleared bit as a fault (a missing geofence as a breach).
        let health = if self.board_ok {
            MavSysStatusSensor::all()
        } else {
            MavSysStatusSensor::all() - s
        };
        self.send(
            Dest::Ground,
            MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: s,
                onboard_control_sensors_enabled: s,
                onboard_control_sensors_health: health,
                load: 0,
                voltage_battery: u16::MAX,
                current_battery: -1,
                drop_rate_comm: 0,
                errors_comm: self.stats.link_errors.min(u16::MAX as u64) as u16,
                errors_count1: self.stats.board_failsafes.min(u16::MAX as u64) as u16,
                errors_count2: self.stats.ground_failsafes.min(u16::MAX as u64) as u16,
                errors_count3: self.stats.unknown_sonar_ids.min(u16::MAX as u64) as u16,
                errors_count4: self.stats.odometry_refused.min(u16::MAX as u64) as u16,
                battery_remaining: -1,
                // Every field is set: the bitflags' Default is their first flag, not none
                // (here a recovery system, a parachute, that the robot does not have).
                onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
            }),
        );
    }

    fn send_mission_current(&mut self) {
        self.send(
            Dest::Ground,
            MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
                seq: self.mission_seq as u16,
                total: self.mission.len() as u16,
                mission_state: if self.mission.is_empty() {
                    MissionState::MISSION_STATE_NO_MISSION
                } else if self.mode == Mode::Auto {
                    MissionState::MISSION_STATE_ACTIVE
                } else {
                    self.mission_phase
                },
                // 1: in the mode that runs the mission, 2: not (suspended).
                mission_mode: if self.mode == Mode::Auto { 1 } else { 2 },
                ..Default::default()
            }),
        );
    }

    /// One message of stream `s`, as of `now`.
    fn send_stream(&mut self, s: Stream, now: f64) {
        match s {
            Stream::SysStatus => self.send_sys_status(),
            Stream::MissionCurrent => self.send_mission_current(),
            Stream::LocalPosition => self.send_local_position(now),
            Stream::GlobalPosition => self.send_global_position(now),
            Stream::Attitude => self.send_attitude(now),
            Stream::NavController => self.send_nav_controller(),
            Stream::VfrHud => self.send_vfr_hud(),
        }
    }

    fn send_local_position(&mut self, now: f64) {
        let p = self.odo.pose();
        let ms = (now.max(0.0) * 1000.0) as u32;
        let (n, e) = enu_to_ned(p.x, p.y);
        let (vn, ve) = enu_to_ned(self.velocity.0, self.velocity.1);
        self.send(
            Dest::Ground,
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: ms,
                x: n as f32,
                y: e as f32,
                z: 0.0,
                vx: vn as f32,
                vy: ve as f32,
                vz: 0.0,
            }),
        );
    }

    /// The position in latitude and longitude from the origin: where a ground station's map
    /// puts the robot.
    fn send_global_position(&mut self, now: f64) {
        let p = self.odo.pose();
        let ms = (now.max(0.0) * 1000.0) as u32;
        let (vn, ve) = enu_to_ned(self.velocity.0, self.velocity.1);
        let (lat, lon) = self.origin.to_geo(p.x, p.y);
        let yaw_deg = theta_to_yaw(p.theta).to_degrees().rem_euclid(360.0);
        let cm_s = |v: f64| finite_or((v * 100.0).round(), 0.0).clamp(-32767.0, 32767.0) as i16;
        self.send(
            Dest::Ground,
            MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: ms,
                lat: finite_or((lat * GLOBAL_SCALE).round(), 0.0) as i32,
                lon: finite_or((lon * GLOBAL_SCALE).round(), 0.0) as i32,
                alt: 0,
                relative_alt: 0,
                vx: cm_s(vn),
                vy: cm_s(ve),
                vz: 0,
                hdg: finite_or((yaw_deg * 100.0).round(), 0.0).min(35999.0) as u16,
            }),
        );
    }

    fn send_attitude(&mut self, now: f64) {
        let p = self.odo.pose();
        let ms = (now.max(0.0) * 1000.0) as u32;
        self.send(
            Dest::Ground,
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: 0.0,
                pitch: 0.0,
                yaw: theta_to_yaw(p.theta) as f32,
                rollspeed: 0.0,
                pitchspeed: 0.0,
                yawspeed: -self.velocity.2 as f32,
            }),
        );
    }

    fn send_nav_controller(&mut self) {
        let p = self.odo.pose();
        let (dist, bearing) = match self.goal() {
            Some((gx, gy)) => {
                let b = theta_to_yaw(models::fmath::atan2(gy - p.y, gx - p.x));
                (models::fmath::hypot(gx - p.x, gy - p.y), b)
            }
            None => (0.0, theta_to_yaw(p.theta)),
        };
        let nav_bearing = match self.last_nav {
            Some(o) if self.goal().is_some() => theta_to_yaw(p.theta + o.phi),
            _ => theta_to_yaw(p.theta),
        };
        let deg = |a: f64| finite_or(a.to_degrees().round(), 0.0) as i16;
        self.send(
            Dest::Ground,
            MavMessage::NAV_CONTROLLER_OUTPUT(NAV_CONTROLLER_OUTPUT_DATA {
                nav_roll: 0.0,
                nav_pitch: 0.0,
                alt_error: 0.0,
                aspd_error: 0.0,
                xtrack_error: 0.0,
                nav_bearing: deg(nav_bearing),
                target_bearing: deg(bearing),
                wp_dist: finite_or(dist.round(), 0.0).clamp(0.0, 65535.0) as u16,
            }),
        );
    }

    /// Ground speed, heading and throttle, as a station's instrument panel shows them (a rover
    /// has no airspeed: its speed over the ground stands in).
    fn send_vfr_hud(&mut self) {
        let p = self.odo.pose();
        let speed = finite_or(models::fmath::hypot(self.velocity.0, self.velocity.1), 0.0) as f32;
        let heading = finite_or(
            theta_to_yaw(p.theta).to_degrees().rem_euclid(360.0).round(),
            0.0,
        );
        self.send(
            Dest::Ground,
            MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: speed,
                groundspeed: speed,
                alt: 0.0,
                climb: 0.0,
                heading: (heading as i16) % 360,
                throttle: self.throttle.min(100),
            }),
        );
    }

    /// The home position (the start), world frame.
    fn home(&self) -> (f64, f64) {
        (self.home.x, self.home.y)
    }

    /// DO_REPOSITION, answered: a GUIDED goal at latitude `lat` and longitude `lon`; with bit 0
    /// of `flags` (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) the robot switches to GUIDED first,
    /// which starts stopped (a refused goal leaves it holding).
    fn reposition(&mut self, now: f64, sys: u8, comp: u8, flags: f32, lat: f64, lon: f64) {
        if flags.is_finite() && (flags as u32) & 1 != 0 && self.mode != Mode::Guided {
            self.guided_goal = None;
            self.set_mode(Mode::Guided);
            self.restart_ground_clock(now);
        }
        let result = if self.global_goal(lat, lon) {
            MavResult::MAV_RESULT_ACCEPTED
        } else {
            MavResult::MAV_RESULT_DENIED
        };
        self.ack((sys, comp), MavCmd::MAV_CMD_DO_REPOSITION, result);
    }

    /// DO_SET_HOME, answered: home at the believed pose (`use_current` 1), or at latitude and
    /// longitude `lat`, `lon` (degrees, placed relative to the origin), then HOME_POSITION;
    /// DENIED, and home unchanged, for a position that is not one.
    fn do_set_home(&mut self, sys: u8, comp: u8, use_current: f32, lat: f64, lon: f64) {
        let home = if use_current == 1.0 {
            Some(self.odo.pose())
        } else if use_current == 0.0 && lat.abs() <= 90.0 && lon.abs() <= 180.0 {
            let (x, y) = self.origin.to_world(lat, lon);
            (x.is_finite() && y.is_finite()).then(|| Pose::new(x, y, self.home.theta))
        } else {
            None
        };
        let result = match home {
            Some(h) => {
                self.home = h;
                self.send_home();
                MavResult::MAV_RESULT_ACCEPTED
            }
            None => MavResult::MAV_RESULT_DENIED,
        };
        self.ack((sys, comp), MavCmd::MAV_CMD_DO_SET_HOME, result);
    }

    /// DO_CHANGE_SPEED: the navigator's average wheel speed capped at `speed` m/s (of type 0,
    /// airspeed, or 1, ground speed: a rover has only the one), in every mode, until the next
    /// change; −1 keeps the speed as it is, −2 lifts the cap (the robot's own top speed). A cap
    /// is said in a STATUSTEXT. DENIED for any other speed (zero: stopping is HOLD's) or type.
    fn change_speed(&mut self, kind: f32, speed: f32) -> MavResult {
        if !speed_type_taken(kind) {
            return MavResult::MAV_RESULT_DENIED;
        }
        let limit = match speed {
            -1.0 => return MavResult::MAV_RESULT_ACCEPTED,
            -2.0 => None,
            v => Some(f64::from(v)),
        };
        if self.nav.set_speed_limit(limit).is_err() {
            return MavResult::MAV_RESULT_DENIED;
        }
        let top = self.nav.config().robot.max_wheel_speed;
        let said = match limit {
            None => format!("speed limit lifted: up to {top:.2} m/s"),
            Some(v) if v >= top => format!("speed limit {v:.2} m/s: above the top speed {top:.2}"),
            Some(v) => format!("speed limit {v:.2} m/s"),
        };
        self.say(MavSeverity::MAV_SEVERITY_INFO, &said);
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// A mode a station sets (SET_MODE, DO_SET_MODE): RTL by [`Vehicle::return_home`], the
    /// others with the ground link's clock started again. A pause is forgotten, and so is the
    /// mode a ground-loss hold would take up again, even when the mode is the one the robot is
    /// in: HOLD set while paused, or while the failsafe holds, means stay. GUIDED entered from
    /// another mode starts stopped, as ArduPilot Rover's does: the robot holds until a target
    /// comes, never driving off to the goal it had before. AUTO without a mission is refused,
    /// as ArduPilot refuses it, with a STATUSTEXT, and the robot stays as it was: false.
    fn station_mode(&mut self, now: f64, mode: Mode) -> bool {
        if mode == Mode::Auto && self.mission.is_empty() {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "AUTO refused: no mission (upload one first)",
            );
            return false;
        }
        self.paused = None;
        self.resume_mode = None;
        if mode == Mode::Guided && self.mode != Mode::Guided {
            self.guided_goal = None;
        }
        if mode == Mode::Rtl {
            self.return_home(now);
        } else {
            self.set_mode(mode);
            self.restart_ground_clock(now);
        }
        true
    }

    /// DO_PAUSE_CONTINUE: 0 pauses GUIDED, AUTO or RTL (the robot holds, the goal, the
    /// mission's place or the way home kept), 1 goes on in the mode it paused. Pausing a robot
    /// that holds already is accepted and changes nothing, except in a ground-loss hold: the
    /// mode it would take up again when the link is back is paused instead, until a continue.
    /// Pausing MANUAL, going on when nothing is paused (or the mode was changed since), or any
    /// other param 1 is DENIED.
    fn pause_continue(&mut self, now: f64, what: f32) -> MavResult {
        match what {
            0.0 => match self.mode {
                Mode::Guided | Mode::Auto | Mode::Rtl => {
                    let m = self.mode;
                    self.set_mode(Mode::Hold);
                    self.paused = Some(m);
                    self.say(
                        MavSeverity::MAV_SEVERITY_INFO,
                        &format!("paused: holding ({} paused)", m.name()),
                    );
                    MavResult::MAV_RESULT_ACCEPTED
                }
                Mode::Hold => {
                    if let Some(m) = self.resume_mode.take() {
                        self.paused = Some(m);
                        self.say(
                            MavSeverity::MAV_SEVERITY_INFO,
                            &format!("paused: holding ({} paused)", m.name()),
                        );
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                }
                Mode::Manual => MavResult::MAV_RESULT_DENIED,
            },
            1.0 => match self.paused.take() {
                Some(m) if self.mode == Mode::Hold => {
                    self.set_mode(m);
                    // The ground link's clock starts again, as at any mode the station sets.
                    self.restart_ground_clock(now);
                    self.say(
                        MavSeverity::MAV_SEVERITY_INFO,
                        &format!("continuing: {} resumed", m.name()),
                    );
                    MavResult::MAV_RESULT_ACCEPTED
                }
                _ => MavResult::MAV_RESULT_DENIED,
            },
            _ => MavResult::MAV_RESULT_DENIED,
        }
    }

    /// Switches to RTL; a robot in RTL already says "home reached" again when it is there (the
    /// first text may have been lost on the way).
    fn return_home(&mut self, now: f64) {
        self.paused = None;
        if self.mode == Mode::Rtl {
            self.announced = false;
        }
        self.set_mode(Mode::Rtl);
        self.restart_ground_clock(now);
    }

    fn send_home(&mut self) {
        let (lat, lon) = self.origin.to_geo(self.home.x, self.home.y);
        let (n, e) = enu_to_ned(self.home.x, self.home.y);
        let yaw = theta_to_yaw(self.home.theta);
        self.send(
            Dest::Ground,
            MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                latitude: (lat * GLOBAL_SCALE).round() as i32,
                longitude: (lon * GLOBAL_SCALE).round() as i32,
                altitude: 0,
                x: n as f32,
                y: e as f32,
                z: 0.0,
                q: [
                    models::fmath::cos(yaw / 2.0) as f32,
                    0.0,
                    0.0,
                    models::fmath::sin(yaw / 2.0) as f32,
                ],
                approach_x: 0.0,
                approach_y: 0.0,
                approach_z: 0.0,
                ..Default::default()
            }),
        );
    }

    // ----- ground -----

    /// Takes a message from the ground link. A message addressed to another system, or to
    /// another component of this one (the board's, say), is not the robot's: MAVLink routing
    /// has a component take what targets it or all (0). SET_MODE and MANUAL_CONTROL name a
    /// system only.
    pub fn handle_ground(&mut self, now: f64, sys: u8, comp: u8, msg: &MavMessage) {
        self.stats.ground_messages += 1;
        if let Some(t) = msg.target_system_id() {
            if t != 0 && t != SYSTEM_ID {
                return;
            }
        }
        if let Some(t) = msg.target_component_id() {
            if t != 0 && t != ROBOT_COMPONENT {
                return;
            }
        }
        if let Some(t) = non_mission_type(msg) {
            self.other_mission_type((sys, comp), msg, t);
            return;
        }
        match msg {
            // Only a ground station's heartbeat keeps the ground link alive: another vehicle's
            // on the same network, or one that claims to be this robot, does not.
            MavMessage::HEARTBEAT(h) if h.mavtype != MavType::MAV_TYPE_GCS || sys == SYSTEM_ID => {}
            MavMessage::HEARTBEAT(_) => {
                self.last_ground_hb = Some(now);
                if self.ground_lost {
                    self.ground_lost = false;
                    match self.resume_mode.take() {
                        Some(m) if self.mode == Mode::Hold => {
                            self.set_mode(m);
                            self.say(
                                MavSeverity::MAV_SEVERITY_NOTICE,
                                &format!("ground link back: {} resumed", m.name()),
                            );
                        }
                        _ => self.say(MavSeverity::MAV_SEVERITY_NOTICE, "ground link back"),
                    }
                }
            }
            MavMessage::COMMAND_LONG(c) => self.command(now, sys, comp, c),
            MavMessage::REQUEST_DATA_STREAM(r) => self.request_data_stream(now, r),
            // DO_REPOSITION's and DO_SET_HOME's x and y in the integer form are degrees × 1e7,
            // read whole (an f32 holds a latitude to about half a metre).
            MavMessage::COMMAND_INT(c)
                if matches!(
                    c.command,
                    MavCmd::MAV_CMD_DO_REPOSITION | MavCmd::MAV_CMD_DO_SET_HOME
                ) =>
            {
                let (lat, lon) = (f64::from(c.x) / GLOBAL_SCALE, f64::from(c.y) / GLOBAL_SCALE);
                if c.command == MavCmd::MAV_CMD_DO_REPOSITION {
                    self.reposition(now, sys, comp, c.param2, lat, lon);
                } else {
                    self.do_set_home(sys, comp, c.param1, lat, lon);
                }
            }
            // The other commands in their integer form (ground stations send some that way);
            // none of those handled takes a position, so x and y pass as plain numbers.
            MavMessage::COMMAND_INT(c) => {
                let long = COMMAND_LONG_DATA {
                    param1: c.param1,
                    param2: c.param2,
                    param3: c.param3,
                    param4: c.param4,
                    param5: c.x as f32,
                    param6: c.y as f32,
                    param7: c.z,
                    command: c.command,
                    target_system: c.target_system,
                    target_component: c.target_component,
                    confirmation: 0,
                };
                self.command(now, sys, comp, &long)
            }
            MavMessage::SET_MODE(m) => {
                if let Some(mode) = Mode::from_custom(m.custom_mode) {
                    // SET_MODE has no answer: a refusal is said in a STATUSTEXT.
                    self.station_mode(now, mode);
                }
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) => self.position_target(now, t),
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(t) => self.global_position_target(t),
            // A "guided" goal as a mission item with current 2 (outside an upload).
            MavMessage::MISSION_ITEM_INT(i) if i.current == 2 && self.upload.is_none() => {
                let scale = if i.frame == MavFrame::MAV_FRAME_LOCAL_NED {
                    LOCAL_SCALE
                } else {
                    GLOBAL_SCALE
                };
                let (x, y) = (f64::from(i.x) / scale, f64::from(i.y) / scale);
                self.guided_item((sys, comp), i.frame, x, y);
            }
            MavMessage::MISSION_ITEM(i) if i.current == 2 && self.upload.is_none() => {
                self.guided_item((sys, comp), i.frame, f64::from(i.x), f64::from(i.y));
            }
            MavMessage::MANUAL_CONTROL(m) => {
                self.manual = Some((now, m.x as f64 / 1000.0, m.r as f64 / 1000.0));
            }
            MavMessage::MISSION_COUNT(c) => self.mission_count(now, sys, comp, c.count),
            MavMessage::MISSION_ITEM_INT(i) => {
                let xy = match i.frame {
                    MavFrame::MAV_FRAME_LOCAL_NED => {
                        Some(Ok((i.x as f64 / LOCAL_SCALE, i.y as f64 / LOCAL_SCALE)))
                    }
                    f if is_global(f) => {
                        Some(Err((i.x as f64 / GLOBAL_SCALE, i.y as f64 / GLOBAL_SCALE)))
                    }
                    _ => None,
                };
                let xy = xy.map(|xy| self.item_position(xy));
                let params = (i.param1, i.param2);
                let sent = is_global(i.frame).then_some(AsSent {
                    frame: i.frame,
                    at: SentAt::E7(i.x, i.y),
                    z: i.z,
                });
                self.mission_item(now, (sys, comp), i.seq, i.command, params, xy, sent);
            }
            MavMessage::MISSION_ITEM(i) => {
                let xy = match i.frame {
                    MavFrame::MAV_FRAME_LOCAL_NED => Some(Ok((i.x as f64, i.y as f64))),
                    f if is_global(f) => Some(Err((i.x as f64, i.y as f64))),
                    _ => None,
                };
                let xy = xy.map(|xy| self.item_position(xy));
                let params = (i.param1, i.param2);
                let sent = is_global(i.frame).then_some(AsSent {
                    frame: i.frame,
                    at: SentAt::Degrees(i.x, i.y),
                    z: i.z,
                });
                self.mission_item(now, (sys, comp), i.seq, i.command, params, xy, sent);
            }
            MavMessage::MISSION_REQUEST_LIST(_) => {
                self.uploaded = None;
                let n = self.mission.len() as u16;
                self.send_count((sys, comp), n, MavMissionType::MAV_MISSION_TYPE_MISSION);
            }
            MavMessage::MISSION_REQUEST_INT(r) => self.send_item(sys, comp, r.seq, true),
            MavMessage::MISSION_REQUEST(r) => self.send_item(sys, comp, r.seq, false),
            MavMessage::MISSION_CLEAR_ALL(c) => {
                // The mission, or all types (which holds no other).
                self.uploaded = None;
                self.clear_mission();
                let to = (sys, comp);
                self.mission_ack_of(to, MavMissionResult::MAV_MISSION_ACCEPTED, c.mission_type);
            }
            MavMessage::MISSION_SET_CURRENT(s) => {
                self.set_mission_current(usize::from(s.seq), false);
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => self.refuse_ftp((sys, comp), f),
            MavMessage::PARAM_REQUEST_LIST(_) => {
                for i in 0..PARAMS.len() {
                    self.send_param(i);
                }
            }
            MavMessage::PARAM_REQUEST_READ(r) => {
                // By index, or by id when the index is -1; an unknown one gets no answer.
                let i = match usize::try_from(r.param_index) {
                    Ok(i) => (i < PARAMS.len()).then_some(i),
                    Err(_) => r.param_id.to_str().ok().and_then(mavparams::index_of),
                };
                if let Some(i) = i {
                    self.send_param(i);
                }
            }
            MavMessage::PARAM_SET(p) => {
                let Some(i) = p.param_id.to_str().ok().and_then(mavparams::index_of) else {
                    return;
                };
                match PARAMS[i].set(&self.rt, p.param_value) {
                    Ok(rt) => self.rt = rt,
                    Err(e) => self.say(MavSeverity::MAV_SEVERITY_WARNING, &e),
                }
                // The value now held, set or not: the ground station sees whether it took.
                self.send_param(i);
            }
            _ => {}
        }
    }

    /// The robot serves no files: every MAVLink FTP request gets a NAK (UnknownCommand) at
    /// once, so that a ground station trying FTP first (for the parameters) falls back without
    /// waiting for its timeout. Replies (ACK, NAK) are not answered.
    fn refuse_ftp(&mut self, to: (u8, u8), f: &FILE_TRANSFER_PROTOCOL_DATA) {
        const NAK: u8 = 129;
        const ERR_UNKNOWN_COMMAND: u8 = 7;
        let (seq, session, opcode) = (
            u16::from_le_bytes([f.payload[0], f.payload[1]]),
            f.payload[2],
            f.payload[3],
        );
        if opcode >= 128 {
            return;
        }
        let mut payload = [0u8; 251];
        payload[..2].copy_from_slice(&seq.wrapping_add(1).to_le_bytes());
        payload[2] = session;
        payload[3] = NAK;
        payload[4] = 1; // size of the data: the error code
        payload[5] = opcode;
        payload[12] = ERR_UNKNOWN_COMMAND;
        self.send(
            Dest::Ground,
            MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: to.0,
                target_component: to.1,
                payload,
            }),
        );
    }

    fn send_param(&mut self, i: usize) {
        let p = &PARAMS[i];
        let value = p.value(&self.rt, &self.cfg);
        self.send(
            Dest::Ground,
            MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                param_value: value,
                param_count: PARAMS.len() as u16,
                param_index: i as u16,
                param_id: mavparams::param_id(p.id),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            }),
        );
    }

    /// Takes a ground frame that the dialect could not decode: a COMMAND_LONG with a command id
    /// outside the common enum is still answered (UNSUPPORTED).
    pub fn handle_ground_undecoded(
        &mut self,
        _now: f64,
        sys: u8,
        comp: u8,
        msg_id: u32,
        payload: &[u8],
    ) {
        if msg_id != COMMAND_LONG_ID {
            return;
        }
        let mut p = [0u8; 33];
        let n = payload.len().min(33);
        p[..n].copy_from_slice(&payload[..n]);
        // Target system and component; a MAVLink 2 payload cut short of them means 0 (all).
        if (p[30] != 0 && p[30] != SYSTEM_ID) || (p[31] != 0 && p[31] != ROBOT_COMPONENT) {
            return;
        }
        // COMMAND_ACK: command u16, result u8, then the extension fields target system and
        // component (progress and result_param2 stay zero).
        let mut ack = vec![
            p[28],
            p[29],
            MavResult::MAV_RESULT_UNSUPPORTED as u8,
            0,
            0,
            0,
            0,
            0,
        ];
        ack.extend_from_slice(&[sys, comp]);
        self.outbox.push_back(Transmit {
            dest: Dest::Ground,
            body: Body::Raw {
                msg_id: 77,
                payload: ack,
            },
        });
    }

    fn ack(&mut self, to: (u8, u8), command: MavCmd, result: MavResult) {
        self.send(
            Dest::Ground,
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command,
                result,
                target_system: to.0,
                target_component: to.1,
                ..Default::default()
            }),
        );
    }

    fn command(&mut self, now: f64, sys: u8, comp: u8, c: &COMMAND_LONG_DATA) {
        use MavResult::*;
        let result = match c.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                if c.param1 == 1.0 {
                    if self.board_ok || c.param2 == 21196.0 {
                        if !self.armed {
                            self.armed = true;
                            self.say(MavSeverity::MAV_SEVERITY_INFO, "armed");
                        }
                        MAV_RESULT_ACCEPTED
                    } else {
                        self.say(
                            MavSeverity::MAV_SEVERITY_WARNING,
                            "arming refused: no board readings",
                        );
                        MAV_RESULT_TEMPORARILY_REJECTED
                    }
                } else if c.param1 == 0.0 {
                    if self.armed {
                        self.armed = false;
                        self.say(MavSeverity::MAV_SEVERITY_INFO, "disarmed");
                    }
                    MAV_RESULT_ACCEPTED
                } else {
                    MAV_RESULT_DENIED
                }
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let custom = (c.param1 as u32) & 1 != 0;
                match Mode::from_custom(c.param2 as u32) {
                    Some(m) if custom && c.param2.fract() == 0.0 => {
                        if self.station_mode(now, m) {
                            MAV_RESULT_ACCEPTED
                        } else {
                            MAV_RESULT_DENIED
                        }
                    }
                    _ => MAV_RESULT_DENIED,
                }
            }
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                self.return_home(now);
                MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_MISSION_START => self.mission_start(now, c.param1, c.param2),
            MavCmd::MAV_CMD_DO_SET_HOME => {
                let (lat, lon) = (f64::from(c.param5), f64::from(c.param6));
                return self.do_set_home(sys, comp, c.param1, lat, lon);
            }
            MavCmd::MAV_CMD_DO_REPOSITION => {
                let (lat, lon) = (f64::from(c.param5), f64::from(c.param6));
                return self.reposition(now, sys, comp, c.param2, lat, lon);
            }
            MavCmd::MAV_CMD_DO_CHANGE_SPEED => self.change_speed(c.param1, c.param2),
            MavCmd::MAV_CMD_DO_PAUSE_CONTINUE => self.pause_continue(now, c.param1),
            // Param 1 the item (−1: the current one), param 2 = 1 resets the jumps.
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => {
                let p = c.param1;
                let seq = if p == -1.0 {
                    Some(self.mission_seq)
                } else {
                    (p >= 0.0 && p.fract() == 0.0 && p < self.mission.len() as f32)
                        .then_some(p as usize)
                };
                match (seq, c.param2) {
                    (Some(seq), r) if r == 0.0 || r == 1.0 => {
                        self.set_mission_current(seq, r == 1.0);
                        MAV_RESULT_ACCEPTED
                    }
                    _ => {
                        self.send_mission_current();
                        MAV_RESULT_DENIED
                    }
                }
            }
            MavCmd::MAV_CMD_GET_HOME_POSITION => {
                self.send_home();
                MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                self.send_version();
                MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => match streams::message_id(c.param1) {
                None => MAV_RESULT_DENIED,
                Some(242) => {
                    self.send_home();
                    MAV_RESULT_ACCEPTED
                }
                Some(148) => {
                    self.send_version();
                    MAV_RESULT_ACCEPTED
                }
                Some(streams::HEARTBEAT_ID) => {
                    self.send_heartbeat(Dest::Ground);
                    MAV_RESULT_ACCEPTED
                }
                // MESSAGE_INTERVAL, of the message whose id is param 2 (what superseded
                // GET_MESSAGE_INTERVAL).
                Some(streams::MESSAGE_INTERVAL_ID) => self.message_interval(c.param2),
                Some(id) => match Stream::of_message(id) {
                    Some(s) => {
                        self.send_stream(s, now);
                        MAV_RESULT_ACCEPTED
                    }
                    None => MAV_RESULT_UNSUPPORTED,
                },
            },
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => self.set_message_interval(now, c),
            MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => self.message_interval(c.param1),
            _ => MAV_RESULT_UNSUPPORTED,
        };
        self.ack((sys, comp), c.command, result);
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: param 1 the message id, param 2 the interval in µs (−1
    /// off, 0 the default). Messages the robot does not stream are UNSUPPORTED; the heartbeat,
    /// which keeps its 1 Hz, and intervals the runtime would not take from its configuration
    /// are DENIED.
    fn set_message_interval(&mut self, now: f64, c: &COMMAND_LONG_DATA) -> MavResult {
        let Some(id) = streams::message_id(c.param1) else {
            return MavResult::MAV_RESULT_DENIED;
        };
        if id == streams::HEARTBEAT_ID {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "the heartbeat keeps its 1 Hz",
            );
            return MavResult::MAV_RESULT_DENIED;
        }
        let Some(s) = Stream::of_message(id) else {
            return MavResult::MAV_RESULT_UNSUPPORTED;
        };
        let Some(interval) = Interval::from_param(c.param2) else {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!(
                    "interval of message {id} refused: {} us is not -1 (off), 0 (default) or \
                     {} to {} us",
                    models::text::Num(f64::from(c.param2)),
                    models::text::Num(1e6 / crate::args::MAX_RATE_HZ),
                    models::text::Num(crate::args::MAX_SECONDS * 1e6)
                ),
            );
            return MavResult::MAV_RESULT_DENIED;
        };
        self.streams.set(s, interval, now);
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// REQUEST_DATA_STREAM: the rate of a group of streams. It has no answer, so a rate the
    /// robot refuses is said in a STATUSTEXT.
    fn request_data_stream(&mut self, now: f64, r: &REQUEST_DATA_STREAM_DATA) {
        match Interval::of_data_stream(r.req_message_rate, r.start_stop) {
            Some(interval) => {
                for &s in Stream::of_group(r.req_stream_id as u8) {
                    self.streams.set(s, interval, now);
                }
            }
            None => self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!(
                    "stream rate {} Hz (start_stop {}) refused: at most {} Hz, start_stop 0 or 1",
                    r.req_message_rate,
                    r.start_stop,
                    crate::args::MAX_RATE_HZ
                ),
            ),
        }
    }

    /// MESSAGE_INTERVAL for the message whose id is `p` (DENIED when `p` is no message id, or
    /// beyond MESSAGE_INTERVAL's 16 bits).
    fn message_interval(&mut self, p: f32) -> MavResult {
        match streams::message_id(p) {
            Some(id) if id <= u32::from(u16::MAX) => {
                self.send_message_interval(id as u16);
                MavResult::MAV_RESULT_ACCEPTED
            }
            _ => MavResult::MAV_RESULT_DENIED,
        }
    }

    /// MESSAGE_INTERVAL for message `id`: its interval in µs, −1 when off, 0 when the robot
    /// does not stream it.
    fn send_message_interval(&mut self, id: u16) {
        let interval_us = match Stream::of_message(u32::from(id)) {
            Some(s) => match self.streams.period(s, self.rt.telemetry_rate_hz) {
                Some(p) => (p * 1e6).round().min(f64::from(i32::MAX)) as i32,
                None => -1,
            },
            None if u32::from(id) == streams::HEARTBEAT_ID => 1_000_000,
            None => 0,
        };
        self.send(
            Dest::Ground,
            MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                interval_us,
                message_id: id,
            }),
        );
    }

    fn send_version(&mut self) {
        self.send(
            Dest::Ground,
            MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
                capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                uid: 0,
                flight_sw_version: 0x0001_0000,
                middleware_sw_version: 0,
                os_sw_version: 0,
                board_version: 0,
                vendor_id: 0,
                product_id: 0,
                flight_custom_version: [0; 8],
                middleware_custom_version: [0; 8],
                os_custom_version: [0; 8],
                ..Default::default()
            }),
        );
    }

    fn position_target(&mut self, _now: f64, t: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        if t.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED || !position_only(t.type_mask) {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "target ignored: only LOCAL_NED positions (type_mask 3576)",
            );
            return;
        }
        if !self.in_guided() {
            return;
        }
        let (x, y) = ned_to_enu(t.x as f64, t.y as f64);
        if !self.set_guided_goal(x, y) {
            return;
        }
        self.send(
            Dest::Ground,
            MavMessage::POSITION_TARGET_LOCAL_NED(POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: t.time_boot_ms,
                x: t.x,
                y: t.y,
                z: 0.0,
                vx: 0.0,
                vy: 0.0,
                vz: 0.0,
                afx: 0.0,
                afy: 0.0,
                afz: 0.0,
                yaw: 0.0,
                yaw_rate: 0.0,
                type_mask: t.type_mask,
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            }),
        );
    }

    /// Whether the robot is in GUIDED, where targets are taken; when not, says the target is
    /// ignored.
    fn in_guided(&mut self) -> bool {
        if self.mode != Mode::Guided {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "target ignored: not in GUIDED",
            );
        }
        self.mode == Mode::Guided
    }

    /// The GUIDED goal (x, y), world frame, said as a STATUSTEXT; false, with the reason said,
    /// for a position that is not finite.
    fn set_guided_goal(&mut self, x: f64, y: f64) -> bool {
        if !(x.is_finite() && y.is_finite()) {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "target ignored: position not finite",
            );
            return false;
        }
        if self.guided_goal != Some((x, y)) {
            self.guided_goal = Some((x, y));
            self.announced = false;
            self.say(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("goal {x:.2} {y:.2}"),
            );
        } else if self.announced {
            // The goal it reached, sent again: a ground station whose "goal reached" was lost
            // on the way asks again, and hears it again.
            self.say(MavSeverity::MAV_SEVERITY_INFO, "goal reached");
        }
        true
    }

    /// A GUIDED goal at latitude `lat` and longitude `lon` (degrees, placed relative to the
    /// origin), from a station that works in global coordinates; false, with the reason said,
    /// when it is not taken (not in GUIDED, or not a position).
    fn global_goal(&mut self, lat: f64, lon: f64) -> bool {
        if !self.in_guided() {
            return false;
        }
        if !(lat.abs() <= 90.0 && lon.abs() <= 180.0) {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "target ignored: not a latitude and longitude",
            );
            return false;
        }
        let (x, y) = self.origin.to_world(lat, lon);
        self.set_guided_goal(x, y)
    }

    /// SET_POSITION_TARGET_GLOBAL_INT: a position-only target in a global frame, in GUIDED,
    /// echoed as POSITION_TARGET_GLOBAL_INT when taken.
    fn global_position_target(&mut self, t: &SET_POSITION_TARGET_GLOBAL_INT_DATA) {
        if !is_global(t.coordinate_frame) || !position_only(t.type_mask) {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "target ignored: only global positions (type_mask 3576)",
            );
            return;
        }
        let (lat, lon) = (
            f64::from(t.lat_int) / GLOBAL_SCALE,
            f64::from(t.lon_int) / GLOBAL_SCALE,
        );
        if !self.global_goal(lat, lon) {
            return;
        }
        self.send(
            Dest::Ground,
            MavMessage::POSITION_TARGET_GLOBAL_INT(POSITION_TARGET_GLOBAL_INT_DATA {
                time_boot_ms: t.time_boot_ms,
                lat_int: t.lat_int,
                lon_int: t.lon_int,
                type_mask: t.type_mask,
                coordinate_frame: t.coordinate_frame,
                ..Default::default()
            }),
        );
    }

    /// A mission item with `current` 2 outside an upload: a GUIDED goal, as some ground stations
    /// send one (answered with MISSION_ACK).
    fn guided_item(&mut self, to: (u8, u8), frame: MavFrame, x: f64, y: f64) {
        let taken = if frame == MavFrame::MAV_FRAME_LOCAL_NED {
            let (east, north) = ned_to_enu(x, y);
            self.in_guided() && self.set_guided_goal(east, north)
        } else if is_global(frame) {
            self.global_goal(x, y)
        } else {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "target ignored: only LOCAL_NED or global positions",
            );
            false
        };
        let r = if taken {
            MavMissionResult::MAV_MISSION_ACCEPTED
        } else {
            MavMissionResult::MAV_MISSION_ERROR
        };
        self.mission_ack(to, r);
    }

    // ----- mission protocol -----

    /// The answer to a MISSION_REQUEST_LIST: `count` items of `mission_type`.
    fn send_count(&mut self, to: (u8, u8), count: u16, mission_type: MavMissionType) {
        self.send(
            Dest::Ground,
            MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count,
                target_system: to.0,
                target_component: to.1,
                mission_type,
                ..Default::default()
            }),
        );
    }

    fn mission_ack(&mut self, to: (u8, u8), r: MavMissionResult) {
        self.mission_ack_of(to, r, MavMissionType::MAV_MISSION_TYPE_MISSION);
    }

    fn mission_ack_of(&mut self, to: (u8, u8), r: MavMissionResult, mission_type: MavMissionType) {
        self.send(
            Dest::Ground,
            MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: to.0,
                target_component: to.1,
                mavtype: r,
                mission_type,
                ..Default::default()
            }),
        );
    }

    /// A mission-protocol message for geofence or rally points, which the robot does not hold:
    /// a list of none, an empty upload or a clear is accepted, anything else unsupported; the
    /// mission itself is not touched.
    fn other_mission_type(&mut self, to: (u8, u8), msg: &MavMessage, t: MavMissionType) {
        match msg {
            MavMessage::MISSION_REQUEST_LIST(_) => self.send_count(to, 0, t),
            MavMessage::MISSION_COUNT(c) if c.count == 0 => {
                self.mission_ack_of(to, MavMissionResult::MAV_MISSION_ACCEPTED, t)
            }
            MavMessage::MISSION_CLEAR_ALL(_) => {
                self.mission_ack_of(to, MavMissionResult::MAV_MISSION_ACCEPTED, t)
            }
            _ => self.mission_ack_of(to, MavMissionResult::MAV_MISSION_UNSUPPORTED, t),
        }
    }

    fn request_item(&mut self, to: (u8, u8), seq: u16) {
        self.send(
            Dest::Ground,
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: to.0,
                target_component: to.1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            }),
        );
    }

    /// MISSION_START: AUTO from item `first` (param 1) to item `last` (param 2), after which
    /// the mission ends; 0 for `last`, as stations send it, or the list's last item run it to
    /// the end. A start: the jumps count afresh, and a complete mission runs again. DENIED,
    /// with a STATUSTEXT, without a mission or for an item that is not one of it.
    fn mission_start(&mut self, now: f64, first: f32, last: f32) -> MavResult {
        let n = self.mission.len();
        if n == 0 {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                "mission start refused: no mission",
            );
            return MavResult::MAV_RESULT_DENIED;
        }
        let item = |p: f32, from: usize| {
            (p >= from as f32 && p.fract() == 0.0 && p < n as f32).then_some(p as usize)
        };
        let Some(first) = item(first, 0) else {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!(
                    "mission start refused: first item (param 1) {} is not an item 0 to {}",
                    models::text::Num(f64::from(first)),
                    n - 1
                ),
            );
            return MavResult::MAV_RESULT_DENIED;
        };
        let last_item = if last == 0.0 {
            Some(n - 1)
        } else {
            item(last, first)
        };
        let Some(last) = last_item else {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!(
                    "mission start refused: last item (param 2) {} is not 0 (the end) or an \
                     item {first} to {}",
                    models::text::Num(f64::from(last)),
                    n - 1
                ),
            );
            return MavResult::MAV_RESULT_DENIED;
        };
        self.mission_last = (last + 1 < n).then_some(last);
        self.jumps_done.iter_mut().for_each(|d| *d = 0);
        self.mission_seq = first;
        self.announced = false;
        // Not complete any more: a mode left on the way pauses it.
        self.mission_phase = MissionState::MISSION_STATE_NOT_STARTED;
        self.set_mode(Mode::Auto);
        self.restart_ground_clock(now);
        self.send_mission_current();
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// Makes item `seq` the mission's current one when it has one (in AUTO the robot drives
    /// on to it), and says where the mission stands (MISSION_CURRENT) either way. With
    /// `reset`, the jumps start over, and a complete mission is paused at `seq`.
    fn set_mission_current(&mut self, seq: usize, reset: bool) {
        if seq < self.mission.len() {
            self.mission_seq = seq;
            self.announced = false;
            if reset {
                self.jumps_done.iter_mut().for_each(|d| *d = 0);
                if self.mission_phase == MissionState::MISSION_STATE_COMPLETE {
                    self.mission_phase = MissionState::MISSION_STATE_PAUSED;
                }
            }
        }
        self.send_mission_current();
    }

    /// Drops the mission (a clear, or an upload of none); AUTO gives way to HOLD, and an AUTO
    /// paused or held by the ground-loss failsafe is not taken up again (it would run none).
    fn clear_mission(&mut self) {
        if self.mode == Mode::Auto {
            self.set_mode(Mode::Hold);
        }
        if self.paused == Some(Mode::Auto) {
            self.paused = None;
        }
        if self.resume_mode == Some(Mode::Auto) {
            self.resume_mode = None;
        }
        // After leaving AUTO, which would have marked the mission paused.
        self.mission.clear();
        self.mission_as_sent.clear();
        self.jumps_done.clear();
        self.mission_phase = MissionState::MISSION_STATE_NOT_STARTED;
        self.mission_seq = 0;
        self.mission_last = None;
    }

    fn mission_count(&mut self, now: f64, sys: u8, comp: u8, count: u16) {
        self.uploaded = None;
        if count == 0 {
            self.upload = None;
            self.clear_mission();
            self.mission_ack((sys, comp), MavMissionResult::MAV_MISSION_ACCEPTED);
            return;
        }
        if count > self.rt.mission_max_items {
            self.mission_ack((sys, comp), MavMissionResult::MAV_MISSION_NO_SPACE);
            return;
        }
        self.upload = Some(Upload {
            from: (sys, comp),
            count,
            items: Vec::with_capacity(count as usize),
            as_sent: Vec::with_capacity(count as usize),
            deadline: now + self.rt.mission_item_timeout_s,
            tries_left: self.rt.mission_retries - 1,
        });
        self.request_item((sys, comp), 0);
    }

    /// A waypoint's world position from its x and y: `Ok` north and east metres (LOCAL_NED),
    /// `Err` latitude and longitude in degrees (a global frame). Refused with the parameter
    /// that is not a position: x for a north that is not finite (NaN, ±infinity) or a latitude
    /// beyond ±90°, y likewise.
    fn item_position(
        &self,
        xy: Result<(f64, f64), (f64, f64)>,
    ) -> Result<(f64, f64), MavMissionResult> {
        let ((x, y), (x_max, y_max)) = match xy {
            Ok(ne) => (ne, (f64::INFINITY, f64::INFINITY)),
            Err(ll) => (ll, (90.0, 180.0)),
        };
        if !x.is_finite() || x.abs() > x_max {
            return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
        }
        if !y.is_finite() || y.abs() > y_max {
            return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y);
        }
        Ok(match xy {
            Ok(_) => ned_to_enu(x, y),
            Err(_) => self.origin.to_world(x, y),
        })
    }

    /// A mission item arriving from `from`, with its first two params: `xy` is `None` for a
    /// frame not taken, else its position or why that is refused; `sent`, its position as sent
    /// when in a global frame.
    #[allow(clippy::too_many_arguments)]
    fn mission_item(
        &mut self,
        now: f64,
        from: (u8, u8),
        seq: u16,
        command: MavCmd,
        (param1, param2): (f32, f32),
        xy: Option<Result<(f64, f64), MavMissionResult>>,
        sent: Option<AsSent>,
    ) {
        let Some(u) = &mut self.upload else {
            // The last item of the upload just completed, again: its MISSION_ACK was lost on
            // the way, so it goes again (the mission stays as it is).
            if self.uploaded == Some((from, seq)) {
                self.mission_ack(from, MavMissionResult::MAV_MISSION_ACCEPTED);
            }
            return;
        };
        if u.from != from {
            return;
        }
        let expected = u.items.len() as u16;
        let count = u.count;
        if seq != expected {
            // A duplicate or an item out of order: ask again for the one missing.
            let from = u.from;
            self.request_item(from, expected);
            return;
        }
        const ONLY: &str = "only NAV_WAYPOINT in LOCAL_NED or global frames, \
                            NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED and DO_JUMP";
        let fail = match xy {
            // Its position is home's, wherever that is when the robot gets there.
            _ if command == MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => Ok(MissionItem::Home),
            // Of any frame: it has no position.
            _ if command == MavCmd::MAV_CMD_DO_CHANGE_SPEED => {
                if !speed_type_taken(param1) {
                    Err((
                        MavMissionResult::MAV_MISSION_INVALID_PARAM1,
                        "DO_CHANGE_SPEED of a type other than 0 or 1 (ground speed)",
                    ))
                } else if !speed_taken(param2) {
                    Err((
                        MavMissionResult::MAV_MISSION_INVALID_PARAM2,
                        "speed must be positive, -1 or -2",
                    ))
                } else {
                    Ok(MissionItem::Speed(param2))
                }
            }
            _ if command == MavCmd::MAV_CMD_DO_JUMP => {
                if !jump_target_taken(param1, seq, count) {
                    Err((
                        MavMissionResult::MAV_MISSION_INVALID_PARAM1,
                        "DO_JUMP's target (param 1) must be another item of the mission",
                    ))
                } else if !jump_repeat_taken(param2) {
                    Err((
                        MavMissionResult::MAV_MISSION_INVALID_PARAM2,
                        "DO_JUMP's repeat (param 2) must be -1 (for ever) or 0 to 32767",
                    ))
                } else {
                    Ok(MissionItem::Jump(param1 as u16, param2 as i32))
                }
            }
            _ if command != MavCmd::MAV_CMD_NAV_WAYPOINT => {
                Err((MavMissionResult::MAV_MISSION_UNSUPPORTED, ONLY))
            }
            None => Err((MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME, ONLY)),
            Some(Err(r)) => Err((
                r,
                if r == MavMissionResult::MAV_MISSION_INVALID_PARAM5_X {
                    "x (north or latitude) is not a position"
                } else {
                    "y (east or longitude) is not a position"
                },
            )),
            Some(Ok((x, y))) => Ok(MissionItem::Waypoint(x, y)),
        };
        let item = match fail {
            Ok(item) => item,
            Err((r, why)) => {
                self.upload = None;
                self.mission_ack(from, r);
                self.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("mission item {seq} refused: {why}"),
                );
                return;
            }
        };
        let Some(u) = &mut self.upload else { return };
        // Only a waypoint has a position to give back.
        let sent = sent.filter(|_| matches!(item, MissionItem::Waypoint(..)));
        u.items.push(item);
        u.as_sent.push(sent);
        u.deadline = now + self.rt.mission_item_timeout_s;
        u.tries_left = self.rt.mission_retries - 1;
        if u.items.len() == u.count as usize {
            let items = std::mem::take(&mut u.items);
            self.mission_as_sent = std::mem::take(&mut u.as_sent);
            self.upload = None;
            let n = items.len();
            self.jumps_done = vec![0; n];
            self.mission = items;
            self.mission_phase = MissionState::MISSION_STATE_NOT_STARTED;
            self.mission_seq = 0;
            self.mission_last = None;
            self.announced = false;
            self.uploaded = Some((from, expected));
            self.mission_ack(from, MavMissionResult::MAV_MISSION_ACCEPTED);
            self.say(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("mission of {n} items received"),
            );
            self.send_mission_current();
        } else {
            self.request_item(from, expected + 1);
        }
    }

    fn send_item(&mut self, sys: u8, comp: u8, seq: u16, int: bool) {
        let Some(&item) = self.mission.get(seq as usize) else {
            self.mission_ack((sys, comp), MavMissionResult::MAV_MISSION_INVALID_SEQUENCE);
            return;
        };
        // A return to launch goes back as it came: no position, in the mission frame.
        let (command, frame, (n, e)) = match item {
            MissionItem::Waypoint(x, y) => (
                MavCmd::MAV_CMD_NAV_WAYPOINT,
                MavFrame::MAV_FRAME_LOCAL_NED,
                enu_to_ned(x, y),
            ),
            MissionItem::Home => (
                MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
                MavFrame::MAV_FRAME_MISSION,
                (0.0, 0.0),
            ),
            MissionItem::Speed(_) => (
                MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                MavFrame::MAV_FRAME_MISSION,
                (0.0, 0.0),
            ),
            MissionItem::Jump(..) => (
                MavCmd::MAV_CMD_DO_JUMP,
                MavFrame::MAV_FRAME_MISSION,
                (0.0, 0.0),
            ),
        };
        // A change of speed's type (ground speed) and speed; a jump's target and repeat.
        let (param1, param2) = match item {
            MissionItem::Speed(v) => (1.0, v),
            MissionItem::Jump(to, repeat) => (f32::from(to), repeat as f32),
            _ => (0.0, 0.0),
        };
        let current = (seq as usize == self.mission_seq) as u8;
        // A global waypoint goes back as it came; the others in local NED metres.
        let sent = self.mission_as_sent.get(seq as usize).copied().flatten();
        let frame = sent.map_or(frame, |a| a.frame);
        let ((x_int, y_int), (x, y), z) = match sent {
            Some(a) => (a.at.e7(), a.at.degrees(), a.z),
            None => (
                (
                    (n * LOCAL_SCALE).round() as i32,
                    (e * LOCAL_SCALE).round() as i32,
                ),
                (n as f32, e as f32),
                0.0,
            ),
        };
        let msg = if int {
            MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                param1,
                param2,
                param3: 0.0,
                param4: 0.0,
                x: x_int,
                y: y_int,
                z,
                seq,
                command,
                target_system: sys,
                target_component: comp,
                frame,
                current,
                autocontinue: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            })
        } else {
            MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                param1,
                param2,
                param3: 0.0,
                param4: 0.0,
                x,
                y,
                z,
                seq,
                command,
                target_system: sys,
                target_component: comp,
                frame,
                current,
                autocontinue: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            })
        };
        self.send(Dest::Ground, msg);
    }
}

/// Whether a position target's type mask takes its position only: x and y used, velocities
/// and accelerations ignored (3576 and the like).
fn position_only(mask: PositionTargetTypemask) -> bool {
    let mask = mask.bits();
    mask & 0b11 == 0 && mask & 0b1_1111_1000 == 0b1_1111_1000
}

#[allow(deprecated)]
fn is_global(f: MavFrame) -> bool {
    matches!(
        f,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parts(ms: &[MavMessage]) -> Vec<(u16, u8, String)> {
        ms.iter()
            .map(|m| match m {
                MavMessage::STATUSTEXT(t) => {
                    (t.id, t.chunk_seq, t.text.to_str().unwrap_or("").to_string())
                }
                other => panic!("{other:?}"),
            })
            .collect()
    }

    #[test]
    fn long_texts_go_in_chunks_that_end_with_a_nul() {
        let sev = MavSeverity::MAV_SEVERITY_INFO;
        assert_eq!(
            parts(&status_texts(sev, "short", 7)),
            vec![(0, 0, "short".into())]
        );
        let fifty = "x".repeat(50);
        assert_eq!(
            parts(&status_texts(sev, &fifty, 7)),
            vec![(0, 0, fifty.clone())]
        );
        let long = format!("{fifty}tail");
        assert_eq!(
            parts(&status_texts(sev, &long, 7)),
            vec![(7, 0, fifty.clone()), (7, 1, "tail".into())]
        );
        // A text that fills its last chunk: an empty chunk carries the NUL.
        let hundred = "y".repeat(100);
        let p = parts(&status_texts(sev, &hundred, 9));
        assert_eq!(p.len(), 3);
        assert_eq!(p[2], (9, 2, String::new()));
    }
}
