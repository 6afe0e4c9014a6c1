//! The AGV plant: a differential-drive robot with wheel encoders and a sonar ring in a grid world.
//!
//! [`Plant`] is what the simulator, the plant FMU and the virtual motor-and-sonar board drive:
//! wheel speed commands and a time step go in; the true pose, the encoder distances, the sonar
//! ranges and a collision flag come out. Everything is deterministic: the same configuration
//! (seed included), map, start and sequence of calls give bit-identical results, and the whole
//! plant, or just its [`PlantState`], can be cloned, serialized and restored.
//!
//! Collisions: the robot is a disc of `robot_radius`. When a step would make it overlap a
//! blocked cell (or leave the map), the robot stops where it touches (the contact time is found
//! by bisection to about 1e-9 of the step), its wheels stop, and [`Plant::collided`] latches.
//! Later steps may drive it away again.

pub mod encoders;
pub mod kinematics;
pub mod sonar;
pub mod world;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::geom::Pose;
use crate::grid::KnownMap;
use crate::rng::Rng;
use crate::text::Num;
use encoders::{EncoderNoise, Encoders};
use kinematics::{integrate, KinematicsParams, Motion, WheelSpeeds};
use sonar::{SonarLayout, SonarNoise};
use world::{disc_collides, World};

/// What was wrong with a plant's configuration, input or state.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlantError {
    /// A configuration field has a bad value.
    #[error("invalid {field} = {}: {reason}", Num(*.value))]
    InvalidParam {
        /// Dotted path of the field, e.g. `kinematics.wheel_base`.
        field: &'static str,
        /// The value given.
        value: f64,
        /// What the value must be.
        reason: &'static str,
    },
    /// An input to [`Plant::step`] or [`Plant::new`] is not usable.
    #[error("invalid {what} = {}: {reason}", Num(*.value))]
    InvalidInput {
        /// Which input, e.g. `dt`.
        what: &'static str,
        /// The value given.
        value: f64,
        /// What the value must be.
        reason: &'static str,
    },
    /// The start pose overlaps an obstacle or lies outside the map.
    #[error(
        "start pose ({}, {}) collides with an obstacle or the map edge, for a robot of \
         radius {} m",
        Num(*.x),
        Num(*.y),
        Num(*.radius)
    )]
    StartCollides {
        /// Start x, m.
        x: f64,
        /// Start y, m.
        y: f64,
        /// The robot's radius, m (`kinematics.robot_radius`).
        radius: f64,
    },
    /// A state to restore does not fit this plant.
    #[error("state does not fit this plant: {0}")]
    StateMismatch(String),
}

impl PlantError {
    pub(crate) fn param(field: &'static str, value: f64, reason: &'static str) -> Self {
        PlantError::InvalidParam {
            field,
            value,
            reason,
        }
    }
}

/// Sensor error models and their seed; everything off (exact sensors) by default.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseParams {
    /// Seed of all sensor noise (default 0); encoders and sonars draw from separate streams.
    pub seed: u64,
    /// Wheel encoder errors (default: none).
    pub encoder: EncoderNoise,
    /// Sonar faults (default: none).
    pub sonar: SonarNoise,
}

impl NoiseParams {
    /// The sensor errors of a typical AGV (`robot sim --noise`, the plant FMU's `noise`), with
    /// `seed`: encoders 0.002 m/√m of noise, scale errors +0.3 % left and −0.2 % right, 0.05
    /// slips a metre of up to 1 cm; sonars 2 cm of range noise, 1 % dropouts and 1 % lost
    /// echoes.
    pub fn typical(seed: u64) -> NoiseParams {
        NoiseParams {
            seed,
            encoder: EncoderNoise {
                noise_per_sqrt_m: 0.002,
                left_scale_error: 0.003,
                right_scale_error: -0.002,
                slip_rate_per_m: 0.05,
                slip_max: 0.01,
            },
            sonar: SonarNoise {
                range_std: 0.02,
                dropout_probability: 0.01,
                no_echo_probability: 0.01,
            },
        }
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), PlantError> {
        self.encoder.validate()?;
        self.sonar.validate()
    }
}

/// Everything that configures a plant.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Base geometry and limits.
    pub kinematics: KinematicsParams,
    /// Sonar ring layout and beam.
    pub sonar: SonarLayout,
    /// Sensor error models and seed.
    pub noise: NoiseParams,
}

impl PlantConfig {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), PlantError> {
        self.kinematics.validate()?;
        self.sonar.validate()?;
        self.noise.validate()
    }
}

/// Offset between the encoder and sonar noise seeds, so the two streams are independent.
const SONAR_SEED_OFFSET: u64 = 0x50_4E_41_52_00_00_00_01;

/// The changing part of a plant: what an FMU snapshots and restores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantState {
    pose: Pose,
    speeds: WheelSpeeds,
    encoders: Encoders,
    sonar_rng: Rng,
    /// Kept as bit patterns when serialized, so that NaN dropouts survive any format.
    #[serde(with = "f64_bits")]
    ranges: Vec<f64>,
    ranges_fresh: bool,
    collided: bool,
    contact: bool,
    elapsed_s: f64,
}

