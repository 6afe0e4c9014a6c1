//! The virtual motor-and-sonar board: the plant model behind the same MAVLink messages as the
//! real board, as a sans-I/O state machine (messages and time in, messages out).
//!
//! Every cycle (50 Hz by default) it steps the plant with the last wheel command and sends one
//! DISTANCE_SENSOR per sonar then WHEEL_DISTANCE; a HEARTBEAT goes out at 1 Hz. Like the real
//! board it stops the motors when no command came for 0.5 s.

use crate::vehicle::{BOARD_COMPONENT, SYSTEM_ID};
use mavlink::dialects::common::*;
use models::plant::Plant;
use std::collections::VecDeque;

/// The board's command watchdog, s.
pub const WATCHDOG_S: f64 = 0.5;

/// The virtual board.
#[derive(Debug)]
pub struct VirtualBoard {
    plant: Plant,
    max_wheel_speed: f64,
    period: f64,
    next_cycle: f64,
    next_heartbeat: f64,
    command: Option<(f64, f64, f64)>,
    silent_until: f64,
    outbox: VecDeque<MavMessage>,
    cycles: u64,
    watchdog_stops: u64,
    /// Where the board's clock and wheel-distance counters start from (moved by a restart).
    clock_base: f64,
    distance_base: (f64, f64),
    garbled_until: f64,
    /// The run's measures on the true plant, when asked for ([`VirtualBoard::measure`]).
    meter: Option<models::sim::RunMeter>,
}

impl VirtualBoard {
    /// A board around `plant`, sending a cycle every `1 / rate_hz` s from `now` on.
    pub fn new(plant: Plant, rate_hz: f64, now: f64) -> Self {
        VirtualBoard {
            max_wheel_speed: plant.config().kinematics.max_wheel_speed,
            plant,
            period: 1.0 / rate_hz,
            next_cycle: now,
            next_heartbeat: now,
            command: None,
            silent_until: f64::NEG_INFINITY,
            outbox: VecDeque::new(),
            cycles: 0,
            watchdog_stops: 0,
            clock_base: 0.0,
            distance_base: (0.0, 0.0),
            garbled_until: f64::NEG_INFINITY,
            meter: None,
        }
    }

    /// When the next cycle runs (its readings sent, the plant stepped by a period).
    pub fn next_cycle(&self) -> f64 {
        self.next_cycle
    }

    /// Measures the run from here on, cycle by cycle, as the closed loops do (path length,
    /// turning, clearance on the true map): for a run whose navigator is out of reach, behind
    /// a MAVLink line. The plant must be in `world`.
    pub fn measure(&mut self, world: &models::plant::world::World) {
        let radius = self.plant.config().kinematics.robot_radius;
        self.meter = Some(models::sim::RunMeter::new(
            world,
            self.plant.true_pose(),
            radius,
        ));
    }

    /// The measures taken since [`VirtualBoard::measure`].
    pub fn take_meter(&mut self) -> Option<models::sim::RunMeter> {
        self.meter.take()
    }

    /// The plant (true pose, collisions).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Cycles run so far.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// Cycles in which the watchdog held the motors.
    pub fn watchdog_stops(&self) -> u64 {
        self.watchdog_stops
    }

    /// The wheel speeds commanded now (m/s), after the watchdog.
    pub fn commanded(&self, now: f64) -> (f64, f64) {
        match self.command {
            Some((t, l, r)) if now - t <= WATCHDOG_S => (l, r),
            _ => (0.0, 0.0),
        }
    }

    /// Makes the board send nothing until `until` (a fault for tests); the plant keeps moving.
    pub fn go_silent(&mut self, until: f64) {
        self.silent_until = until;
    }

    /// Makes the board's wheel distances garbage until `until` (a fault for tests: a broken
    /// encoder line); the plant keeps moving and the other readings stay good.
    pub fn garble_wheels(&mut self, until: f64) {
        self.garbled_until = until;
    }

    /// Restarts the board at `now`, as after a brown-out (a fault for tests): its clock and
    /// its wheel-distance counters start again from zero and the last command is forgotten;
    /// the plant keeps its pose.
    pub fn restart(&mut self, now: f64) {
        self.clock_base = now;
        self.distance_base = self.plant.wheel_distances();
        self.command = None;
    }

