//! A simulated run through the robot's runtime: the vehicle core and the virtual board joined by
//! the MAVLink codec in virtual time ([`Loopback`]), with a ground station that sends
//! heartbeats, sets GUIDED, arms and sends the world's goal, exactly as an operator would.
//!
//! This is `robot sim`'s default loop. Unlike the core loop ([`models::sim::run`]), the
//! navigator here sees what the real AGV sees: ranges in whole centimetres from
//! DISTANCE_SENSOR, wheel distances as f32 from WHEEL_DISTANCE, a goal as f32 in NED, and steps
//! paced by the board's cycles. Virtual time makes it deterministic and as fast as the code.

use crate::board::VirtualBoard;
use crate::gcs::{command, heartbeat, position_target};
use crate::loopback::Loopback;
use crate::params::RuntimeParams;
use crate::vehicle::Vehicle;
use mavlink::dialects::common::MavCmd;
use models::config::Config;
use models::navigator::{NavState, Navigator};
use models::plant::world::World;
use models::plant::{Plant, PlantConfig};
use models::sim::{run_time_limit, RunMeter, SimError, SimOutcome, StepRecord};

/// When the ground station takes over: the board has sent a few cycles by then, so arming is
/// accepted (the robot refuses to arm before the board's first readings).
const GROUND_START_S: f64 = 0.2;

/// Runs `world` through the runtime: the goal is sent at [`GROUND_START_S`] and the run ends
/// when the goal is reached, the navigator reports a trap, the robot collides, or `time_limit_s`
/// (default: the world's) has passed since the goal was sent. With a `speed_limit` (m/s), the
/// ground station sends it as a DO_CHANGE_SPEED after the goal (an f32, as MAVLink carries it).
/// Times in the outcome and in the step records count from the goal. `on_step` sees every
/// control step the navigator drove.
pub fn run(
    world: &World,
    cfg: &Config,
    rt: &RuntimeParams,
    plant_config: &PlantConfig,
    (time_limit_s, speed_limit): (Option<f64>, Option<f64>),
    mut on_step: impl FnMut(&StepRecord<'_>),
) -> Result<(SimOutcome, Navigator), SimError> {
    let limit = run_time_limit(world, time_limit_s)?;
    let (gx, gy) = world.goal;
    let rt = RuntimeParams {
        start: [world.start.x, world.start.y, world.start.theta],
        ..rt.clone()
    };
    let plant =
        Plant::in_world(plant_config.clone(), world).map_err(|e| SimError::Plant(e.to_string()))?;
    let vehicle = Vehicle::new(cfg.clone(), rt.clone(), 0.0).map_err(SimError::Navigator)?;
    let board = VirtualBoard::new(plant, rt.control_rate_hz, 0.0);
    let mut lb = Loopback::new(vehicle, board, 0.0);
    lb.run_until(GROUND_START_S, |_| false);
    // The goal goes out just after a board cycle, so that the steps after it come a whole
    // period apart from it (t = 0.02, 0.04, … at 50 Hz), as in the core loop.
    let t_goal = lb.board.next_cycle();
    lb.run_until(t_goal, |_| false);
    let t0 = lb.now;
    lb.send_ground(&heartbeat());
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0));
    lb.send_ground(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    lb.send_ground(&position_target(gx, gy));
    if lb.vehicle.goal().is_none() || !lb.vehicle.armed() {
        return Err(SimError::Params(
            "the robot did not take the goal (not armed in GUIDED)".into(),
        ));
    }
    if let Some(v) = speed_limit {
        lb.send_ground(&command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, 1.0, v as f32));
        if lb.vehicle.navigator().speed_limit().is_none() {
            return Err(SimError::Params(format!(
                "the robot refused the speed limit {} m/s",
                models::text::Num(v)
            )));
        }
    }
    let mut meter = RunMeter::new(
        world,
        lb.board.plant().true_pose(),
        plant_config.kinematics.robot_radius,
    );
    let steps0 = lb.vehicle.stats().steps;
    let mut seen = steps0;
    let mut over = false;
    // As many steps as the core loop makes in the time limit: the board's cycles, times that
    // sum its period, need not land on t0 + limit itself (the last step of a 2 s run at 50 Hz
    // came just after it and was not made). Time still ends a run whose steps stall (a
    // failsafe), a period after the limit.
    let dt = 1.0 / rt.control_rate_hz;
    let max_steps = (limit / dt).ceil() as u64;
    let end = t0 + limit + dt;
    let mut stop = |lb: &Loopback| {
        let steps = lb.vehicle.stats().steps;
        if steps != seen {
            seen = steps;
            if let Some(nav) = lb.vehicle.last_nav() {
                let now = lb.board.plant().true_pose();
                // Virtual time sums the board's periods; whole microseconds read cleanly.
                let t = ((lb.now - t0) * 1e6).round() / 1e6;
                meter.step(&world.map, now, steps - steps0, t);
                on_step(&StepRecord {
                    t,
                    true_pose: now,
                    believed_pose: lb.vehicle.pose(),
                    nav: *nav,
                    ranges: lb.vehicle.ranges(),
                    navigator: lb.vehicle.navigator(),
                });
                over = meter.end_step(lb.board.plant().collided(), nav.state)
                    || steps - steps0 >= max_steps;
            }
        }
        over || lb.board.plant().collided()
    };
    // A ground heartbeat every second, as a ground station sends them.
    while lb.now < end && !stop(&lb) {
        let t = (lb.now + 1.0).min(end);
        lb.run_until(t, &mut stop);
        lb.send_ground(&heartbeat());
    }
    if lb.board.plant().collided() && !meter.outcome().collided {
        meter.end_step(true, NavState::Navigating);
    }
    let out = meter.finish(lb.board.plant().true_pose(), lb.vehicle.pose(), world.goal);
    Ok((out, lb.vehicle.navigator().clone()))
}
