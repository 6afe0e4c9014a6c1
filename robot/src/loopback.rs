//! The vehicle core and the virtual board coupled through the MAVLink codec in virtual time:
//! every message crosses the wire as bytes, so tests and simulations exercise the same framing
//! as the serial line. A ground side can inject messages and records what the robot sends it.

use crate::board::VirtualBoard;
use crate::codec::{Decoder, Encoder};
use crate::vehicle::{Body, Dest, Vehicle, BOARD_COMPONENT, ROBOT_COMPONENT, SYSTEM_ID};
use mavlink::dialects::common::MavMessage;

/// A fault applied to the bytes from the board to the robot.
pub type LineFault = Box<dyn FnMut(f64, Vec<u8>) -> Vec<u8>>;

/// The coupled robot, board and ground, in virtual time.
pub struct Loopback {
    /// The robot's core.
    pub vehicle: Vehicle,
    /// The virtual board.
    pub board: VirtualBoard,
    /// Virtual time, s.
    pub now: f64,
    /// What the robot sent the ground, with the time.
    pub ground_rx: Vec<(f64, MavMessage)>,
    /// Wheel commands the board received: time, left, right fractions.
    pub commands: Vec<(f64, f32, f32)>,
    /// Every frame from the board to the robot, with its time (a recording of the board
    /// stream).
    pub board_stream: Vec<(f64, Vec<u8>)>,
    /// A fault on the board-to-robot line, if any.
    pub fault: Option<LineFault>,
    board_enc: Encoder,
    robot_enc: Encoder,
    ground_enc: Encoder,
    robot_from_board: Decoder,
    board_from_robot: Decoder,
    ground_from_robot: Decoder,
    robot_from_ground: Decoder,
}

impl Loopback {
    /// Couples `vehicle` and `board`, starting at `now`.
    pub fn new(vehicle: Vehicle, board: VirtualBoard, now: f64) -> Self {
        Loopback {
            vehicle,
            board,
            now,
            ground_rx: Vec::new(),
            commands: Vec::new(),
            board_stream: Vec::new(),
            fault: None,
            board_enc: Encoder::new(SYSTEM_ID, BOARD_COMPONENT),
            robot_enc: Encoder::new(SYSTEM_ID, ROBOT_COMPONENT),
            ground_enc: Encoder::new(255, 190),
            robot_from_board: Decoder::new(),
            board_from_robot: Decoder::new(),
            ground_from_robot: Decoder::new(),
            robot_from_ground: Decoder::new(),
        }
    }

    /// The robot's decoder on the board line (its error counters).
    pub fn board_decoder(&self) -> &Decoder {
        &self.robot_from_board
    }

    /// Sends `msg` from the ground station (system 255, component 190) now.
    pub fn send_ground(&mut self, msg: &MavMessage) {
        let bytes = self.ground_enc.encode(msg, 0);
        self.robot_from_ground.push(&bytes);
        while let Some(f) = self.robot_from_ground.next_frame() {
            match f.message() {
                Ok(m) => self.vehicle.handle_ground(self.now, f.sys(), f.comp(), &m),
                Err(_) => self.vehicle.handle_ground_undecoded(
                    self.now,
                    f.sys(),
                    f.comp(),
                    f.msg_id(),
                    f.payload(),
                ),
            }
        }
        self.flush_vehicle();
    }

    fn flush_vehicle(&mut self) {
        while let Some(tx) = self.vehicle.poll_transmit() {
            let bytes = match &tx.body {
                Body::Msg(m) => self.robot_enc.encode(m, 0),
                Body::Raw { msg_id, payload } => self.robot_enc.encode_raw(*msg_id, payload, 0),
            };
            match tx.dest {
                Dest::Board => {
                    self.board_from_robot.push(&bytes);
                    while let Some(f) = self.board_from_robot.next_frame() {
                        if let Ok(m) = f.message() {
                            if let MavMessage::SET_ACTUATOR_CONTROL_TARGET(c) = &m {
                                self.commands.push((self.now, c.controls[0], c.controls[1]));
                            }
                            self.board.handle_message(self.now, &m);
                        }
                    }
                }
                Dest::Ground => {
                    self.ground_from_robot.push(&bytes);
                    while let Some(f) = self.ground_from_robot.next_frame() {
                        if let Ok(m) = f.message() {
                            self.ground_rx.push((self.now, m));
                        }
                    }
                }
            }
        }
    }

    fn flush_board(&mut self) {
        let mut bytes = Vec::new();
        while let Some(m) = self.board.poll_transmit() {
            let b = self.board_enc.encode(&m, 0);
            self.board_stream.push((self.now, b.clone()));
            bytes.extend(b);
        }
        if let Some(f) = self.fault.as_mut() {
            bytes = f(self.now, bytes);
        }
        if bytes.is_empty() {
            return;
        }
        self.robot_from_board.push(&bytes);
        while let Some(f) = self.robot_from_board.next_frame() {
            if let Ok(m) = f.message() {
                self.vehicle.handle_board(self.now, f.sys(), f.comp(), &m);
                self.flush_vehicle();
            }
        }
    }

    /// Runs until `t_end` or until `stop` says so (checked after every event).
    pub fn run_until(&mut self, t_end: f64, mut stop: impl FnMut(&Loopback) -> bool) {
        while self.now < t_end {
            let next = self
                .vehicle
                .poll_timeout()
                .min(self.board.poll_timeout())
                .max(self.now)
                .min(t_end);
            self.now = next;
            if self.now >= self.board.poll_timeout() {
                self.board.handle_timeout(self.now);
                self.flush_board();
            }
            if self.now >= self.vehicle.poll_timeout() {
                self.vehicle.handle_timeout(self.now);
                self.flush_vehicle();
            }
            if stop(self) {
                return;
            }
            if self.now == next
                && next < t_end
                && self.vehicle.poll_timeout() <= self.now
                && self.board.poll_timeout() <= self.now
            {
                // Nothing moved the deadlines on: step past them.
                self.now += 1e-6;
            }
        }
    }
}