    /// Takes a message from the robot.
    pub fn handle_message(&mut self, now: f64, msg: &MavMessage) {
        if let MavMessage::SET_ACTUATOR_CONTROL_TARGET(c) = msg {
            if c.group_mlx != 0 {
                return;
            }
            let f = |v: f32| {
                let v = v as f64;
                if v.is_finite() {
                    v.clamp(-1.0, 1.0)
                } else {
                    0.0
                }
            };
            let m = self.max_wheel_speed;
            self.command = Some((now, f(c.controls[0]) * m, f(c.controls[1]) * m));
        }
    }

    /// When `handle_timeout` should next be called.
    pub fn poll_timeout(&self) -> f64 {
        self.next_cycle.min(self.next_heartbeat)
    }

    /// The next message to send.
    pub fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.outbox.pop_front()
    }

    /// Runs the cycles due by `now`.
    pub fn handle_timeout(&mut self, now: f64) {
        let silent = now < self.silent_until;
        if now >= self.next_heartbeat {
            self.next_heartbeat += 1.0;
            if self.next_heartbeat <= now {
                self.next_heartbeat = now + 1.0;
            }
            if !silent {
                self.outbox.push_back(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode: 0,
                    mavtype: MavType::MAV_TYPE_GENERIC,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                    base_mode: MavModeFlag::empty(),
                    system_status: MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                }));
            }
        }
        // At most a few cycles catch up at once; a board that fell far behind skips ahead.
        let mut n = 0;
        while now >= self.next_cycle && n < 5 {
            self.cycle(self.next_cycle, silent);
            self.next_cycle += self.period;
            n += 1;
        }
        if now >= self.next_cycle {
            self.next_cycle = now + self.period;
        }
    }

    fn cycle(&mut self, t: f64, silent: bool) {
        let (l, r) = self.commanded(t);
        if self.command.is_some() && (l, r) == (0.0, 0.0) && self.plant.wheel_speeds().left != 0.0 {
            self.watchdog_stops += 1;
        }
        // The plant refuses only non-finite commands, which `handle_message` never stores, and
        // steps too long to check for collisions, which the configuration's bounds on the
        // robot's size and speed and on the rate rule out.
        let _ = self.plant.step(l, r, self.period);
        self.cycles += 1;
        if let Some(m) = self.meter.as_mut() {
            let p = &self.plant;
            m.step(p.map(), p.true_pose(), self.cycles, p.elapsed_s());
        }
        if silent {
            return;
        }
        let garbled = t < self.garbled_until;
        let t = t - self.clock_base;
        let ms = (t.max(0.0) * 1000.0) as u32;
        let sonar = self.plant.config().sonar.clone();
        let ranges = self.plant.sonar_ranges().to_vec();
        let min_cm = (sonar.min_range * 100.0).round() as u16;
        let max_cm = (sonar.max_range * 100.0).round() as u16;
        for (id, &r) in ranges.iter().enumerate() {
            let cm = if !r.is_finite() || r < 0.0 {
                0 // an invalid reading: below min_distance
            } else if r >= sonar.max_range {
                max_cm.saturating_add(1)
            } else {
                ((r * 100.0).round() as u16).clamp(min_cm, max_cm)
            };
            self.outbox
                .push_back(MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
                    time_boot_ms: ms,
                    min_distance: min_cm,
                    max_distance: max_cm,
                    current_distance: cm,
                    mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_ULTRASOUND,
                    id: id as u8,
                    orientation: MavSensorOrientation::MAV_SENSOR_ROTATION_NONE,
                    covariance: 0,
                    horizontal_fov: sonar.fov as f32,
                    vertical_fov: sonar.fov as f32,
                    ..Default::default()
                }));
        }
        let (dl, dr) = self.plant.wheel_distances();
        let mut distance = [0.0; 16];
        distance[0] = dl - self.distance_base.0;
        distance[1] = dr - self.distance_base.1;
        if garbled {
            // Thousands of metres, alternating in sign from cycle to cycle.
            let g = if self.cycles.is_multiple_of(2) {
                1e3
            } else {
                -1e3
            };
            distance[0] = g * (1 + self.cycles % 7) as f64;
            distance[1] = -distance[0];
        }
        self.outbox
            .push_back(MavMessage::WHEEL_DISTANCE(WHEEL_DISTANCE_DATA {
                time_usec: (t.max(0.0) * 1e6) as u64,
                distance,
                count: 2,
            }));
    }
}

/// The board's sender ids.
pub const BOARD_IDS: (u8, u8) = (SYSTEM_ID, BOARD_COMPONENT);
