//! The telemetry the robot streams to its ground station, each message at its own interval.
//!
//! By default LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE, NAV_CONTROLLER_OUTPUT and
//! VFR_HUD go at `[runtime] telemetry_rate_hz` (the TELEM_RATE_HZ parameter), SYS_STATUS and
//! MISSION_CURRENT at 1 Hz. A station sets one message's interval with
//! MAV_CMD_SET_MESSAGE_INTERVAL (−1 turns it off, 0 gives it its default back) and reads it as
//! a MESSAGE_INTERVAL, asked for with MAV_CMD_REQUEST_MESSAGE (244, the message's id) or the
//! older MAV_CMD_GET_MESSAGE_INTERVAL, as MAVSDK's telemetry rates and MAVProxy's `long` commands do:
//! a station on a slow radio keeps the position and drops the rest. The heartbeat keeps its
//! 1 Hz: stations and the robot's own ground failsafe count on it.
//!
//! REQUEST_DATA_STREAM, the older request by groups of messages that MAVProxy sends on
//! connecting and again every few seconds (its `streamrate` setting, 4 Hz by default; −1 stops
//! it asking), sets the rate of every stream in the group, grouped as ArduPilot groups them
//! ([`Stream::of_group`]).
//!
//! The intervals last until the robot restarts. Streams whose intervals are equal stay in step:
//! each is sent when due and due again one interval after it was due (not after it was sent, so
//! that the robot's wake-up latency does not stretch every period: at 10 Hz it did, to about
//! 101 ms), in the order of [`Stream::ALL`].

use crate::args::{MAX_RATE_HZ, MAX_SECONDS};

/// A message the robot streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// SYS_STATUS (1).
    SysStatus,
    /// MISSION_CURRENT (42).
    MissionCurrent,
    /// LOCAL_POSITION_NED (32).
    LocalPosition,
    /// GLOBAL_POSITION_INT (33).
    GlobalPosition,
    /// ATTITUDE (30).
    Attitude,
    /// NAV_CONTROLLER_OUTPUT (62).
    NavController,
    /// VFR_HUD (74): ground speed, heading and throttle, as a station's instrument panel shows
    /// them.
    VfrHud,
}

/// HEARTBEAT's message id: not a stream a station may change.
pub const HEARTBEAT_ID: u32 = 0;

/// MESSAGE_INTERVAL's message id: REQUEST_MESSAGE asks for it with the message's id as param 2.
pub const MESSAGE_INTERVAL_ID: u32 = 244;

/// The largest MAVLink message id (24 bits).
pub const MAX_MESSAGE_ID: u32 = (1 << 24) - 1;

impl Stream {
    /// Every stream, in the order in which those due at the same time are sent.
    pub const ALL: [Stream; 7] = [
        Stream::SysStatus,
        Stream::MissionCurrent,
        Stream::LocalPosition,
        Stream::GlobalPosition,
        Stream::Attitude,
        Stream::NavController,
        Stream::VfrHud,
    ];

    /// The MAVLink id of the message.
    pub fn message_id(self) -> u32 {
        match self {
            Stream::SysStatus => 1,
            Stream::MissionCurrent => 42,
            Stream::LocalPosition => 32,
            Stream::GlobalPosition => 33,
            Stream::Attitude => 30,
            Stream::NavController => 62,
            Stream::VfrHud => 74,
        }
    }

    /// The stream of message `id`, if the robot streams it.
    pub fn of_message(id: u32) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.message_id() == id)
    }

    /// Whether it goes at the telemetry rate by default (the others at 1 Hz).
    fn at_telemetry_rate(self) -> bool {
        !matches!(self, Stream::SysStatus | Stream::MissionCurrent)
    }

    /// The streams of a REQUEST_DATA_STREAM group (MAV_DATA_STREAM_*), grouped as ArduPilot
    /// groups them: ALL (0) every stream, EXTENDED_STATUS (2) SYS_STATUS, MISSION_CURRENT and
    /// NAV_CONTROLLER_OUTPUT, POSITION (6) the two positions, EXTRA1 (10) ATTITUDE, EXTRA2 (11)
    /// VFR_HUD; the groups of sensors and channels the robot does not send (1, 3, 4, 12) none.
    pub fn of_group(group: u8) -> &'static [Stream] {
        match group {
            0 => &Stream::ALL,
            2 => &[
                Stream::SysStatus,
                Stream::MissionCurrent,
                Stream::NavController,
            ],
            6 => &[Stream::LocalPosition, Stream::GlobalPosition],
            10 => &[Stream::Attitude],
            11 => &[Stream::VfrHud],
            _ => &[],
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// A stream's interval as a station set it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Interval {
    /// The default: the telemetry rate, or 1 Hz.
    Default,
    /// Every so many seconds, in (0, [`MAX_SECONDS`]], at most [`MAX_RATE_HZ`] a second.
    Every(f64),
    /// Not sent.
    Off,
}