/// Serializes a `Vec<f64>` as the values' IEEE-754 bit patterns.
mod f64_bits {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|x| x.to_bits())
            .collect::<Vec<u64>>()
            .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<u64>::deserialize(d)?
            .into_iter()
            .map(f64::from_bits)
            .collect())
    }
}

/// The fastest wheel rim speed a configuration may give, m/s: far above any AGV, and low enough
/// that the plant's collision checks (one every quarter radius of travel) stay few a step.
pub const MAX_WHEEL_SPEED: f64 = 10.0;
/// The longest sonar range a configuration may give, m: far above any ultrasonic sonar, and
/// low enough that a reading's cone and the plant's ray march stay small.
pub const MAX_SONAR_RANGE: f64 = 50.0;
/// The largest wheel base and robot radius a configuration may give, m: far above any AGV (a
/// wheel base of 1e300 m made a robot that could not turn, and drove on until trapped).
pub const MAX_ROBOT_SIZE: f64 = 10.0;
/// The smallest wheel base and robot radius a configuration may give, m: far below any AGV,
/// and large enough that the plant's collision checks (one every quarter radius of travel) stay
/// few a step. A radius of 1e-9 m made every step of the plant too long to check: the
/// simulated robot never moved.
pub const MIN_ROBOT_SIZE: f64 = 0.01;

/// The most collision checks one [`Plant::step`] takes (about a second of computing): a longer
/// step is refused before it moves the plant.
pub const MAX_COLLISION_CHECKS: usize = 1_000_000;

/// The simulated AGV in its world.
///
/// Deserializing checks the configuration, the map placement and the state as [`Plant::new`]
/// and [`Plant::restore`] do, so a corrupt snapshot is an error rather than a broken plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PlantParts")]
pub struct Plant {
    config: PlantConfig,
    map: KnownMap,
    state: PlantState,
}

/// A plant as read, before its checks.
#[derive(Deserialize)]
struct PlantParts {
    config: PlantConfig,
    map: KnownMap,
    state: PlantState,
}

impl TryFrom<PlantParts> for Plant {
    type Error = PlantError;

    fn try_from(parts: PlantParts) -> Result<Plant, PlantError> {
        let start = parts.state.pose;
        let mut plant = Plant::new(parts.config, &parts.map, start)?;
        plant.restore(parts.state)?;
        Ok(plant)
    }
}