impl Interval {
    /// The interval asked for by SET_MESSAGE_INTERVAL's param 2 (µs; −1 off, 0 the default),
    /// or `None` when it is none: NaN, another negative, or outside the rates the runtime takes
    /// from its configuration (at most [`MAX_RATE_HZ`], at least one message in
    /// [`MAX_SECONDS`]).
    pub fn from_param(us: f32) -> Option<Interval> {
        if us == -1.0 {
            return Some(Interval::Off);
        }
        if us == 0.0 {
            return Some(Interval::Default);
        }
        let us = f64::from(us);
        (1e6 / MAX_RATE_HZ..=MAX_SECONDS * 1e6)
            .contains(&us)
            .then_some(Interval::Every(us * 1e-6))
    }
}

impl Interval {
    /// The interval a REQUEST_DATA_STREAM asks for: `rate_hz` messages a second when
    /// `start_stop` is 1, off when it is 0 or the rate is 0 (as ArduPilot takes them); `None`
    /// for a rate above [`MAX_RATE_HZ`] or another `start_stop`.
    pub fn of_data_stream(rate_hz: u16, start_stop: u8) -> Option<Interval> {
        match (start_stop, rate_hz) {
            (0, _) | (1, 0) => Some(Interval::Off),
            (1, r) if f64::from(r) <= MAX_RATE_HZ => Some(Interval::Every(1.0 / f64::from(r))),
            _ => None,
        }
    }
}

/// A message id from a command's parameter: a whole number in [0, [`MAX_MESSAGE_ID`]] (a NaN
/// read as an id would be 0, the heartbeat).
pub fn message_id(p: f32) -> Option<u32> {
    (p >= 0.0 && p.fract() == 0.0 && p <= MAX_MESSAGE_ID as f32).then_some(p as u32)
}

/// Every stream's interval and when it is next due.
#[derive(Debug, Clone)]
pub struct Streams {
    interval: [Interval; Stream::ALL.len()],
    next: [f64; Stream::ALL.len()],
}

impl Streams {
    /// All streams at their defaults, each due at `now`.
    pub fn new(now: f64) -> Streams {
        Streams {
            interval: [Interval::Default; Stream::ALL.len()],
            next: [now; Stream::ALL.len()],
        }
    }

    /// The interval a station set for `s`.
    pub fn interval(&self, s: Stream) -> Interval {
        self.interval[s.index()]
    }

    /// The period of `s` in seconds with the telemetry rate `rate_hz`; `None` when it is off.
    pub fn period(&self, s: Stream, rate_hz: f64) -> Option<f64> {
        match self.interval(s) {
            Interval::Default if s.at_telemetry_rate() => Some(1.0 / rate_hz),
            Interval::Default => Some(1.0),
            Interval::Every(p) => Some(p),
            Interval::Off => None,
        }
    }

    /// Sets the interval of `s`; unless it is off, it is due at `now`, so that the station sees
    /// the new rate begin at once.
    pub fn set(&mut self, s: Stream, interval: Interval, now: f64) {
        self.interval[s.index()] = interval;
        self.next[s.index()] = now;
    }

    /// When the next stream is due (+inf when all are off).
    pub fn next_due(&self) -> f64 {
        Stream::ALL
            .into_iter()
            .filter(|&s| self.interval(s) != Interval::Off)
            .map(|s| self.next[s.index()])
            .fold(f64::INFINITY, f64::min)
    }

    /// The streams due at `now`, in the order of [`Stream::ALL`], each due again one period
    /// after it was due (with the telemetry rate `rate_hz`; see [`due_again`]).
    pub fn take_due(&mut self, now: f64, rate_hz: f64) -> Vec<Stream> {
        let mut due = Vec::new();
        for s in Stream::ALL {
            if let Some(p) = self.period(s, rate_hz) {
                if now >= self.next[s.index()] {
                    self.next[s.index()] = due_again(self.next[s.index()], now, p);
                    due.push(s);
                }
            }
        }
        due
    }
}

/// When a message of period `period` that was due at `due` and sent at `now` is due next: one
/// period after `due`, so that its rate keeps to the period however late each send; one period
/// after `now` when it fell a whole period behind (the robot stalled, or the period shrank),
/// rather than sending the missed ones in a burst.
pub fn due_again(due: f64, now: f64, period: f64) -> f64 {
    let next = due + period;
    if next > now {
        next
    } else {
        now + period
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_name_the_streams_and_the_heartbeat_is_none() {
        for s in Stream::ALL {
            assert_eq!(Stream::of_message(s.message_id()), Some(s));
        }
        assert_eq!(Stream::of_message(HEARTBEAT_ID), None);
        assert_eq!(Stream::of_message(242), None);
    }

    #[test]
    fn defaults_follow_the_telemetry_rate_and_the_slow_ones_go_at_1_hz() {
        let mut st = Streams::new(0.0);
        assert_eq!(st.period(Stream::Attitude, 4.0), Some(0.25));
        assert_eq!(st.period(Stream::SysStatus, 4.0), Some(1.0));
        assert_eq!(st.take_due(0.0, 4.0), Stream::ALL.to_vec());
        assert_eq!(st.next_due(), 0.25);
        assert_eq!(
            st.take_due(0.25, 4.0),
            vec![
                Stream::LocalPosition,
                Stream::GlobalPosition,
                Stream::Attitude,
                Stream::NavController,
                Stream::VfrHud
            ]
        );
        assert!(st.take_due(0.3, 4.0).is_empty());
    }

    #[test]
    fn late_sends_keep_the_rate_and_a_stall_sends_no_burst() {
        // Each poll comes 3 ms after the stream is due (the robot's wake-up latency), for 10 s
        // at 10 Hz: 100 messages, not one in every 103 ms.
        let mut st = Streams::new(0.0);
        st.set(Stream::Attitude, Interval::Every(0.1), 0.0);
        let mut sent = 0;
        let mut now = 0.0;
        while now < 10.0 {
            now = st.next[Stream::Attitude.index()] + 0.003;
            if now < 10.0 && st.take_due(now, 4.0).contains(&Stream::Attitude) {
                sent += 1;
            }
        }
        assert_eq!(sent, 100);
        // Stalled for 1 s: one message, and the next a period later.
        let due = st.next[Stream::Attitude.index()];
        assert!(st.take_due(due + 1.0, 4.0).contains(&Stream::Attitude));
        assert!((st.next[Stream::Attitude.index()] - (due + 1.1)).abs() < 1e-9);
        assert_eq!(due_again(1.0, 1.05, 0.1), 1.1);
        assert_eq!(due_again(1.0, 1.1, 0.1), 1.2000000000000002);
    }

    #[test]
    fn a_set_interval_starts_at_once_and_off_is_never_due() {
        let mut st = Streams::new(0.0);
        st.take_due(0.0, 4.0);
        st.set(Stream::GlobalPosition, Interval::Every(0.1), 0.05);
        assert_eq!(st.next_due(), 0.05);
        assert_eq!(st.take_due(0.05, 4.0), vec![Stream::GlobalPosition]);
        assert_eq!(st.next_due(), 0.05 + 0.1);
        for s in Stream::ALL {
            st.set(s, Interval::Off, 0.2);
        }
        assert_eq!(st.next_due(), f64::INFINITY);
        assert!(st.take_due(10.0, 4.0).is_empty());
        st.set(Stream::Attitude, Interval::Default, 10.0);
        assert_eq!(st.take_due(10.0, 4.0), vec![Stream::Attitude]);
    }

    #[test]
    fn the_interval_param_takes_off_default_and_the_runtimes_rates() {
        assert_eq!(Interval::from_param(-1.0), Some(Interval::Off));
        assert_eq!(Interval::from_param(0.0), Some(Interval::Default));
        assert_eq!(Interval::from_param(250_000.0), Some(Interval::Every(0.25)));
        assert!(matches!(
            Interval::from_param(100.0),
            Some(Interval::Every(_))
        ));
        for bad in [f32::NAN, -2.0, -0.5, 99.0, 1e16, f32::INFINITY] {
            assert_eq!(Interval::from_param(bad), None, "{bad}");
        }
    }

    #[test]
    fn data_stream_groups_and_rates_are_ardupilots() {
        let mut all: Vec<Stream> = [2, 6, 10, 11]
            .into_iter()
            .flat_map(|g| Stream::of_group(g).iter().copied())
            .collect();
        all.sort_by_key(|s| s.index());
        assert_eq!(all, Stream::ALL.to_vec(), "each stream in one group");
        assert_eq!(Stream::of_group(0), &Stream::ALL);
        assert!(Stream::of_group(1).is_empty() && Stream::of_group(12).is_empty());
        assert_eq!(Interval::of_data_stream(4, 1), Some(Interval::Every(0.25)));
        assert_eq!(Interval::of_data_stream(4, 0), Some(Interval::Off));
        assert_eq!(Interval::of_data_stream(0, 1), Some(Interval::Off));
        assert_eq!(Interval::of_data_stream(10_001, 1), None);
        assert_eq!(Interval::of_data_stream(4, 2), None);
    }

    #[test]
    fn a_message_id_is_a_whole_number_of_24_bits() {
        assert_eq!(message_id(33.0), Some(33));
        assert_eq!(message_id(16_777_215.0), Some(MAX_MESSAGE_ID));
        for bad in [f32::NAN, -1.0, 33.5, 16_777_216.0, f32::INFINITY] {
            assert_eq!(message_id(bad), None, "{bad}");
        }
    }
}