impl Plant {
    /// A plant at rest at `start` in `map`; fails on a bad configuration, a map placement that is
    /// not finite, or a start pose that is not finite or collides.
    pub fn new(config: PlantConfig, map: &KnownMap, start: Pose) -> Result<Plant, PlantError> {
        config.validate()?;
        for (what, v) in [
            ("start.x", start.x),
            ("start.y", start.y),
            ("start.theta", start.theta),
        ] {
            if !v.is_finite() {
                return Err(PlantError::InvalidInput {
                    what,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        let pl = map.placement;
        for (what, v, ok) in [
            (
                "map.cell_size",
                pl.cell_size,
                pl.cell_size.is_finite() && pl.cell_size > 0.0,
            ),
            ("map.origin_x", pl.origin_x, pl.origin_x.is_finite()),
            ("map.origin_y", pl.origin_y, pl.origin_y.is_finite()),
        ] {
            if !ok {
                return Err(PlantError::InvalidInput {
                    what,
                    value: v,
                    reason: "must be finite (and the cell size positive)",
                });
            }
        }
        if disc_collides(map, start.x, start.y, config.kinematics.robot_radius) {
            return Err(PlantError::StartCollides {
                x: start.x,
                y: start.y,
                radius: config.kinematics.robot_radius,
            });
        }
        let seed = config.noise.seed;
        let n = config.sonar.mounts.len();
        Ok(Plant {
            state: PlantState {
                pose: Pose::new(start.x, start.y, crate::geom::wrap_angle(start.theta)),
                speeds: WheelSpeeds::default(),
                encoders: Encoders::new(seed),
                sonar_rng: Rng::new(seed.wrapping_add(SONAR_SEED_OFFSET)),
                ranges: vec![0.0; n],
                ranges_fresh: false,
                collided: false,
                contact: false,
                elapsed_s: 0.0,
            },
            config,
            map: map.clone(),
        })
    }

    /// A plant at rest at the world's start pose.
    pub fn in_world(config: PlantConfig, world: &World) -> Result<Plant, PlantError> {
        Plant::new(config, &world.map, world.start)
    }

    /// Advances the plant by `dt` seconds with wheel speed commands in m/s (clamped to
    /// ±`max_wheel_speed`, reached at the acceleration limit). Fails, changing nothing, when
    /// `dt` is negative or not finite or a command is not finite.
    pub fn step(&mut self, left_cmd: f64, right_cmd: f64, dt: f64) -> Result<(), PlantError> {
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(PlantError::InvalidInput {
                what: "dt",
                value: dt,
                reason: "must be finite and not negative",
            });
        }
        for (what, v) in [("left_cmd", left_cmd), ("right_cmd", right_cmd)] {
            if !v.is_finite() {
                return Err(PlantError::InvalidInput {
                    what,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        let k = &self.config.kinematics;
        let cmd = WheelSpeeds::new(left_cmd, right_cmd);
        let (pose, speeds) = (self.state.pose, self.state.speeds);
        let at = |t: f64| integrate(k, pose, speeds, cmd, t);
        let hits = |m: &Motion| disc_collides(&self.map, m.pose.x, m.pose.y, k.robot_radius);
        // Check the path at intervals of at most a quarter radius of travel, so that no obstacle
        // is jumped over even with long steps; one check for ordinary steps. A wheel ramps from
        // its speed to its command (clamped to the top speed), so neither is exceeded: a parked
        // robot's long step takes one check (counted at the top speed, a day was refused).
        let vmax = k.max_wheel_speed;
        let top_speed = cmd
            .left
            .abs()
            .min(vmax)
            .max(cmd.right.abs().min(vmax))
            .max(speeds.left.abs())
            .max(speeds.right.abs());
        let n_checks = ((top_speed * dt) / (0.25 * k.robot_radius)).ceil().max(1.0);
        if n_checks > MAX_COLLISION_CHECKS as f64 {
            return Err(PlantError::InvalidInput {
                what: "dt",
                value: dt,
                // The count is MAX_COLLISION_CHECKS (a test checks they agree).
                reason: "too long: more than 1000000 collision checks, one every quarter robot \
                         radius of travel at the wheels' speed; take shorter steps",
            });
        }
        let n_checks = n_checks as usize;
        let mut motion = at(dt);
        let mut contact = false;
        let mut t_free = 0.0;
        for i in 1..=n_checks {
            let t = if i == n_checks {
                dt
            } else {
                dt * i as f64 / n_checks as f64
            };
            let m = if i == n_checks { motion } else { at(t) };
            if hits(&m) {
                let mut t_hit = t;
                for _ in 0..40 {
                    let mid = 0.5 * (t_free + t_hit);
                    if hits(&at(mid)) {
                        t_hit = mid;
                    } else {
                        t_free = mid;
                    }
                }
                motion = at(t_free);
                motion.speeds = WheelSpeeds::default();
                contact = true;
                break;
            }
            t_free = t;
        }
        let st = &mut self.state;
        st.encoders.advance(
            &self.config.noise.encoder,
            motion.left_travel,
            motion.right_travel,
        );
        st.pose = motion.pose;
        st.speeds = motion.speeds;
        st.contact = contact;
        st.collided |= contact;
        st.elapsed_s += dt;
        st.ranges_fresh = false;
        Ok(())
    }

    /// The sonar readings at the current pose, one per mount, in metres: `max_range` = no echo,
    /// NaN = dropout. They are measured (and their noise drawn) on the first call after a step
    /// or restore; later calls return the same values.
    pub fn sonar_ranges(&mut self) -> &[f64] {
        let st = &mut self.state;
        if !st.ranges_fresh {
            self.config
                .sonar
                .measure(&self.map, st.pose, &mut st.ranges);
            self.config
                .noise
                .sonar
                .apply(&self.config.sonar, &mut st.sonar_rng, &mut st.ranges);
            st.ranges_fresh = true;
        }
        &st.ranges
    }

    /// The true pose (θ in (−π, π]).
    pub fn true_pose(&self) -> Pose {
        self.state.pose
    }

    /// The actual wheel rim speeds, m/s.
    pub fn wheel_speeds(&self) -> WheelSpeeds {
        self.state.speeds
    }

    /// Cumulative (left, right) encoder distances, m, forward positive, with encoder noise.
    pub fn wheel_distances(&self) -> (f64, f64) {
        self.state.encoders.distances()
    }

    /// Cumulative (left, right) distances the wheels really rolled, m.
    pub fn true_wheel_distances(&self) -> (f64, f64) {
        self.state.encoders.true_distances()
    }

    /// True once the robot has hit an obstacle at any time since it started.
    pub fn collided(&self) -> bool {
        self.state.collided
    }

    /// True when the last step ended with the robot stopped against an obstacle.
    pub fn in_contact(&self) -> bool {
        self.state.contact
    }

    /// Sum of all step lengths so far, s.
    pub fn elapsed_s(&self) -> f64 {
        self.state.elapsed_s
    }

    /// The configuration.
    pub fn config(&self) -> &PlantConfig {
        &self.config
    }

    /// The world map.
    pub fn map(&self) -> &KnownMap {
        &self.map
    }

    /// The changing state, to snapshot.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// Restores a snapshot taken from a plant with the same configuration; after it the plant
    /// continues exactly as the snapshotted one did.
    pub fn restore(&mut self, state: PlantState) -> Result<(), PlantError> {
        if state.ranges.len() != self.config.sonar.mounts.len() {
            return Err(PlantError::StateMismatch(format!(
                "{} sonar readings for {} sonars",
                state.ranges.len(),
                self.config.sonar.mounts.len()
            )));
        }
        if !state.pose.is_finite() || !state.elapsed_s.is_finite() {
            return Err(PlantError::StateMismatch("pose or time not finite".into()));
        }
        self.state = state;
        Ok(())
    }
}
