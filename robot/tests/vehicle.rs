//! The vehicle core in virtual time, coupled to the virtual board through the MAVLink codec:
//! goals, missions, commands, failsafes, traps, garbage on the line, ground and board messages
//! with wild fields, a board restart, and the same wheel commands as the navigator fed the same
//! readings directly.

use mavlink::dialects::common::*;
use models::config::{Config, PlannerKind};
use models::navigator::{NavInputs, Navigator};
use models::odometry::Odometry;
use models::plant::world::World;
use models::plant::Plant;
use robot::board::VirtualBoard;
use robot::codec::Decoder;
use robot::frames::enu_to_ned;
use robot::gcs::{
    command, heartbeat, mission_count, param_request_list, param_request_read, param_set,
    position_target, waypoint,
};
use robot::loopback::Loopback;
use robot::params::RuntimeParams;
use robot::vehicle::{MissionItem, Mode, Vehicle};

fn setup(world: &str, cfg: Config) -> (Loopback, World) {
    let w = World::builtin(world, 1).expect("world");
    let rt = RuntimeParams {
        start: [w.start.x, w.start.y, w.start.theta],
        ..RuntimeParams::default()
    };
    let plant = Plant::in_world(models::sim::plant_for(&cfg), &w).expect("plant");
    let v = Vehicle::new(cfg, rt, 0.0).expect("vehicle");
    let b = VirtualBoard::new(plant, 50.0, 0.0);
    (Loopback::new(v, b, 0.0), w)
}

/// The STATUSTEXTs the ground has received, chunks joined again as a ground station does.
fn texts(lb: &Loopback) -> Vec<String> {
    let mut joiner = robot::gcs::TextJoiner::default();
    lb.ground_rx
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::STATUSTEXT(t) => joiner.push(t),
            _ => None,
        })
        .collect()
}

/// The last message named `name` (as MAVLink names it) that the robot sent the ground.
fn last_named<'a>(lb: &'a Loopback, name: &str) -> Option<&'a MavMessage> {
    use mavlink::Message;
    lb.ground_rx
        .iter()
        .rev()
        .map(|(_, m)| m)
        .find(|m| m.message_name() == name)
}

fn acks(lb: &Loopback) -> Vec<(MavCmd, MavResult)> {
    lb.ground_rx
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
            _ => None,
        })
        .collect()
}

fn has_text(lb: &Loopback, s: &str) -> bool {
    texts(lb).iter().any(|t| t.contains(s))
}

/// Whether the last `n` wheel commands were all zero.
fn stopped_lately(lb: &Loopback, n: usize) -> bool {
    lb.commands
        .iter()
        .rev()
        .take(n)
        .all(|c| c.1 == 0.0 && c.2 == 0.0)
}

/// Whether one of the last `n` wheel commands turned a wheel.
fn moving_lately(lb: &Loopback, n: usize) -> bool {
    lb.commands
        .iter()
        .rev()
        .take(n)
        .any(|c| c.1 != 0.0 || c.2 != 0.0)
}

/// Whether every wheel command so far was finite and within ±1.
fn commands_in_range(lb: &Loopback) -> bool {
    lb.commands
        .iter()
        .all(|c| c.1.is_finite() && c.2.is_finite() && c.1.abs() <= 1.0 && c.2.abs() <= 1.0)
}

/// Runs until `until` in steps of `dt`, calling `inject` before each step, with a ground
/// heartbeat at each whole second.
fn run_injecting(lb: &mut Loopback, until: f64, dt: f64, mut inject: impl FnMut(&mut Loopback)) {
    while lb.now < until {
        inject(lb);
        let t = lb.now + dt;
        lb.run_until(t, |_| false);
        if lb.now.fract() < dt {
            lb.send_ground(&heartbeat());
        }
    }
}

/// Board up, then GUIDED, armed, goal sent; a ground heartbeat every second while running.
fn guided_to(lb: &mut Loopback, goal: (f64, f64)) {
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0));
    lb.send_ground(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    lb.send_ground(&position_target(goal.0, goal.1));
}

/// Mission item `seq`: a waypoint at world point (x, y), in LOCAL_NED.
fn at(seq: u16, (x, y): (f64, f64)) -> MavMessage {
    let (n, e) = enu_to_ned(x, y);
    let (n, e) = ((n * 1e4).round() as i32, (e * 1e4).round() as i32);
    MavMessage::MISSION_ITEM_INT(waypoint(seq, MavFrame::MAV_FRAME_LOCAL_NED, n, e))
}

/// Armed, then AUTO: the uploaded mission starts.
fn arm_and_auto(lb: &mut Loopback) {
    lb.send_ground(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 10.0));
}

/// The robot driving to the `paper` world's goal in GUIDED for `secs` seconds, with ground
/// heartbeats; asserts that it moves.
fn driving_in_paper(secs: f64) -> (Loopback, World) {
    let (mut lb, w) = setup("paper", Config::default());
    guided_to(&mut lb, w.goal);
    run_with_heartbeats(&mut lb, secs, |_| false);
    assert!(moving_lately(&lb, 10), "driving after {secs} s");
    (lb, w)
}

fn run_with_heartbeats(lb: &mut Loopback, until: f64, stop: impl Fn(&Loopback) -> bool) {
    while lb.now < until && !stop(lb) {
        let t = (lb.now + 1.0).min(until);
        lb.run_until(t, &stop);
        lb.send_ground(&heartbeat());
    }
}

#[test]
fn guided_goal_in_the_paper_world_is_reached() {
    let (mut lb, w) = setup("paper", Config::default());
    guided_to(&mut lb, w.goal);
    assert_eq!(
        acks(&lb),
        vec![
            (MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
            (
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                MavResult::MAV_RESULT_ACCEPTED
            )
        ]
    );
    assert_eq!(lb.vehicle.mode(), Mode::Guided);
    let g = lb.vehicle.goal().expect("a goal");
    assert!((g.0 - w.goal.0).abs() < 1e-5 && (g.1 - w.goal.1).abs() < 1e-5);
    run_with_heartbeats(&mut lb, 120.0, |lb| has_text(lb, "goal reached"));
    assert!(has_text(&lb, "goal reached"), "texts: {:?}", texts(&lb));
    let p = lb.board.plant().true_pose();
    let d = p.distance_to(w.goal.0, w.goal.1);
    assert!(d < 0.5, "true pose {p:?} is {d} m from the goal");
    assert!(!lb.board.plant().collided());
    // Telemetry went out at its rates.
    let count = |f: fn(&MavMessage) -> bool| lb.ground_rx.iter().filter(|(_, m)| f(m)).count();
    let secs = lb.now.floor() as usize;
    assert!(count(|m| matches!(m, MavMessage::HEARTBEAT(_))) >= secs);
    assert!(count(|m| matches!(m, MavMessage::SYS_STATUS(_))) >= secs);
    assert!(count(|m| matches!(m, MavMessage::MISSION_CURRENT(_))) >= secs);
    assert!(count(|m| matches!(m, MavMessage::LOCAL_POSITION_NED(_))) >= 3 * secs);
    assert!(count(|m| matches!(m, MavMessage::ATTITUDE(_))) >= 3 * secs);
    assert!(count(|m| matches!(m, MavMessage::NAV_CONTROLLER_OUTPUT(_))) >= 3 * secs);
    assert!(count(|m| matches!(m, MavMessage::GLOBAL_POSITION_INT(_))) >= 3 * secs);
    // Stopped at the goal, the last LOCAL_POSITION_NED is the believed pose in NED.
    lb.run_until(lb.now + 1.0, |_| false);
    let Some(MavMessage::LOCAL_POSITION_NED(lp)) = last_named(&lb, "LOCAL_POSITION_NED") else {
        panic!("no LOCAL_POSITION_NED");
    };
    let b = lb.vehicle.pose();
    assert!((lp.x as f64 - b.y).abs() < 0.05 && (lp.y as f64 - b.x).abs() < 0.05);
    // And in latitude and longitude from the origin (0°, 0°), with the heading, for a ground
    // station's map.
    let Some(MavMessage::GLOBAL_POSITION_INT(gp)) = last_named(&lb, "GLOBAL_POSITION_INT") else {
        panic!("no GLOBAL_POSITION_INT");
    };
    let origin = robot::frames::GeoOrigin {
        lat_deg: 0.0,
        lon_deg: 0.0,
    };
    let (x, y) = origin.to_world(f64::from(gp.lat) * 1e-7, f64::from(gp.lon) * 1e-7);
    assert!((x - b.x).abs() < 0.05 && (y - b.y).abs() < 0.05, "{gp:?}");
    let yaw = (90.0 - b.theta.to_degrees()).rem_euclid(360.0);
    let off = (f64::from(gp.hdg) / 100.0 - yaw + 540.0).rem_euclid(360.0) - 180.0;
    assert!(off.abs() < 1.0, "{gp:?} against {yaw}");
    // No wheel command left the control range.
    assert!(commands_in_range(&lb));
    // The same goal sent again (its "goal reached" lost, say) is answered with the text again.
    let reached = |lb: &Loopback| texts(lb).iter().filter(|t| *t == "goal reached").count();
    assert_eq!(reached(&lb), 1);
    lb.send_ground(&position_target(w.goal.0, w.goal.1));
    lb.run_until(lb.now + 0.5, |_| false);
    assert_eq!(reached(&lb), 2, "texts: {:?}", texts(&lb));
}

#[test]
fn return_to_launch_drives_back_to_the_start_and_stops_there() {
    // 15 s toward the paper world's goal, then RTL by command (as a ground station's "return"
    // button sends it); the ground goes silent on the way home, which RTL does not stop for.
    let (mut lb, w) = driving_in_paper(15.0);
    let away = lb
        .board
        .plant()
        .true_pose()
        .distance_to(w.start.x, w.start.y);
    assert!(away > 2.0, "only {away} m from the start");
    lb.send_ground(&command(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0));
    assert_eq!(
        acks(&lb).last(),
        Some(&(
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            MavResult::MAV_RESULT_ACCEPTED
        ))
    );
    assert_eq!(lb.vehicle.mode(), Mode::Rtl);
    assert_eq!(lb.vehicle.goal(), Some((w.start.x, w.start.y)));
    let t = lb.now;
    lb.run_until(t + 120.0, |lb| has_text(lb, "home reached"));
    assert!(has_text(&lb, "home reached"), "texts: {:?}", texts(&lb));
    assert!(lb.now - t > 10.0, "the ground link was lost on the way");
    let p = lb.board.plant().true_pose();
    let d = p.distance_to(w.start.x, w.start.y);
    assert!(d < 0.5, "true pose {p:?} is {d} m from the start");
    assert!(!lb.board.plant().collided());
    // It stays in RTL, stopped at home, and its heartbeat says RTL (ArduPilot Rover's 11).
    lb.run_until(lb.now + 2.0, |_| false);
    assert_eq!(lb.vehicle.mode(), Mode::Rtl);
    assert!(stopped_lately(&lb, 20));
    let last_mode = lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
        MavMessage::HEARTBEAT(h) => Some(h.custom_mode),
        _ => None,
    });
    assert_eq!(last_mode, Some(11));
    // Asked again (by mode this time), it says so again.
    let home = |lb: &Loopback| texts(lb).iter().filter(|t| *t == "home reached").count();
    assert_eq!(home(&lb), 1);
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 11.0));
    lb.run_until(lb.now + 0.5, |_| false);
    assert_eq!(home(&lb), 2, "texts: {:?}", texts(&lb));
}

#[test]
fn a_change_of_speed_caps_the_robot_until_it_is_lifted() {
    // A ground station's DO_CHANGE_SPEED (MAVProxy's `setspeed`, a "change speed" action): the
    // robot drives on at the speed given, in GUIDED as in any mode, until the cap is lifted.
    let (mut lb, w) = driving_in_paper(6.0);
    let speed = |lb: &mut Loopback, secs: f64| {
        let (p0, t0) = (lb.board.plant().true_pose(), lb.now);
        run_with_heartbeats(lb, t0 + secs, |_| false);
        let p1 = lb.board.plant().true_pose();
        p1.distance_to(p0.x, p0.y) / (lb.now - t0)
    };
    let free = speed(&mut lb, 2.0);
    assert!(free > 0.25, "{free} m/s before the change");
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, 1.0, 0.15));
    let change = (
        MavCmd::MAV_CMD_DO_CHANGE_SPEED,
        MavResult::MAV_RESULT_ACCEPTED,
    );
    assert_eq!(acks(&lb).last(), Some(&change));
    assert!(has_text(&lb, "speed limit 0.15 m/s"), "{:?}", texts(&lb));
    assert_eq!(lb.vehicle.navigator().speed_limit(), Some(0.15f32 as f64));
    // Slowed within a second, then no faster than the cap.
    let t = lb.now + 1.0;
    run_with_heartbeats(&mut lb, t, |_| false);
    let capped = speed(&mut lb, 4.0);
    assert!(
        capped > 0.05 && capped <= 0.15 + 1e-3,
        "{capped} m/s capped"
    );
    // −1 keeps it; a speed of another kind, zero, negative or NaN is denied and keeps it too.
    for (kind, v, result) in [
        (1.0, -1.0, MavResult::MAV_RESULT_ACCEPTED),
        (2.0, 0.3, MavResult::MAV_RESULT_DENIED),
        (1.0, 0.0, MavResult::MAV_RESULT_DENIED),
        (0.0, -0.5, MavResult::MAV_RESULT_DENIED),
        (1.0, f32::NAN, MavResult::MAV_RESULT_DENIED),
    ] {
        lb.send_ground(&command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, kind, v));
        assert_eq!(
            acks(&lb).last(),
            Some(&(MavCmd::MAV_CMD_DO_CHANGE_SPEED, result)),
            "type {kind}, speed {v}"
        );
        assert_eq!(lb.vehicle.navigator().speed_limit(), Some(0.15f32 as f64));
    }
    // −2 lifts it: the robot's own speed again, and the goal is reached.
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, 1.0, -2.0));
    assert_eq!(acks(&lb).last(), Some(&change));
    assert!(has_text(&lb, "speed limit lifted"), "{:?}", texts(&lb));
    assert_eq!(lb.vehicle.navigator().speed_limit(), None);
    let t = lb.now + 1.0;
    run_with_heartbeats(&mut lb, t, |_| false);
    let lifted = speed(&mut lb, 2.0);
    assert!(lifted > 0.2, "{lifted} m/s after the cap was lifted");
    let t = lb.now + 120.0;
    run_with_heartbeats(&mut lb, t, |lb| has_text(lb, "goal reached"));
    let p = lb.board.plant().true_pose();
    assert!(p.distance_to(w.goal.0, w.goal.1) < 0.5, "{p:?}");
    assert!(!lb.board.plant().collided());
}

#[test]
fn pause_holds_the_robot_and_continue_goes_on_with_the_goal() {
    // DO_PAUSE_CONTINUE: a pause holds the robot where it is and keeps what it was doing; a
    // continue takes it up again. Nothing paused, nothing to go on with.
    let (mut lb, w) = driving_in_paper(5.0);
    let pause = |lb: &mut Loopback, what: f32| {
        lb.send_ground(&command(MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, what, 0.0));
        match acks(lb).last() {
            Some(&(MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, r)) => r,
            other => panic!("no answer: {other:?}"),
        }
    };
    use MavResult::*;
    let goal = lb.vehicle.goal();
    assert_eq!(pause(&mut lb, 0.0), MAV_RESULT_ACCEPTED);
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    assert!(
        has_text(&lb, "paused: holding (GUIDED paused)"),
        "{:?}",
        texts(&lb)
    );
    // A second pause changes nothing.
    assert_eq!(pause(&mut lb, 0.0), MAV_RESULT_ACCEPTED);
    let t = lb.now + 3.0;
    run_with_heartbeats(&mut lb, t, |_| false);
    assert!(stopped_lately(&lb, 50), "holding while paused");
    let held = lb.board.plant().true_pose();
    assert_eq!(pause(&mut lb, 1.0), MAV_RESULT_ACCEPTED);
    assert_eq!(lb.vehicle.mode(), Mode::Guided);
    assert_eq!(lb.vehicle.goal(), goal);
    assert!(
        has_text(&lb, "continuing: GUIDED resumed"),
        "{:?}",
        texts(&lb)
    );
    // Nothing is paused now.
    assert_eq!(pause(&mut lb, 1.0), MAV_RESULT_DENIED);
    assert_eq!(pause(&mut lb, 2.0), MAV_RESULT_DENIED);
    let t = lb.now + 120.0;
    run_with_heartbeats(&mut lb, t, |lb| has_text(lb, "goal reached"));
    let p = lb.board.plant().true_pose();
    assert!(p.distance_to(w.goal.0, w.goal.1) < 0.5, "{p:?}");
    assert!(
        p.distance_to(held.x, held.y) > 1.0,
        "it went on from {held:?}"
    );
    // A mode set while paused forgets the pause: a continue then does not undo it.
    let (mut lb, _) = driving_in_paper(3.0);
    assert_eq!(pause(&mut lb, 0.0), MAV_RESULT_ACCEPTED);
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 4.0));
    assert_eq!(pause(&mut lb, 1.0), MAV_RESULT_DENIED);
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    // MANUAL has nothing to pause.
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 0.0));
    assert_eq!(lb.vehicle.mode(), Mode::Manual);
    assert_eq!(pause(&mut lb, 0.0), MAV_RESULT_DENIED);
}

#[test]
fn guided_set_again_starts_stopped_until_a_new_target_comes() {
    // ArduPilot Rover's GUIDED holds position until it gets a target: GUIDED set again after
    // a HOLD does not drive off to the goal from before. GUIDED set while in GUIDED changes
    // nothing (a station that repeats its command).
    let (mut lb, w) = driving_in_paper(3.0);
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0));
    assert!(lb.vehicle.goal().is_some(), "GUIDED again while in GUIDED");
    let t = lb.now + 1.0;
    run_with_heartbeats(&mut lb, t, |_| false);
    assert!(moving_lately(&lb, 10));
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 4.0));
    let t = lb.now + 2.0;
    run_with_heartbeats(&mut lb, t, |_| false);
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0));
    assert_eq!(lb.vehicle.mode(), Mode::Guided);
    assert_eq!(lb.vehicle.goal(), None);
    let held = lb.board.plant().true_pose();
    let t = lb.now + 5.0;
    run_with_heartbeats(&mut lb, t, |_| false);
    assert!(stopped_lately(&lb, 200), "GUIDED without a target holds");
    let p = lb.board.plant().true_pose();
    assert!(p.distance_to(held.x, held.y) < 0.05, "{p:?} from {held:?}");
    // A target then drives it as usual.
    lb.send_ground(&position_target(w.goal.0, w.goal.1));
    assert!(lb.vehicle.goal().is_some());
    let t = lb.now + 2.0;
    run_with_heartbeats(&mut lb, t, |_| false);
    assert!(moving_lately(&lb, 10), "driving to the new target");
}

/// The last HOME_POSITION the robot sent, as world (east, north).
fn last_home(lb: &Loopback) -> Option<(f64, f64)> {
    lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
        MavMessage::HOME_POSITION(h) => Some((f64::from(h.y), f64::from(h.x))),
        _ => None,
    })
}

#[test]
fn set_home_moves_where_rtl_goes_and_what_home_position_says() {
    let (mut lb, w) = driving_in_paper(8.0);
    // Home where the robot is now.
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_HOME, 1.0, 0.0));
    let here = lb.vehicle.pose();
    let h = last_home(&lb).expect("a HOME_POSITION");
    assert!(
        (h.0 - here.x).abs() < 1e-5 && (h.1 - here.y).abs() < 1e-5,
        "{h:?}"
    );
    // Home at a latitude and longitude, in the integer form: open floor east of the start.
    let spot = (2.5, 1.6);
    let origin = robot::frames::GeoOrigin {
        lat_deg: 0.0,
        lon_deg: 0.0,
    };
    let (lat, lon) = origin.to_geo(spot.0, spot.1);
    let set_at = |lat: f64, lon: f64| {
        MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            command: MavCmd::MAV_CMD_DO_SET_HOME,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            x: (lat * 1e7).round() as i32,
            y: (lon * 1e7).round() as i32,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    lb.send_ground(&set_at(lat, lon));
    let h = last_home(&lb).expect("a HOME_POSITION");
    assert!(
        (h.0 - spot.0).abs() < 0.02 && (h.1 - spot.1).abs() < 0.02,
        "{h:?}"
    );
    // A latitude beyond the pole is refused and home stays.
    lb.send_ground(&set_at(91.0, 0.0));
    assert_eq!(
        acks(&lb).last(),
        Some(&(MavCmd::MAV_CMD_DO_SET_HOME, MavResult::MAV_RESULT_DENIED))
    );
    assert_eq!(last_home(&lb), Some(h));
    // RTL goes to the new home, not to the start.
    lb.send_ground(&command(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0));
    let until = lb.now + 120.0;
    run_with_heartbeats(&mut lb, until, |lb| has_text(lb, "home reached"));
    assert!(has_text(&lb, "home reached"), "texts: {:?}", texts(&lb));
    let p = lb.board.plant().true_pose();
    assert!(p.distance_to(spot.0, spot.1) < 0.5, "{p:?}");
    assert!(p.distance_to(w.start.x, w.start.y) > 1.0, "{p:?}");
}

#[test]
fn ground_silence_with_rtl_drives_home() {
    let (mut lb, w) = driving_in_paper(15.0);
    lb.send_ground(&param_set("GCS_LOSS_ACT", 2.0));
    lb.send_ground(&heartbeat());
    let silent_from = lb.now;
    lb.run_until(silent_from + 6.0, |_| false);
    assert_eq!(lb.vehicle.mode(), Mode::Rtl);
    assert!(
        has_text(
            &lb,
            "failsafe: ground link lost, returning home (GUIDED ended)"
        ),
        "texts: {:?}",
        texts(&lb)
    );
    lb.run_until(lb.now + 120.0, |lb| has_text(lb, "home reached"));
    assert!(has_text(&lb, "home reached"), "texts: {:?}", texts(&lb));
    let d = lb
        .board
        .plant()
        .true_pose()
        .distance_to(w.start.x, w.start.y);
    assert!(d < 0.5, "{d} m from the start");
    // The station heard again, the robot stays home in RTL: the goal it had is not resumed.
    lb.send_ground(&heartbeat());
    lb.run_until(lb.now + 2.0, |_| false);
    assert_eq!(lb.vehicle.mode(), Mode::Rtl);
    assert!(stopped_lately(&lb, 20));
}

#[test]
fn goals_in_global_coordinates_come_three_ways_in_guided() {
    // A station that works in latitude and longitude: SET_POSITION_TARGET_GLOBAL_INT, a
    // "guided" mission item (current 2), or DO_REPOSITION. The origin is (0°, 0°).
    let (mut lb, _) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    let origin = robot::frames::GeoOrigin {
        lat_deg: 0.0,
        lon_deg: 0.0,
    };
    let e7 = |(lat, lon): (f64, f64)| ((lat * 1e7).round() as i32, (lon * 1e7).round() as i32);
    let near = |g: Option<(f64, f64)>, want: (f64, f64)| {
        g.is_some_and(|g| (g.0 - want.0).abs() < 0.02 && (g.1 - want.1).abs() < 0.02)
    };
    let last_mission_ack = |lb: &Loopback| {
        lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
            MavMessage::MISSION_ACK(a) => Some(a.mavtype),
            _ => None,
        })
    };
    let target = |at: (f64, f64)| {
        let (lat_int, lon_int) = e7(origin.to_geo(at.0, at.1));
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(SET_POSITION_TARGET_GLOBAL_INT_DATA {
            lat_int,
            lon_int,
            type_mask: PositionTargetTypemask::from_bits_truncate(3576),
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    let item = |at: (f64, f64)| {
        let (x, y) = e7(origin.to_geo(at.0, at.1));
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            x,
            y,
            current: 2,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    let reposition = |at: (f64, f64), flags: f32| {
        let (x, y) = e7(origin.to_geo(at.0, at.1));
        MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            param1: -1.0,
            param2: flags,
            x,
            y,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    // The robot says it takes them (and commands in their integer form).
    // AUTOPILOT_VERSION is message 148.
    lb.send_ground(&command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 148.0, 0.0));
    let caps = lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
        MavMessage::AUTOPILOT_VERSION(v) => Some(v.capabilities),
        _ => None,
    });
    let want = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT;
    assert!(caps.is_some_and(|c| c.contains(want)), "{caps:?}");
    // In HOLD: each is refused, with its reason.
    lb.send_ground(&target((2.5, 1.6)));
    lb.send_ground(&item((2.5, 1.6)));
    assert_eq!(
        last_mission_ack(&lb),
        Some(MavMissionResult::MAV_MISSION_ERROR)
    );
    lb.send_ground(&reposition((2.5, 1.6), 0.0));
    assert_eq!(
        acks(&lb).last(),
        Some(&(MavCmd::MAV_CMD_DO_REPOSITION, MavResult::MAV_RESULT_DENIED))
    );
    assert!(
        texts(&lb)
            .iter()
            .filter(|t| *t == "target ignored: not in GUIDED")
            .count()
            >= 3
    );
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    // DO_REPOSITION that may change the mode switches to GUIDED and takes the goal.
    lb.send_ground(&reposition((2.5, 1.6), 1.0));
    assert_eq!(
        acks(&lb).last(),
        Some(&(
            MavCmd::MAV_CMD_DO_REPOSITION,
            MavResult::MAV_RESULT_ACCEPTED
        ))
    );
    assert_eq!(lb.vehicle.mode(), Mode::Guided);
    assert!(
        near(lb.vehicle.goal(), (2.5, 1.6)),
        "{:?}",
        lb.vehicle.goal()
    );
    // In GUIDED the other two are taken, the target echoed.
    lb.send_ground(&target((2.0, 2.2)));
    assert!(
        near(lb.vehicle.goal(), (2.0, 2.2)),
        "{:?}",
        lb.vehicle.goal()
    );
    assert!(matches!(
        lb.ground_rx.last(),
        Some((_, MavMessage::POSITION_TARGET_GLOBAL_INT(_)))
    ));
    lb.send_ground(&item((1.5, 2.5)));
    assert!(
        near(lb.vehicle.goal(), (1.5, 2.5)),
        "{:?}",
        lb.vehicle.goal()
    );
    assert_eq!(
        last_mission_ack(&lb),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    // Not a position: refused, the goal kept.
    let mut bad = reposition((0.0, 0.0), 0.0);
    if let MavMessage::COMMAND_INT(c) = &mut bad {
        c.x = 950_000_000; // 95°
    }
    lb.send_ground(&bad);
    assert_eq!(
        acks(&lb).last(),
        Some(&(MavCmd::MAV_CMD_DO_REPOSITION, MavResult::MAV_RESULT_DENIED))
    );
    assert!(
        near(lb.vehicle.goal(), (1.5, 2.5)),
        "{:?}",
        lb.vehicle.goal()
    );
    // The guided item left the mission (none) as it was.
    assert!(lb.vehicle.mission().is_empty());
}

#[test]
fn a_goal_outside_guided_is_ignored_and_disarmed_robot_stays() {
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&position_target(w.goal.0, w.goal.1));
    assert!(has_text(&lb, "not in GUIDED"));
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0));
    lb.send_ground(&position_target(w.goal.0, w.goal.1));
    lb.send_ground(&heartbeat());
    lb.run_until(3.0, |_| false);
    // Not armed: every command is zero and the robot has not moved.
    assert!(lb.commands.iter().all(|c| c.1 == 0.0 && c.2 == 0.0));
    assert!(
        lb.board
            .plant()
            .true_pose()
            .distance_to(w.start.x, w.start.y)
            < 1e-9
    );
}

#[test]
fn every_command_long_is_answered() {
    let (mut lb, _) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&command(MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0));
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 99.0));
    lb.send_ground(&command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 242.0, 0.0));
    lb.send_ground(&command(MavCmd::MAV_CMD_MISSION_START, 0.0, 0.0));
    assert_eq!(
        acks(&lb),
        vec![
            (
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                MavResult::MAV_RESULT_UNSUPPORTED
            ),
            (MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_DENIED),
            (
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                MavResult::MAV_RESULT_ACCEPTED
            ),
            (MavCmd::MAV_CMD_MISSION_START, MavResult::MAV_RESULT_DENIED),
        ]
    );
    assert!(lb
        .ground_rx
        .iter()
        .any(|(_, m)| matches!(m, MavMessage::HOME_POSITION(_))));
    // A command id outside the common dialect still gets its COMMAND_ACK (UNSUPPORTED).
    lb.vehicle.handle_ground_undecoded(
        lb.now,
        255,
        190,
        76,
        &[0; 28]
            .iter()
            .chain(&[0x39, 0xa4, 1, 1])
            .copied()
            .collect::<Vec<u8>>(),
    );
    let raw = lb.vehicle.poll_transmit().expect("an ack");
    match raw.body {
        robot::vehicle::Body::Raw { msg_id, payload } => {
            assert_eq!(msg_id, 77);
            assert_eq!(&payload[..3], &[0x39, 0xa4, 3]);
        }
        other => panic!("not a raw ack: {other:?}"),
    }
}

#[test]
fn commands_in_their_integer_form_are_answered_and_a_message_id_must_be_a_whole_number() {
    let (mut lb, _) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    let int = |cmd, p1, p2| {
        MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            command: cmd,
            param1: p1,
            param2: p2,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    lb.send_ground(&int(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 4.0));
    // A command the robot does not handle (it has no servos).
    lb.send_ground(&int(MavCmd::MAV_CMD_DO_SET_SERVO, 1.0, 1500.0));
    lb.send_ground(&int(MavCmd::MAV_CMD_REQUEST_MESSAGE, 242.0, 0.0));
    for id in [f32::NAN, -1.0, 2.5, f32::INFINITY] {
        lb.send_ground(&command(MavCmd::MAV_CMD_REQUEST_MESSAGE, id, 0.0));
    }
    let denied = (
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        MavResult::MAV_RESULT_DENIED,
    );
    assert_eq!(
        acks(&lb),
        vec![
            (MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
            (
                MavCmd::MAV_CMD_DO_SET_SERVO,
                MavResult::MAV_RESULT_UNSUPPORTED
            ),
            (
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                MavResult::MAV_RESULT_ACCEPTED
            ),
            denied,
            denied,
            denied,
            denied,
        ]
    );
}

#[test]
fn messages_for_another_component_of_the_system_are_left_to_it() {
    // The board is component 158 of the robot's system: what a station addresses to it is
    // not the robot's, though the system is.
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    let to = |mut m: MavMessage, comp: u8| {
        use mavlink::Message;
        *m.target_component_id_mut().expect("a targeted message") = comp;
        m
    };
    let arm = command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0);
    let guided = command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0);
    let int_guided = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        param1: 1.0,
        param2: 15.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    let n0 = lb.ground_rx.len();
    let answers = |lb: &Loopback| {
        use mavlink::Message;
        lb.ground_rx[n0..]
            .iter()
            .map(|(_, m)| m.message_name())
            .filter(|n| {
                matches!(
                    *n,
                    "COMMAND_ACK" | "MISSION_REQUEST_INT" | "MISSION_ACK" | "PARAM_VALUE"
                )
            })
            .collect::<Vec<_>>()
    };
    for comp in [158, 190, 2] {
        lb.send_ground(&to(arm.clone(), comp));
        lb.send_ground(&to(guided.clone(), comp));
        lb.send_ground(&to(int_guided.clone(), comp));
        lb.send_ground(&to(
            mission_count(2, MavMissionType::MAV_MISSION_TYPE_MISSION),
            comp,
        ));
        lb.send_ground(&to(param_request_list(), comp));
        lb.send_ground(&to(param_request_read(0, ""), comp));
        lb.send_ground(&to(param_set("GCS_TIMEOUT", 9.0), comp));
    }
    // A command id outside the dialect, for the board: no UNSUPPORTED from the robot either.
    let raw: Vec<u8> = [0; 28]
        .iter()
        .chain(&[0x39, 0xa4, 1, 158])
        .copied()
        .collect();
    lb.vehicle
        .handle_ground_undecoded(lb.now, 255, 190, 76, &raw);
    assert!(lb.vehicle.poll_transmit().is_none());
    assert_eq!(answers(&lb), Vec::<&str>::new());
    assert!(!lb.vehicle.armed());
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    assert!(lb.vehicle.mission().is_empty());
    // In GUIDED (set by a station addressing the robot), a target for the board moves nothing.
    lb.send_ground(&guided);
    lb.send_ground(&to(position_target(w.goal.0, w.goal.1), 158));
    assert_eq!(lb.vehicle.goal(), None);
    // Addressed to the robot (1) or to every component (0), the same messages are taken.
    lb.send_ground(&to(arm.clone(), 0));
    assert!(lb.vehicle.armed());
    lb.send_ground(&to(position_target(w.goal.0, w.goal.1), 0));
    assert!(lb.vehicle.goal().is_some());
    lb.send_ground(&to(param_request_read(0, ""), 0));
    lb.send_ground(&to(param_set("GCS_TIMEOUT", 9.0), 1));
    let raw: Vec<u8> = [0; 28].iter().chain(&[0x39, 0xa4, 1, 0]).copied().collect();
    lb.vehicle
        .handle_ground_undecoded(lb.now, 255, 190, 76, &raw);
    assert!(
        lb.vehicle.poll_transmit().is_some(),
        "an UNSUPPORTED for all"
    );
    assert_eq!(
        answers(&lb),
        ["COMMAND_ACK", "COMMAND_ACK", "PARAM_VALUE", "PARAM_VALUE"]
    );
}

/// How many messages named `name` the ground received in [t0, t1).
#[test]
fn sys_status_reports_the_sonars_and_motors_and_no_other_system() {
    // The extended sensor fields (a recovery system, a parachute, is their first bit) stay
    // empty: a station would show a parachute that the robot does not have.
    let (mut lb, _) = setup("paper", Config::default());
    lb.run_until(2.5, |_| false);
    let Some(MavMessage::SYS_STATUS(s)) = last_named(&lb, "SYS_STATUS") else {
        panic!("no SYS_STATUS")
    };
    let has = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_PROXIMITY
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    assert_eq!(s.onboard_control_sensors_present, has);
    assert_eq!(s.onboard_control_sensors_enabled, has);
    assert!(s.onboard_control_sensors_health.contains(has), "{s:?}");
    let none = MavSysStatusSensorExtended::empty();
    assert_eq!(s.onboard_control_sensors_present_extended, none, "{s:?}");
    assert_eq!(s.onboard_control_sensors_enabled_extended, none, "{s:?}");
    assert_eq!(s.onboard_control_sensors_health_extended, none, "{s:?}");
}

fn count_named(lb: &Loopback, name: &str, t0: f64, t1: f64) -> usize {
    use mavlink::Message;
    lb.ground_rx
        .iter()
        .filter(|(t, m)| *t >= t0 && *t < t1 && m.message_name() == name)
        .count()
}

/// The interval (µs) of the last MESSAGE_INTERVAL for message `id`.
fn last_interval(lb: &Loopback, id: u16) -> Option<i32> {
    lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
        MavMessage::MESSAGE_INTERVAL(i) if i.message_id == id => Some(i.interval_us),
        _ => None,
    })
}

/// REQUEST_MESSAGE for the MESSAGE_INTERVAL of message `id`.
fn ask_interval(id: f32) -> MavMessage {
    command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 244.0, id)
}

#[test]
fn a_station_sets_reads_and_turns_off_the_interval_of_each_telemetry_message() {
    use MavCmd::{MAV_CMD_REQUEST_MESSAGE as ASK, MAV_CMD_SET_MESSAGE_INTERVAL as SET};
    use MavResult::*;
    let (mut lb, _) = setup("paper", Config::default());
    run_with_heartbeats(&mut lb, 2.0, |_| false);
    // The defaults: the telemetry rate (4 Hz) and 1 Hz for SYS_STATUS.
    assert_eq!(count_named(&lb, "GLOBAL_POSITION_INT", 1.0, 2.0), 4);
    assert_eq!(count_named(&lb, "VFR_HUD", 1.0, 2.0), 4);
    assert_eq!(count_named(&lb, "SYS_STATUS", 1.0, 2.0), 1);
    lb.send_ground(&ask_interval(33.0));
    assert_eq!(last_interval(&lb, 33), Some(250_000));
    assert_eq!(acks(&lb).last(), Some(&(ASK, MAV_RESULT_ACCEPTED)));
    // The same by the older command that asks for it.
    #[allow(deprecated)]
    let get = MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL;
    lb.send_ground(&command(get, 1.0, 0.0));
    assert_eq!(last_interval(&lb, 1), Some(1_000_000));
    assert_eq!(acks(&lb).last(), Some(&(get, MAV_RESULT_ACCEPTED)));

    // GLOBAL_POSITION_INT at 10 Hz, ATTITUDE off, SYS_STATUS every 0.5 s.
    lb.send_ground(&command(SET, 33.0, 100_000.0));
    lb.send_ground(&command(SET, 30.0, -1.0));
    lb.send_ground(&command(SET, 1.0, 500_000.0));
    assert_eq!(
        acks(&lb)[acks(&lb).len() - 3..],
        [(SET, MAV_RESULT_ACCEPTED); 3]
    );
    let t = lb.now;
    run_with_heartbeats(&mut lb, t + 2.0, |_| false);
    let n = count_named(&lb, "GLOBAL_POSITION_INT", t + 1.0, t + 2.0);
    assert!((9..=11).contains(&n), "{n} a second at 10 Hz");
    assert_eq!(count_named(&lb, "ATTITUDE", t + 0.01, t + 2.0), 0);
    assert_eq!(count_named(&lb, "SYS_STATUS", t + 1.0, t + 2.0), 2);
    // The others keep their rates.
    assert_eq!(count_named(&lb, "LOCAL_POSITION_NED", t + 1.0, t + 2.0), 4);
    for (id, us) in [
        (33, 100_000),
        (30, -1),
        (1, 500_000),
        (32, 250_000),
        (0, 1_000_000),
    ] {
        lb.send_ground(&ask_interval(f32::from(id)));
        assert_eq!(last_interval(&lb, id), Some(us), "message {id}");
    }
    // A message the robot does not stream is "not available".
    lb.send_ground(&ask_interval(242.0));
    assert_eq!(last_interval(&lb, 242), Some(0));
    // Asked for, a message turned off still comes once.
    let before = count_named(&lb, "ATTITUDE", 0.0, f64::INFINITY);
    lb.send_ground(&command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 30.0, 0.0));
    assert_eq!(count_named(&lb, "ATTITUDE", 0.0, f64::INFINITY), before + 1);
    assert_eq!(
        acks(&lb).last(),
        Some(&(MavCmd::MAV_CMD_REQUEST_MESSAGE, MAV_RESULT_ACCEPTED))
    );

    // 0 gives a message its default back; the defaults follow TELEM_RATE_HZ.
    lb.send_ground(&command(SET, 30.0, 0.0));
    lb.send_ground(&param_set("TELEM_RATE_HZ", 2.0));
    let t = lb.now;
    run_with_heartbeats(&mut lb, t + 2.0, |_| false);
    assert_eq!(count_named(&lb, "ATTITUDE", t + 1.0, t + 2.0), 2);
    assert_eq!(count_named(&lb, "VFR_HUD", t + 1.0, t + 2.0), 2);
    lb.send_ground(&ask_interval(30.0));
    assert_eq!(last_interval(&lb, 30), Some(500_000));

    // Refused: the heartbeat (with its reason), a message the robot does not stream, intervals
    // beyond the runtime's rates, ids that are no message ids.
    let n_acks = acks(&lb).len();
    lb.send_ground(&command(SET, 0.0, 100_000.0));
    lb.send_ground(&command(SET, 242.0, 100_000.0));
    for bad in [50.0, -2.0, f32::NAN, 1e16] {
        lb.send_ground(&command(SET, 33.0, bad));
    }
    lb.send_ground(&command(SET, 33.5, 100_000.0));
    lb.send_ground(&ask_interval(f32::NAN));
    lb.send_ground(&ask_interval(70_000.0));
    assert_eq!(
        acks(&lb)[n_acks..],
        [
            (SET, MAV_RESULT_DENIED),
            (SET, MAV_RESULT_UNSUPPORTED),
            (SET, MAV_RESULT_DENIED),
            (SET, MAV_RESULT_DENIED),
            (SET, MAV_RESULT_DENIED),
            (SET, MAV_RESULT_DENIED),
            (SET, MAV_RESULT_DENIED),
            (ASK, MAV_RESULT_DENIED),
            (ASK, MAV_RESULT_DENIED),
        ]
    );
    assert!(has_text(&lb, "the heartbeat keeps its 1 Hz"));
    assert!(texts(&lb).iter().any(|t| t
        == "interval of message 33 refused: 50 us is not -1 (off), 0 (default) or 100 to 1e15 us"));
    // The refused intervals changed nothing.
    lb.send_ground(&ask_interval(33.0));
    assert_eq!(last_interval(&lb, 33), Some(100_000));
    let t = lb.now;
    run_with_heartbeats(&mut lb, t + 2.0, |_| false);
    assert_eq!(count_named(&lb, "HEARTBEAT", t + 1.0, t + 2.0), 1);
}

/// REQUEST_DATA_STREAM, as MAVProxy sends it (`rate` messages a second, `start_stop` 1 or 0).
#[allow(deprecated)]
fn data_stream(group: MavDataStream, rate: u16, start_stop: u8) -> MavMessage {
    MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
        req_message_rate: rate,
        target_system: 1,
        target_component: 1,
        req_stream_id: group,
        start_stop,
    })
}

#[test]
#[allow(deprecated)]
fn request_data_stream_sets_the_rates_of_its_group_as_mavproxy_asks() {
    use MavDataStream::*;
    let (mut lb, _) = setup("paper", Config::default());
    run_with_heartbeats(&mut lb, 1.0, |_| false);
    // MAVProxy's request on connecting: every stream at its streamrate (here 2 Hz).
    lb.send_ground(&data_stream(MAV_DATA_STREAM_ALL, 2, 1));
    let t = lb.now;
    run_with_heartbeats(&mut lb, t + 2.0, |_| false);
    for name in [
        "SYS_STATUS",
        "MISSION_CURRENT",
        "GLOBAL_POSITION_INT",
        "ATTITUDE",
        "VFR_HUD",
    ] {
        assert_eq!(count_named(&lb, name, t + 1.0, t + 2.0), 2, "{name}");
    }
    // The positions at 10 Hz, ATTITUDE stopped; the others keep 2 Hz.
    lb.send_ground(&data_stream(MAV_DATA_STREAM_POSITION, 10, 1));
    lb.send_ground(&data_stream(MAV_DATA_STREAM_EXTRA1, 5, 0));
    let t = lb.now;
    run_with_heartbeats(&mut lb, t + 2.0, |_| false);
    for name in ["GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"] {
        let n = count_named(&lb, name, t + 1.0, t + 2.0);
        assert!((9..=11).contains(&n), "{name}: {n}");
    }
    assert_eq!(count_named(&lb, "ATTITUDE", t + 0.01, t + 2.0), 0);
    assert_eq!(count_named(&lb, "VFR_HUD", t + 1.0, t + 2.0), 2);
    lb.send_ground(&ask_interval(30.0));
    assert_eq!(last_interval(&lb, 30), Some(-1));
    // A rate beyond the runtime's is refused with a text and changes nothing; a group of
    // messages the robot does not send changes nothing either.
    lb.send_ground(&data_stream(MAV_DATA_STREAM_EXTRA2, 20_000, 1));
    lb.send_ground(&data_stream(MAV_DATA_STREAM_RC_CHANNELS, 1, 1));
    assert!(texts(&lb)
        .iter()
        .any(|t| t.starts_with("stream rate 20000 Hz (start_stop 1) refused")));
    lb.send_ground(&ask_interval(74.0));
    assert_eq!(last_interval(&lb, 74), Some(500_000));
    lb.send_ground(&ask_interval(33.0));
    assert_eq!(last_interval(&lb, 33), Some(100_000));
}

#[test]
fn vfr_hud_gives_the_ground_speed_heading_and_throttle_of_the_drive() {
    let (lb, _) = driving_in_paper(6.0);
    let hud = lb
        .ground_rx
        .iter()
        .rev()
        .find_map(|(t, m)| match m {
            MavMessage::VFR_HUD(h) => Some((*t, h.clone())),
            _ => None,
        })
        .expect("a VFR_HUD");
    // Sent beside LOCAL_POSITION_NED and ATTITUDE, from the same pose and velocity.
    let same_time = |name: &str| {
        lb.ground_rx
            .iter()
            .rev()
            .find(|(t, m)| *t == hud.0 && mavlink::Message::message_name(m) == name)
            .map(|(_, m)| m.clone())
    };
    let Some(MavMessage::LOCAL_POSITION_NED(p)) = same_time("LOCAL_POSITION_NED") else {
        panic!("no LOCAL_POSITION_NED with the VFR_HUD");
    };
    let Some(MavMessage::ATTITUDE(a)) = same_time("ATTITUDE") else {
        panic!("no ATTITUDE with the VFR_HUD");
    };
    let h = hud.1;
    let speed = models::fmath::hypot(f64::from(p.vx), f64::from(p.vy));
    assert!(speed > 0.05, "driving at {speed} m/s");
    assert!(
        (f64::from(h.groundspeed) - speed).abs() < 1e-3,
        "{h:?} against {speed}"
    );
    assert_eq!(h.airspeed, h.groundspeed);
    let yaw = f64::from(a.yaw).to_degrees().rem_euclid(360.0);
    let diff = (f64::from(h.heading) - yaw).rem_euclid(360.0);
    assert!(
        diff <= 0.5 || diff >= 359.5,
        "heading {} against yaw {yaw}",
        h.heading
    );
    assert!((1..=100).contains(&h.throttle), "throttle {}", h.throttle);
}

#[test]
fn a_target_that_is_not_a_position_is_ignored_with_a_statustext() {
    let (mut lb, w) = setup("paper", Config::default());
    guided_to(&mut lb, w.goal);
    let goal = lb.vehicle.goal();
    assert!(goal.is_some());
    lb.send_ground(&position_target(f64::NAN, 3.0));
    assert!(has_text(&lb, "target ignored: position not finite"));
    assert_eq!(lb.vehicle.goal(), goal);
}

fn upload(lb: &mut Loopback, points: &[(f64, f64)]) {
    let mission = MavMissionType::MAV_MISSION_TYPE_MISSION;
    lb.send_ground(&mission_count(points.len() as u16, mission));
    let mut served = 0;
    for _ in 0..(points.len() * 3) {
        let req = lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
            MavMessage::MISSION_REQUEST_INT(r) => Some(r.clone()),
            _ => None,
        });
        let Some(r) = req else { break };
        if r.seq as usize >= points.len() || served > r.seq as usize {
            break;
        }
        assert_eq!((r.target_system, r.target_component), (255, 190));
        let (x, y) = points[r.seq as usize];
        let (n, e) = enu_to_ned(x, y);
        lb.send_ground(&MavMessage::MISSION_ITEM_INT(waypoint(
            r.seq,
            MavFrame::MAV_FRAME_LOCAL_NED,
            (n * 1e4).round() as i32,
            (e * 1e4).round() as i32,
        )));
        served = r.seq as usize + 1;
    }
}

/// The items the robot said it reached (MISSION_ITEM_REACHED), in order.
fn items_reached(lb: &Loopback) -> Vec<u16> {
    lb.ground_rx
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::MISSION_ITEM_REACHED(r) => Some(r.seq),
            _ => None,
        })
        .collect()
}

#[test]
fn a_mission_of_three_waypoints_reaches_each() {
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    let s = w.start;
    let pts = [
        (s.x + 1.0, s.y),
        (s.x + 1.0, s.y + 1.0),
        (s.x + 2.0, s.y + 1.0),
    ];
    upload(&mut lb, &pts);
    assert!(lb.ground_rx.iter().any(|(_, m)| matches!(m,
        MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED
            && a.target_system == 255 && a.target_component == 190)));
    assert_eq!(lb.vehicle.mission().len(), 3);
    let MissionItem::Waypoint(_, y1) = lb.vehicle.mission()[1] else {
        panic!("item 1 is a waypoint")
    };
    assert!((y1 - pts[1].1).abs() < 1e-3);
    arm_and_auto(&mut lb);
    run_with_heartbeats(&mut lb, 90.0, |lb| has_text(lb, "mission complete"));
    let reached = items_reached(&lb);
    assert_eq!(reached, vec![0, 1, 2]);
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    // MISSION_CURRENT told the mission's length and where it stood: not started after the
    // upload, active in AUTO, complete at the end.
    lb.run_until(lb.now + 1.5, |_| false);
    let mut states: Vec<MissionState> = Vec::new();
    for (_, m) in &lb.ground_rx {
        match m {
            // Before the upload: no mission.
            MavMessage::MISSION_CURRENT(c) if c.total == 0 => {
                assert_eq!(c.mission_state, MissionState::MISSION_STATE_NO_MISSION);
            }
            MavMessage::MISSION_CURRENT(c) => {
                assert_eq!(c.total, 3);
                if states.last() != Some(&c.mission_state) {
                    states.push(c.mission_state);
                }
            }
            _ => {}
        }
    }
    assert_eq!(
        states,
        [
            MissionState::MISSION_STATE_NOT_STARTED,
            MissionState::MISSION_STATE_ACTIVE,
            MissionState::MISSION_STATE_COMPLETE
        ]
    );
    let p = lb.board.plant().true_pose();
    assert!(p.distance_to(pts[2].0, pts[2].1) < 0.5, "{p:?}");
    // The mission downloads back as it was sent.
    lb.send_ground(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            ..Default::default()
        },
    ));
    assert!(matches!(lb.ground_rx.last(), Some((_, MavMessage::MISSION_COUNT(c))) if c.count == 3));
}

#[test]
#[allow(deprecated)] // SET_MODE: stations still send it.
fn auto_without_a_mission_is_refused_and_the_mode_stays() {
    let (mut lb, w) = setup("paper", Config::default());
    guided_to(&mut lb, w.goal);
    let goal = lb.vehicle.goal();
    assert!(goal.is_some());
    let refusals = |lb: &Loopback| {
        texts(lb)
            .iter()
            .filter(|t| *t == "AUTO refused: no mission (upload one first)")
            .count()
    };
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 10.0));
    assert_eq!(
        acks(&lb).last(),
        Some(&(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_DENIED))
    );
    assert_eq!(refusals(&lb), 1);
    // SET_MODE has no answer but the text.
    lb.send_ground(&MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: 10,
        target_system: 1,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    }));
    assert_eq!(refusals(&lb), 2);
    assert_eq!(lb.vehicle.mode(), Mode::Guided);
    assert_eq!(lb.vehicle.goal(), goal);
    let until = lb.now + 2.0;
    run_with_heartbeats(&mut lb, until, |_| false);
    assert!(moving_lately(&lb, 10), "still driving to the goal");
    // With a mission, AUTO is taken.
    let s = w.start;
    upload(&mut lb, &[(s.x + 1.0, s.y)]);
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 10.0));
    assert_eq!(
        acks(&lb).last(),
        Some(&(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED))
    );
    assert_eq!(lb.vehicle.mode(), Mode::Auto);
    // A mission cleared while AUTO is paused leaves nothing to go on with.
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, 0.0, 0.0));
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    lb.send_ground(&robot::gcs::mission_clear_all());
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, 1.0, 0.0));
    assert_eq!(
        acks(&lb).last(),
        Some(&(
            MavCmd::MAV_CMD_DO_PAUSE_CONTINUE,
            MavResult::MAV_RESULT_DENIED
        ))
    );
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    assert_eq!(refusals(&lb), 2);
}

#[test]
fn mission_start_runs_from_its_first_item_to_its_last_and_again_when_complete() {
    // MAV_CMD_MISSION_START: param 1 the first item to run, param 2 the last (0: to the end).
    let start = |lb: &mut Loopback, first: f32, last: f32| {
        lb.send_ground(&command(MavCmd::MAV_CMD_MISSION_START, first, last));
        match acks(lb).last() {
            Some(&(MavCmd::MAV_CMD_MISSION_START, r)) => r,
            other => panic!("no answer: {other:?}"),
        }
    };
    let completions = |lb: &Loopback| {
        texts(lb)
            .iter()
            .filter(|t| *t == "mission complete")
            .count()
    };
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    let s = w.start;
    let pts = [
        (s.x + 1.0, s.y),
        (s.x + 1.0, s.y + 1.0),
        (s.x + 2.0, s.y + 1.0),
    ];
    upload(&mut lb, &pts);
    use MavResult::*;
    // Items that are not the mission's, and a last item before the first.
    for (first, last, why) in [
        (3.0, 0.0, "first item (param 1) 3 is not an item 0 to 2"),
        (0.5, 0.0, "first item (param 1) 0.5 is not an item 0 to 2"),
        (-1.0, 0.0, "first item (param 1) -1 is not an item 0 to 2"),
        (
            2.0,
            1.0,
            "last item (param 2) 1 is not 0 (the end) or an item 2 to 2",
        ),
        (
            0.0,
            3.0,
            "last item (param 2) 3 is not 0 (the end) or an item 0 to 2",
        ),
    ] {
        assert_eq!(
            start(&mut lb, first, last),
            MAV_RESULT_DENIED,
            "{first} {last}"
        );
        let text = format!("mission start refused: {why}");
        assert!(texts(&lb).contains(&text), "{:?}", texts(&lb));
        assert_eq!(lb.vehicle.mode(), Mode::Hold);
    }
    // From item 1: the robot never goes to item 0.
    lb.send_ground(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    assert_eq!(start(&mut lb, 1.0, 0.0), MAV_RESULT_ACCEPTED);
    assert_eq!(lb.vehicle.mode(), Mode::Auto);
    let MissionItem::Waypoint(x1, y1) = lb.vehicle.mission()[1] else {
        panic!("item 1 is a waypoint")
    };
    assert_eq!(lb.vehicle.goal(), Some((x1, y1)));
    run_with_heartbeats(&mut lb, 90.0, |lb| has_text(lb, "mission complete"));
    assert_eq!(items_reached(&lb), vec![1, 2]);
    // Complete: a start 0, 0 runs it all again, from item 0 (the robot drives back there).
    assert_eq!(start(&mut lb, 0.0, 0.0), MAV_RESULT_ACCEPTED);
    assert_eq!(lb.vehicle.mode(), Mode::Auto);
    let t = lb.now + 90.0;
    run_with_heartbeats(&mut lb, t, |lb| completions(lb) == 2);
    assert_eq!(items_reached(&lb), vec![1, 2, 0, 1, 2], "{:?}", texts(&lb));
    let p = lb.board.plant().true_pose();
    assert!(p.distance_to(pts[2].0, pts[2].1) < 0.5, "{p:?}");
    // From item 0 to item 1: the mission ends there, item 2 not driven to.
    assert_eq!(start(&mut lb, 0.0, 1.0), MAV_RESULT_ACCEPTED);
    let t = lb.now + 90.0;
    run_with_heartbeats(&mut lb, t, |lb| completions(lb) == 3);
    assert_eq!(
        items_reached(&lb),
        vec![1, 2, 0, 1, 2, 0, 1],
        "{:?}",
        texts(&lb)
    );
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    let p = lb.board.plant().true_pose();
    assert!(p.distance_to(pts[1].0, pts[1].1) < 0.5, "{p:?}");
}

#[test]
#[allow(deprecated)] // MISSION_SET_CURRENT: ground stations still send it.
fn geofence_and_rally_transactions_leave_the_mission_alone() {
    use MavMissionType::*;
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    let s = w.start;
    upload(&mut lb, &[(s.x + 1.0, s.y), (s.x + 1.0, s.y + 1.0)]);
    assert_eq!(lb.vehicle.mission().len(), 2);
    let last_ack = |lb: &Loopback| match lb.ground_rx.last() {
        Some((_, MavMessage::MISSION_ACK(a))) => Some((a.mavtype, a.mission_type)),
        _ => None,
    };
    // A ground station's plan upload sends an empty fence and an empty rally list after the
    // mission, and clears them: each is accepted for its own type and the mission stays.
    for t in [MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY] {
        lb.send_ground(&mission_count(0, t));
        assert_eq!(
            last_ack(&lb),
            Some((MavMissionResult::MAV_MISSION_ACCEPTED, t))
        );
        lb.send_ground(&MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: t,
        }));
        assert_eq!(
            last_ack(&lb),
            Some((MavMissionResult::MAV_MISSION_ACCEPTED, t))
        );
        // Downloading them gives none, not the mission's waypoints.
        lb.send_ground(&MavMessage::MISSION_REQUEST_LIST(
            MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                mission_type: t,
            },
        ));
        assert!(matches!(lb.ground_rx.last(),
            Some((_, MavMessage::MISSION_COUNT(c))) if c.count == 0 && c.mission_type == t));
        // Points of them are refused.
        lb.send_ground(&mission_count(3, t));
        assert_eq!(
            last_ack(&lb),
            Some((MavMissionResult::MAV_MISSION_UNSUPPORTED, t))
        );
        assert_eq!(lb.vehicle.mission().len(), 2, "{t:?}");
    }
    // MISSION_CURRENT carries the mission's length.
    lb.send_ground(&MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
        seq: 1,
        target_system: 1,
        target_component: 1,
    }));
    assert!(matches!(lb.ground_rx.last(),
        Some((_, MavMessage::MISSION_CURRENT(c))) if c.seq == 1 && c.total == 2));
    // Clearing all types clears the mission too.
    lb.send_ground(&MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MAV_MISSION_TYPE_ALL,
    }));
    assert!(lb.vehicle.mission().is_empty());
    assert_eq!(
        last_ack(&lb),
        Some((MavMissionResult::MAV_MISSION_ACCEPTED, MAV_MISSION_TYPE_ALL))
    );
    // A COMMAND_ACK is addressed to the station that sent the command.
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 4.0));
    assert!(matches!(lb.ground_rx.last(),
        Some((_, MavMessage::COMMAND_ACK(a))) if (a.target_system, a.target_component) == (255, 190)));
}

/// The mission's item `seq` as the robot sends it back on MISSION_REQUEST_INT.
fn downloaded_item(lb: &mut Loopback, seq: u16) -> MISSION_ITEM_INT_DATA {
    lb.send_ground(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    let item = lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
        MavMessage::MISSION_ITEM_INT(i) => Some(i.clone()),
        _ => None,
    });
    item.expect("the item")
}

/// A station that placed its waypoints by latitude and longitude reads them back as it sent
/// them: the frame, the position to the 1e-7 degree and the altitude (the robot keeps them in
/// its own frame, and gave them back in local NED metres); a local waypoint in local NED; and
/// by MISSION_REQUEST the same in degrees. The robot drives to the global waypoint all the same.
#[test]
#[allow(deprecated)] // MISSION_REQUEST and MISSION_ITEM, which older ground stations still use
fn a_mission_in_latitude_and_longitude_downloads_as_it_was_sent() {
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    let origin = robot::frames::GeoOrigin {
        lat_deg: 0.0,
        lon_deg: 0.0,
    };
    let there = (w.start.x + 1.0, w.start.y);
    let (lat, lon) = origin.to_geo(there.0, there.1);
    let (lat_e7, lon_e7) = ((lat * 1e7).round() as i32, (lon * 1e7).round() as i32);
    let mut global = waypoint(
        0,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        lat_e7,
        lon_e7,
    );
    global.z = 12.5;
    let (n, e) = enu_to_ned(w.start.x + 1.0, w.start.y + 1.0);
    let local = waypoint(
        1,
        MavFrame::MAV_FRAME_LOCAL_NED,
        (n * 1e4).round() as i32,
        (e * 1e4).round() as i32,
    );
    lb.send_ground(&mission_count(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
    lb.send_ground(&MavMessage::MISSION_ITEM_INT(global.clone()));
    lb.send_ground(&MavMessage::MISSION_ITEM_INT(local.clone()));
    assert_eq!(lb.vehicle.mission().len(), 2);
    let back = downloaded_item(&mut lb, 0);
    assert_eq!(
        (back.frame, back.x, back.y, back.z),
        (global.frame, lat_e7, lon_e7, 12.5)
    );
    let back = downloaded_item(&mut lb, 1);
    assert_eq!(
        (back.frame, back.x, back.y, back.z),
        (local.frame, local.x, local.y, 0.0)
    );
    // The float form: degrees, and metres.
    let item = downloaded_float_item(&mut lb, 0);
    assert_eq!(item.frame, global.frame);
    assert_eq!(
        (item.x, item.y),
        ((lat_e7 as f64 / 1e7) as f32, (lon_e7 as f64 / 1e7) as f32)
    );
    arm_and_auto(&mut lb);
    run_with_heartbeats(&mut lb, 60.0, |lb| items_reached(lb).contains(&0));
    assert_eq!(items_reached(&lb), vec![0]);
    let p = lb.board.plant().true_pose();
    assert!(p.distance_to(there.0, there.1) < 0.5, "{p:?}");
    // A float upload in degrees comes back as the same f32s.
    lb.send_ground(&mission_count(1, MavMissionType::MAV_MISSION_TYPE_MISSION));
    let (lat_f, lon_f) = (lat as f32, lon as f32);
    lb.send_ground(&MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
        x: lat_f,
        y: lon_f,
        z: 3.0,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    assert_eq!(lb.vehicle.mission().len(), 1);
    let item = downloaded_float_item(&mut lb, 0);
    assert_eq!(
        (item.frame, item.x, item.y, item.z),
        (MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, lat_f, lon_f, 3.0)
    );
    // Cleared, nothing is left to give back.
    lb.send_ground(&MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    assert!(lb.vehicle.mission().is_empty());
}

/// The mission's item `seq` as the robot sends it back on MISSION_REQUEST (the float form).
#[allow(deprecated)] // MISSION_REQUEST and MISSION_ITEM, which older ground stations still use
fn downloaded_float_item(lb: &mut Loopback, seq: u16) -> MISSION_ITEM_DATA {
    lb.send_ground(&MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
        seq,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    let item = lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
        MavMessage::MISSION_ITEM(i) => Some(i.clone()),
        _ => None,
    });
    item.expect("the item")
}

/// Item `seq` of the robot's mission as downloaded: its command, frame and params 1 and 2.
fn downloaded_command(lb: &mut Loopback, seq: u16) -> (MavCmd, MavFrame, f32, f32) {
    let item = downloaded_item(lb, seq);
    (item.command, item.frame, item.param1, item.param2)
}

#[test]
fn a_mission_that_ends_with_return_to_launch_drives_home_and_gives_the_item_back() {
    // A waypoint a metre east of the start, then RTL, as a ground station's "return at the
    // end" writes it: no position, in the mission frame.
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    let mission = MavMissionType::MAV_MISSION_TYPE_MISSION;
    lb.send_ground(&mission_count(2, mission));
    let (n, e) = enu_to_ned(w.start.x + 1.0, w.start.y);
    lb.send_ground(&MavMessage::MISSION_ITEM_INT(waypoint(
        0,
        MavFrame::MAV_FRAME_LOCAL_NED,
        (n * 1e4).round() as i32,
        (e * 1e4).round() as i32,
    )));
    lb.send_ground(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        seq: 1,
        command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
        frame: MavFrame::MAV_FRAME_MISSION,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    assert_eq!(lb.vehicle.mission().len(), 2);
    assert_eq!(lb.vehicle.mission()[1], MissionItem::Home);
    // Downloaded, the second item is the return as it came.
    let item = downloaded_item(&mut lb, 1);
    assert_eq!(
        (item.seq, item.command, item.frame),
        (
            1,
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            MavFrame::MAV_FRAME_MISSION
        )
    );
    arm_and_auto(&mut lb);
    run_with_heartbeats(&mut lb, 90.0, |lb| has_text(lb, "mission complete"));
    let reached = items_reached(&lb);
    assert_eq!(reached, vec![0, 1], "texts: {:?}", texts(&lb));
    let d = lb
        .board
        .plant()
        .true_pose()
        .distance_to(w.start.x, w.start.y);
    assert!(d < 0.5, "{d} m from the start");
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
}

#[test]
fn a_mission_s_change_of_speed_items_set_the_speed_on_the_way() {
    // As a ground station writes a mission speed: a DO_CHANGE_SPEED (no position, mission
    // frame) before the waypoints; here a second one lifts the cap before the last leg.
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    let mission = MavMissionType::MAV_MISSION_TYPE_MISSION;
    let (a, b) = (
        (w.start.x + 1.0, w.start.y),
        (w.start.x + 2.0, w.start.y + 1.0),
    );
    let speed = |seq: u16, v: f32| MavMessage::MISSION_ITEM_INT(robot::gcs::change_speed(seq, v));
    lb.send_ground(&mission_count(4, mission));
    for item in [speed(0, 0.12), at(1, a), speed(2, -2.0), at(3, b)] {
        lb.send_ground(&item);
    }
    assert_eq!(
        lb.vehicle.mission(),
        [
            MissionItem::Speed(0.12),
            MissionItem::Waypoint(a.0, a.1),
            MissionItem::Speed(-2.0),
            MissionItem::Waypoint(b.0, b.1)
        ]
    );
    assert!(
        has_text(&lb, "mission of 4 items received"),
        "{:?}",
        texts(&lb)
    );
    // Downloaded, a change of speed is as it came.
    assert_eq!(
        downloaded_command(&mut lb, 0),
        (
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            MavFrame::MAV_FRAME_MISSION,
            1.0,
            0.12
        )
    );
    arm_and_auto(&mut lb);
    // The first leg at 0.12 m/s at most (1 m: 8.3 s at least), the second at full speed.
    let fastest = |lb: &Loopback, from: f64, to: f64| {
        let poses: Vec<_> = lb
            .ground_rx
            .iter()
            .filter(|(t, _)| (from..to).contains(t))
            .filter_map(|(t, m)| match m {
                MavMessage::LOCAL_POSITION_NED(p) => Some((*t, p.vx, p.vy)),
                _ => None,
            })
            .collect();
        poses
            .iter()
            .map(|(_, vx, vy)| models::fmath::hypot(f64::from(*vx), f64::from(*vy)))
            .fold(0.0, f64::max)
    };
    let t0 = lb.now;
    run_with_heartbeats(&mut lb, t0 + 60.0, |lb| has_text(lb, "reached waypoint 1"));
    let t1 = lb.now;
    assert!(has_text(&lb, "speed limit 0.12 m/s"), "{:?}", texts(&lb));
    assert!(t1 - t0 > 8.0, "first leg in {} s", t1 - t0);
    assert!(
        fastest(&lb, t0, t1) <= 0.12 + 1e-3,
        "{}",
        fastest(&lb, t0, t1)
    );
    run_with_heartbeats(&mut lb, t1 + 60.0, |lb| has_text(lb, "mission complete"));
    assert!(has_text(&lb, "speed limit lifted"), "{:?}", texts(&lb));
    assert!(
        fastest(&lb, t1, lb.now) > 0.2,
        "{}",
        fastest(&lb, t1, lb.now)
    );
    // Only the waypoints are reached; the mission ends on the last one, holding.
    assert_eq!(items_reached(&lb), vec![1, 3], "texts: {:?}", texts(&lb));
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    let p = lb.board.plant().true_pose();
    assert!(p.distance_to(b.0, b.1) < 0.5, "{p:?}");
    // A change of speed that is none is refused, naming its parameter, and leaves no mission.
    for (kind, v, result) in [
        (1.0, 0.0, MavMissionResult::MAV_MISSION_INVALID_PARAM2),
        (1.0, f32::NAN, MavMissionResult::MAV_MISSION_INVALID_PARAM2),
        (3.0, 0.5, MavMissionResult::MAV_MISSION_INVALID_PARAM1),
    ] {
        let (mut lb, _) = setup("paper", Config::default());
        lb.run_until(0.2, |_| false);
        lb.send_ground(&mission_count(1, mission));
        lb.send_ground(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: kind,
            ..robot::gcs::change_speed(0, v)
        }));
        let ack = lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
            MavMessage::MISSION_ACK(a) => Some(a.mavtype),
            _ => None,
        });
        assert_eq!(ack, Some(result), "type {kind}, speed {v}");
        assert!(lb.vehicle.mission().is_empty());
    }
}

/// The MISSION_ACK result of a one-item upload of `item` to a fresh robot.
fn one_item_upload(item: MISSION_ITEM_INT_DATA, count: u16) -> Option<MavMissionResult> {
    let (mut lb, _) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&mission_count(
        count,
        MavMissionType::MAV_MISSION_TYPE_MISSION,
    ));
    for seq in 0..item.seq {
        lb.send_ground(&MavMessage::MISSION_ITEM_INT(waypoint(
            seq,
            MavFrame::MAV_FRAME_LOCAL_NED,
            9_000 + 1_000 * i32::from(seq),
            19_000,
        )));
    }
    lb.send_ground(&MavMessage::MISSION_ITEM_INT(item));
    lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
        MavMessage::MISSION_ACK(a) => Some(a.mavtype),
        _ => None,
    })
}

#[test]
fn a_jump_drives_the_route_again_as_often_as_it_says_and_a_reset_starts_it_over() {
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    let (a, b) = (
        (w.start.x + 1.0, w.start.y),
        (w.start.x + 1.6, w.start.y + 0.7),
    );
    // a, b, back to a once more, then a last stop at b.
    let jump = MavMessage::MISSION_ITEM_INT(robot::gcs::jump(2, 0, 1));
    lb.send_ground(&mission_count(4, MavMissionType::MAV_MISSION_TYPE_MISSION));
    for item in [at(0, a), at(1, b), jump, at(3, b)] {
        lb.send_ground(&item);
    }
    assert_eq!(lb.vehicle.mission()[2], MissionItem::Jump(0, 1));
    assert_eq!(
        downloaded_command(&mut lb, 2),
        (
            MavCmd::MAV_CMD_DO_JUMP,
            MavFrame::MAV_FRAME_MISSION,
            0.0,
            1.0
        )
    );
    arm_and_auto(&mut lb);
    run_with_heartbeats(&mut lb, 200.0, |lb| has_text(lb, "mission complete"));
    assert_eq!(items_reached(&lb), vec![0, 1, 0, 1, 3], "{:?}", texts(&lb));
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    // DO_SET_MISSION_CURRENT: item 0 with the jumps reset, and AUTO drives it all again.
    let set_current =
        |seq: f32, reset: f32| command(MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT, seq, reset);
    for bad in [
        set_current(4.0, 0.0),
        set_current(0.5, 0.0),
        set_current(0.0, 2.0),
    ] {
        lb.send_ground(&bad);
        assert_eq!(
            acks(&lb).last(),
            Some(&(
                MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
                MavResult::MAV_RESULT_DENIED
            ))
        );
    }
    lb.send_ground(&set_current(0.0, 1.0));
    assert_eq!(
        acks(&lb).last(),
        Some(&(
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
            MavResult::MAV_RESULT_ACCEPTED
        ))
    );
    let Some(MavMessage::MISSION_CURRENT(c)) = last_named(&lb, "MISSION_CURRENT") else {
        panic!("no MISSION_CURRENT");
    };
    assert_eq!(
        (c.seq, c.mission_state),
        (0, MissionState::MISSION_STATE_PAUSED)
    );
    let n = items_reached(&lb).len();
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 10.0));
    let t = lb.now;
    run_with_heartbeats(&mut lb, t + 200.0, |lb| {
        texts(lb)
            .iter()
            .filter(|t| *t == "mission complete")
            .count()
            == 2
    });
    assert_eq!(items_reached(&lb)[n..], [0, 1, 0, 1, 3], "{:?}", texts(&lb));
}

#[test]
fn jumps_that_never_reach_a_waypoint_stop_the_mission_and_bad_jumps_are_refused() {
    let (mut lb, _) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    // A speed, then back to it for ever: no waypoint is ever reached.
    lb.send_ground(&mission_count(3, MavMissionType::MAV_MISSION_TYPE_MISSION));
    for item in [
        robot::gcs::change_speed(0, 0.2),
        robot::gcs::jump(1, 0, -1),
        waypoint(2, MavFrame::MAV_FRAME_LOCAL_NED, 9_000, 19_000),
    ] {
        lb.send_ground(&MavMessage::MISSION_ITEM_INT(item));
    }
    assert!(
        has_text(&lb, "mission of 3 items received"),
        "{:?}",
        texts(&lb)
    );
    arm_and_auto(&mut lb);
    run_with_heartbeats(&mut lb, 3.0, |_| false);
    assert!(
        texts(&lb)
            .iter()
            .any(|t| t.starts_with("mission stopped at item") && t.contains("more than 256")),
        "{:?}",
        texts(&lb)
    );
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    assert!(stopped_lately(&lb, 10));
    // Refused, naming the parameter: a jump to itself, past the mission's end, to no whole item;
    // a repeat below -1 or not whole.
    use MavMissionResult::{MAV_MISSION_INVALID_PARAM1 as P1, MAV_MISSION_INVALID_PARAM2 as P2};
    for (to, repeat, result) in [
        (1.0, 1.0, P1),
        (2.0, 1.0, P1),
        (0.5, 1.0, P1),
        (-1.0, 1.0, P1),
        (0.0, -2.0, P2),
        (0.0, 1.5, P2),
        (0.0, 40_000.0, P2),
    ] {
        let item = MISSION_ITEM_INT_DATA {
            param1: to,
            param2: repeat,
            ..robot::gcs::jump(1, 0, 0)
        };
        assert_eq!(
            one_item_upload(item, 2),
            Some(result),
            "to {to}, repeat {repeat}"
        );
    }
    let good = robot::gcs::jump(1, 0, -1);
    assert_eq!(
        one_item_upload(good, 2),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
}

#[test]
fn a_mission_item_other_than_a_waypoint_is_refused_with_the_whole_reason() {
    let (mut lb, _) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&mission_count(1, MavMissionType::MAV_MISSION_TYPE_MISSION));
    lb.send_ground(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        seq: 0,
        command: MavCmd::MAV_CMD_NAV_LOITER_UNLIM,
        frame: MavFrame::MAV_FRAME_LOCAL_NED,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    assert!(
        matches!(lb.ground_rx.iter().rev().find(|(_, m)| matches!(m, MavMessage::MISSION_ACK(_))),
        Some((_, MavMessage::MISSION_ACK(a))) if a.mavtype == MavMissionResult::MAV_MISSION_UNSUPPORTED)
    );
    // The reason is longer than one STATUSTEXT: it arrives in chunks, whole.
    let why = "mission item 0 refused: only NAV_WAYPOINT in LOCAL_NED or global frames, \
               NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED and DO_JUMP";
    assert!(why.len() > 50);
    assert!(texts(&lb).iter().any(|t| t == why), "{:?}", texts(&lb));
    assert!(lb.vehicle.mission().is_empty());
}

#[test]
#[allow(deprecated)] // MISSION_ITEM, which older ground stations still send
fn a_waypoint_that_is_not_a_position_is_refused_naming_its_parameter() {
    let last_ack = |lb: &Loopback| {
        lb.ground_rx.iter().rev().find_map(|(_, m)| match m {
            MavMessage::MISSION_ACK(a) => Some(a.mavtype),
            _ => None,
        })
    };
    let local = |x: f32, y: f32| {
        MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
            x,
            y,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    let global = |lat: f64, lon: f64| {
        MavMessage::MISSION_ITEM_INT(waypoint(
            0,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            (lat * 1e7) as i32,
            (lon * 1e7) as i32,
        ))
    };
    use MavMissionResult::*;
    for (item, result, why) in [
        (
            local(f32::NAN, 1.0),
            MAV_MISSION_INVALID_PARAM5_X,
            "x (north or latitude)",
        ),
        // Infinity is no position either: the robot would wait in AUTO for ever.
        (
            local(f32::INFINITY, 1.0),
            MAV_MISSION_INVALID_PARAM5_X,
            "x (north or latitude)",
        ),
        (
            local(1.0, f32::NEG_INFINITY),
            MAV_MISSION_INVALID_PARAM6_Y,
            "y (east or longitude)",
        ),
        (
            global(214.7, 8.0),
            MAV_MISSION_INVALID_PARAM5_X,
            "x (north or latitude)",
        ),
        (
            global(47.0, -181.0),
            MAV_MISSION_INVALID_PARAM6_Y,
            "y (east or longitude)",
        ),
    ] {
        let (mut lb, _) = setup("paper", Config::default());
        lb.run_until(0.2, |_| false);
        lb.send_ground(&mission_count(1, MavMissionType::MAV_MISSION_TYPE_MISSION));
        lb.send_ground(&item);
        assert_eq!(last_ack(&lb), Some(result), "{item:?}");
        let text = format!("mission item 0 refused: {why} is not a position");
        assert!(texts(&lb).contains(&text), "{:?}", texts(&lb));
        assert!(lb.vehicle.mission().is_empty());
    }
}

#[test]
fn the_last_item_sent_again_after_an_upload_gets_its_ack_again() {
    // The station did not hear the MISSION_ACK ACCEPTED and sends the last item again: it
    // hears the ACK again, and the mission stays as it was.
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    let s = w.start;
    let pts = [
        (s.x + 1.0, s.y),
        (s.x + 1.0, s.y + 1.0),
        (s.x + 2.0, s.y + 1.0),
    ];
    upload(&mut lb, &pts);
    let mission = lb.vehicle.mission().to_vec();
    assert_eq!(mission.len(), 3);
    let answers = |lb: &Loopback| {
        lb.ground_rx
            .iter()
            .filter_map(|(_, m)| match m {
                MavMessage::MISSION_ACK(a) => {
                    assert_eq!((a.target_system, a.target_component), (255, 190));
                    Some(format!("ack {:?}", a.mavtype))
                }
                MavMessage::MISSION_REQUEST_INT(r) => Some(format!("request {}", r.seq)),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    let accepted = "ack MAV_MISSION_ACCEPTED".to_string();
    let before = answers(&lb);
    assert_eq!(before.last(), Some(&accepted));
    lb.run_until(lb.now + 1.0, |_| false);
    lb.send_ground(&at(2, pts[2]));
    // Again, a while later, and with the item changed on the way: the ACK, and the mission
    // as it was uploaded.
    lb.run_until(lb.now + 5.0, |_| false);
    lb.send_ground(&at(2, (s.x + 3.0, s.y)));
    let mut expected = before.clone();
    expected.extend([accepted.clone(), accepted.clone()]);
    assert_eq!(answers(&lb), expected);
    assert_eq!(lb.vehicle.mission(), &mission[..]);
    // An item other than the last gets no answer.
    lb.send_ground(&at(1, pts[1]));
    assert_eq!(answers(&lb), expected);
    // Once another mission transaction has begun (a download here), the upload is over.
    lb.send_ground(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            ..Default::default()
        },
    ));
    lb.send_ground(&at(2, pts[2]));
    assert_eq!(answers(&lb), expected);
    assert_eq!(lb.vehicle.mission(), &mission[..]);
}

#[test]
fn mission_upload_retries_then_gives_up() {
    let (mut lb, _) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&mission_count(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
    lb.run_until(20.0, |_| false);
    let requests: Vec<(f64, u16)> = lb
        .ground_rx
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::MISSION_REQUEST_INT(r) => Some((*t, r.seq)),
            _ => None,
        })
        .collect();
    let rt = RuntimeParams::default();
    assert_eq!(requests.len(), rt.mission_retries as usize);
    assert!(requests.iter().all(|r| r.1 == 0));
    for pair in requests.windows(2) {
        assert!((pair[1].0 - pair[0].0 - rt.mission_item_timeout_s).abs() < 0.05);
    }
    assert!(lb.ground_rx.iter().any(|(_, m)| matches!(m,
        MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_OPERATION_CANCELLED)));
    assert!(has_text(&lb, "mission upload timed out"));
    assert!(lb.vehicle.mission().is_empty());
}

#[test]
fn board_silence_stops_the_wheels_within_half_a_second_and_recovers() {
    let (mut lb, _) = driving_in_paper(4.0);
    let lost = lb.now;
    lb.board.go_silent(lost + 2.0);
    run_with_heartbeats(&mut lb, lost + 2.0, |_| false);
    let after: Vec<_> = lb
        .commands
        .iter()
        .filter(|c| c.0 >= lost + 0.5 + 1e-3)
        .collect();
    assert!(!after.is_empty());
    assert!(after
        .iter()
        .filter(|c| c.0 < lost + 2.0)
        .all(|c| c.1 == 0.0 && c.2 == 0.0));
    // Zero commands keep coming at the control rate while the board is silent.
    let zeros = after.iter().filter(|c| c.0 < lost + 2.0).count();
    assert!(zeros >= 60, "{zeros} zero commands in 1.5 s");
    assert!(has_text(&lb, "failsafe: board silent"));
    assert!(!lb.vehicle.board_ok() || lb.now >= lost + 2.0);
    run_with_heartbeats(&mut lb, lost + 4.0, |_| false);
    assert!(lb.vehicle.board_ok());
    assert!(has_text(&lb, "board readings back"));
    assert!(moving_lately(&lb, 10));
    assert_eq!(lb.vehicle.stats().board_failsafes, 1);
}

/// A fault on the board line that drops sonar `id`'s readings (`None`), or sends each as
/// `Some((current_distance, min_distance))` in cm: below its minimum distance (what a board
/// sends for a failed ping), or above the board's minimum but closer than the configured
/// `sonar.min_range` (5 cm), which the navigator cannot take.
fn sonar_fault(id: u8, reading: Option<(u16, u16)>) -> robot::loopback::LineFault {
    let mut enc = robot::codec::Encoder::new(1, robot::vehicle::BOARD_COMPONENT);
    Box::new(move |_, bytes| {
        let mut dec = Decoder::new();
        dec.push(&bytes);
        let mut out = Vec::new();
        while let Some(f) = dec.next_frame() {
            match f.message() {
                Ok(MavMessage::DISTANCE_SENSOR(mut d)) if d.id == id => {
                    if let Some((current, min)) = reading {
                        d.current_distance = current;
                        d.min_distance = min;
                        out.extend(enc.encode(&MavMessage::DISTANCE_SENSOR(d), 0));
                    }
                }
                _ => out.extend_from_slice(f.bytes()),
            }
        }
        out
    })
}

/// A fault on the board line that drops its HEARTBEATs, or sends its WHEEL_DISTANCEs with a
/// count of 1 (no right wheel).
fn board_fault(heartbeats: bool) -> robot::loopback::LineFault {
    let mut enc = robot::codec::Encoder::new(1, robot::vehicle::BOARD_COMPONENT);
    Box::new(move |_, bytes| {
        let mut dec = Decoder::new();
        dec.push(&bytes);
        let mut out = Vec::new();
        while let Some(f) = dec.next_frame() {
            match f.message() {
                Ok(MavMessage::HEARTBEAT(_)) if heartbeats => {}
                Ok(MavMessage::WHEEL_DISTANCE(mut w)) if !heartbeats => {
                    w.count = 1;
                    out.extend(enc.encode(&MavMessage::WHEEL_DISTANCE(w), 0));
                }
                _ => out.extend_from_slice(f.bytes()),
            }
        }
        out
    })
}

#[test]
fn a_board_failsafe_says_what_stopped_when_the_rest_still_comes() {
    // The wheels stop either way; the text said "board silent" while readings still came.
    for (heartbeats, said, within) in [
        (true, "failsafe: board heartbeat lost", 2.5),
        (false, "failsafe: no wheel readings", 1.0),
    ] {
        let (mut lb, _) = driving_in_paper(4.0);
        let t0 = lb.now;
        lb.fault = Some(board_fault(heartbeats));
        run_with_heartbeats(&mut lb, t0 + within, |_| false);
        assert!(has_text(&lb, said), "{said}: {:?}", texts(&lb));
        assert!(!has_text(&lb, "board silent"), "{said}: {:?}", texts(&lb));
        assert!(stopped_lately(&lb, 10), "{said}");
    }
}

#[test]
fn a_sonar_silent_or_invalid_for_half_a_second_stops_the_wheels_until_it_reads_again() {
    // Silent, or below its minimum distance.
    for invalid in [None, Some((0, 5))] {
        let (mut lb, _) = driving_in_paper(4.0);
        let lost = lb.now;
        lb.fault = Some(sonar_fault(3, invalid));
        run_with_heartbeats(&mut lb, lost + 1.0, |_| false);
        assert!(
            lb.commands
                .iter()
                .filter(|c| c.0 >= lost + 0.5 + 0.05)
                .all(|c| c.1 == 0.0 && c.2 == 0.0),
            "{invalid:?}: the wheels run on with sonar 3 unseen"
        );
        assert!(
            has_text(&lb, "failsafe: sonar 3 gives no valid reading"),
            "{:?}",
            texts(&lb)
        );
        lb.fault = None;
        run_with_heartbeats(&mut lb, lost + 2.5, |_| false);
        assert!(has_text(&lb, "board readings back"));
        assert!(moving_lately(&lb, 10), "{invalid:?}");
    }
}

#[test]
fn an_echo_closer_than_the_navigator_sees_is_an_obstacle_there_and_stops_the_robot_at_once() {
    // The front sonar reads 3 cm, or 0 cm, from a board whose minimum lets them through: below
    // the 5 cm the navigator's sonars read from, so it dropped them and the robot drove on into
    // the echo. They are echoes at 5 cm now: the front stop acts within a few steps, with no
    // failsafe (the readings are valid), and the obstacle is in the map ahead.
    // Whether the map holds an obstacle within two cells of the robot's centre.
    let near = |lb: &Loopback| {
        let p = lb.vehicle.pose();
        let s = lb.vehicle.navigator().config().grid.cell_size;
        let (cx, cy) = ((p.x / s).floor() as i64, (p.y / s).floor() as i64);
        (-2..=2)
            .any(|dx| (-2..=2).any(|dy| lb.vehicle.navigator().map().is_obstacle(cx + dx, cy + dy)))
    };
    for close in [(3, 2), (0, 0)] {
        let (mut lb, _) = driving_in_paper(4.0);
        let t0 = lb.now;
        assert!(
            !near(&lb),
            "{close:?}: an obstacle near the robot before the fault"
        );
        lb.fault = Some(sonar_fault(0, Some(close)));
        run_with_heartbeats(&mut lb, t0 + 1.0, |_| false);
        let forward: Vec<f32> = lb
            .commands
            .iter()
            .filter(|c| c.0 >= t0 + 0.1)
            .map(|c| c.1 + c.2)
            .collect();
        assert!(!forward.is_empty());
        assert!(
            forward.iter().all(|&f| f <= 1e-6),
            "{close:?}: driving forward into the echo: {forward:?}"
        );
        assert!(!has_text(&lb, "gives no valid reading"), "{:?}", texts(&lb));
        // An obstacle against the robot (it may have turned in place since).
        assert!(near(&lb), "{close:?}: no obstacle near the robot");
    }
}

#[test]
fn shutting_down_while_driving_commands_the_wheels_to_zero_and_says_so() {
    let (mut lb, _) = driving_in_paper(3.0);
    let now = lb.now;
    lb.vehicle.shutdown(now);
    let sent: Vec<_> = std::iter::from_fn(|| lb.vehicle.poll_transmit()).collect();
    let zero = sent.iter().any(|tx| {
        matches!(&tx.body, robot::vehicle::Body::Msg(MavMessage::SET_ACTUATOR_CONTROL_TARGET(c))
            if c.controls[0] == 0.0 && c.controls[1] == 0.0)
    });
    assert!(zero, "no zero wheel command on the way out");
    let mut joiner = robot::gcs::TextJoiner::default();
    let said = sent.iter().any(|tx| match &tx.body {
        robot::vehicle::Body::Msg(MavMessage::STATUSTEXT(t)) => {
            joiner.push(t).is_some_and(|s| s.contains("shutting down"))
        }
        _ => false,
    });
    assert!(said);
}

#[test]
fn a_board_restart_keeps_the_pose_and_the_goal_is_reached() {
    let (mut lb, w) = driving_in_paper(8.0);
    let travelled = lb.board.plant().wheel_distances();
    assert!(travelled.0 > 1.0 && travelled.1 > 1.0, "{travelled:?}");
    // The board reboots: its clock and wheel-distance counters start again from zero. Taken
    // as travel, that would put the believed pose metres back along the path.
    lb.board.restart(lb.now);
    run_with_heartbeats(&mut lb, 120.0, |lb| has_text(lb, "goal reached"));
    assert!(
        has_text(&lb, "odometry: wheel counts restarted"),
        "texts: {:?}",
        texts(&lb)
    );
    assert_eq!(lb.vehicle.stats().odometry_refused, 1);
    assert!(has_text(&lb, "goal reached"), "texts: {:?}", texts(&lb));
    let (p, b) = (lb.board.plant().true_pose(), lb.vehicle.pose());
    assert!(
        p.distance_to(b.x, b.y) < 0.1,
        "believed {b:?}, true {p:?}: the restart moved the dead reckoning"
    );
    assert!(p.distance_to(w.goal.0, w.goal.1) < 0.5, "true pose {p:?}");
    assert!(!lb.board.plant().collided());
}

#[test]
fn wheel_readings_that_are_all_refused_stop_the_wheels_and_the_pose_holds() {
    let (mut lb, _) = driving_in_paper(4.0);
    // The encoder line breaks for 2 s: every WHEEL_DISTANCE is garbage, the rest is good.
    let broke = lb.now;
    lb.board.garble_wheels(broke + 2.0);
    run_with_heartbeats(&mut lb, broke + 2.0, |_| false);
    assert!(
        has_text(&lb, "failsafe: wheel readings refused, wheels stopped"),
        "{:?}",
        texts(&lb)
    );
    // Stopped within the board timeout and a cycle, until the readings came back.
    assert!(lb
        .commands
        .iter()
        .filter(|c| c.0 > broke + 0.55 && c.0 < broke + 2.0)
        .all(|c| c.1 == 0.0 && c.2 == 0.0));
    assert!(lb.vehicle.stats().odometry_refused >= 90);
    run_with_heartbeats(&mut lb, broke + 4.0, |_| false);
    assert!(has_text(&lb, "board readings back"));
    assert!(moving_lately(&lb, 10));
    // The half second driven blind is taken from the first good reading: the pose holds.
    let (p, b) = (lb.board.plant().true_pose(), lb.vehicle.pose());
    assert!(p.distance_to(b.x, b.y) < 0.01, "believed {b:?}, true {p:?}");
}

#[test]
fn ground_silence_holds_and_the_heartbeat_resumes() {
    let (mut lb, w) = setup("paper", Config::default());
    guided_to(&mut lb, w.goal);
    run_with_heartbeats(&mut lb, 2.0, |_| false);
    let last_hb = lb.now;
    lb.run_until(last_hb + 4.9, |_| false);
    assert_eq!(
        lb.vehicle.mode(),
        Mode::Guided,
        "{:?} at {}",
        texts(&lb),
        lb.now
    );
    lb.run_until(last_hb + 5.2, |_| false);
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    assert!(has_text(&lb, "ground link lost"));
    lb.run_until(last_hb + 6.0, |_| false);
    assert!(stopped_lately(&lb, 20));
    lb.send_ground(&heartbeat());
    assert_eq!(lb.vehicle.mode(), Mode::Guided);
    assert!(has_text(&lb, "GUIDED resumed"));
    run_with_heartbeats(&mut lb, last_hb + 8.0, |_| false);
    assert!(moving_lately(&lb, 10));
}

#[test]
fn a_mode_set_while_the_ground_link_is_lost_holds_again_after_the_ground_timeout() {
    // GUIDED (a new goal with it) or MISSION_START after a ground-loss hold, still without a
    // heartbeat: the robot drives for the ground timeout at most, then holds again, and says so.
    let count_lost = |lb: &Loopback| {
        texts(lb)
            .iter()
            .filter(|t| t.starts_with("failsafe: ground link lost"))
            .count()
    };
    let timeout = RuntimeParams::default().ground_timeout_s;
    for restart in ["guided", "mission start"] {
        let (mut lb, w) = setup("paper", Config::default());
        lb.run_until(0.2, |_| false);
        lb.send_ground(&heartbeat());
        let s = w.start;
        upload(&mut lb, &[(s.x + 1.0, s.y), w.goal]);
        guided_to(&mut lb, w.goal);
        run_with_heartbeats(&mut lb, 2.0, |_| false);
        let last_hb = lb.now;
        lb.run_until(last_hb + timeout + 0.2, |_| false);
        assert_eq!(lb.vehicle.mode(), Mode::Hold, "{restart}: {:?}", texts(&lb));
        assert_eq!(count_lost(&lb), 1);
        let t0 = lb.now;
        if restart == "guided" {
            lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0));
            lb.send_ground(&position_target(w.goal.0, w.goal.1));
            assert_eq!(lb.vehicle.mode(), Mode::Guided);
        } else {
            lb.send_ground(&command(MavCmd::MAV_CMD_MISSION_START, 0.0, 0.0));
            assert_eq!(lb.vehicle.mode(), Mode::Auto);
        }
        assert!(
            has_text(&lb, "ground link still lost: ")
                && has_text(&lb, " for 5 s at most without a heartbeat"),
            "{restart}: {:?}",
            texts(&lb)
        );
        lb.run_until(t0 + timeout - 0.1, |_| false);
        assert!(moving_lately(&lb, 10), "{restart}: it drives until then");
        lb.run_until(t0 + timeout + 0.2, |_| false);
        assert_eq!(lb.vehicle.mode(), Mode::Hold, "{restart}: {:?}", texts(&lb));
        assert_eq!(count_lost(&lb), 2, "{restart}: {:?}", texts(&lb));
        let held = lb.board.plant().true_pose();
        lb.run_until(t0 + 12.0, |_| false);
        assert!(stopped_lately(&lb, 50), "{restart}: still held");
        let p = lb.board.plant().true_pose();
        assert!(p.distance_to(held.x, held.y) < 0.05, "{restart}: {p:?}");
        assert_eq!(lb.vehicle.mode(), Mode::Hold);
        // The heartbeat takes it up again, as after the first hold.
        lb.send_ground(&heartbeat());
        assert_ne!(lb.vehicle.mode(), Mode::Hold, "{restart}: {:?}", texts(&lb));
    }
}

#[test]
fn a_hold_or_pause_given_during_a_ground_loss_hold_stays_when_the_link_is_back() {
    // The operator's HOLD (or pause) during the failsafe is the operator's: the heartbeat that
    // comes back does not drive the robot off again. A pause goes on at a continue.
    let timeout = RuntimeParams::default().ground_timeout_s;
    for given in ["hold", "pause"] {
        let (mut lb, w) = setup("paper", Config::default());
        guided_to(&mut lb, w.goal);
        run_with_heartbeats(&mut lb, 2.0, |_| false);
        let last_hb = lb.now;
        lb.run_until(last_hb + timeout + 0.2, |_| false);
        assert_eq!(lb.vehicle.mode(), Mode::Hold, "{given}: {:?}", texts(&lb));
        let (cmd, p1, p2) = match given {
            "hold" => (MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 4.0),
            _ => (MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, 0.0, 0.0),
        };
        lb.send_ground(&command(cmd, p1, p2));
        assert_eq!(
            acks(&lb).last(),
            Some(&(cmd, MavResult::MAV_RESULT_ACCEPTED))
        );
        lb.send_ground(&heartbeat());
        let t = lb.now + 5.0;
        run_with_heartbeats(&mut lb, t, |_| false);
        assert_eq!(lb.vehicle.mode(), Mode::Hold, "{given}: {:?}", texts(&lb));
        assert!(stopped_lately(&lb, 100), "{given}: still held");
        assert!(
            has_text(&lb, "ground link back"),
            "{given}: {:?}",
            texts(&lb)
        );
        assert!(
            !has_text(&lb, "GUIDED resumed"),
            "{given}: {:?}",
            texts(&lb)
        );
        let pause = MavCmd::MAV_CMD_DO_PAUSE_CONTINUE;
        lb.send_ground(&command(pause, 1.0, 0.0));
        if given == "hold" {
            assert_eq!(
                acks(&lb).last(),
                Some(&(pause, MavResult::MAV_RESULT_DENIED))
            );
            assert_eq!(lb.vehicle.mode(), Mode::Hold);
        } else {
            assert!(has_text(&lb, "paused: holding (GUIDED paused)"));
            assert_eq!(
                acks(&lb).last(),
                Some(&(pause, MavResult::MAV_RESULT_ACCEPTED))
            );
            assert_eq!(lb.vehicle.mode(), Mode::Guided);
            let (gx, gy) = lb.vehicle.goal().expect("the goal kept");
            assert!((gx - w.goal.0).abs() < 1e-5 && (gy - w.goal.1).abs() < 1e-5);
            let t = lb.now + 2.0;
            run_with_heartbeats(&mut lb, t, |_| false);
            assert!(moving_lately(&lb, 10), "on with the goal at the continue");
        }
    }
}

#[test]
fn heartbeats_from_other_vehicles_or_in_the_robots_name_do_not_keep_the_ground_link() {
    let (mut lb, w) = setup("paper", Config::default());
    guided_to(&mut lb, w.goal);
    run_with_heartbeats(&mut lb, 2.0, |_| false);
    let last_hb = lb.now;
    let rover = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GROUND_ROVER,
        ..Default::default()
    });
    // Another rover on the network, and a ground station's heartbeat sent as this robot.
    while lb.now < last_hb + 5.5 {
        let t = lb.now + 0.5;
        lb.run_until(t, |_| false);
        let now = lb.now;
        lb.vehicle.handle_ground(now, 2, 1, &rover);
        lb.vehicle.handle_ground(now, 1, 1, &heartbeat());
    }
    assert_eq!(lb.vehicle.mode(), Mode::Hold, "{:?}", texts(&lb));
    assert!(has_text(&lb, "ground link lost"));
    // The ground station's own heartbeat, from another system id than 255 too, brings it back.
    let now = lb.now;
    lb.vehicle.handle_ground(now, 254, 190, &heartbeat());
    assert_eq!(lb.vehicle.mode(), Mode::Guided);
}

#[test]
fn ground_silence_with_continue_carries_on() {
    let w = World::builtin("paper", 1).expect("world");
    let cfg = Config::default();
    let rt = RuntimeParams {
        start: [w.start.x, w.start.y, w.start.theta],
        ground_loss_action: robot::params::GroundLossAction::Continue,
        ..RuntimeParams::default()
    };
    let plant = Plant::in_world(models::sim::plant_for(&cfg), &w).expect("plant");
    let v = Vehicle::new(cfg, rt, 0.0).expect("vehicle");
    let mut lb = Loopback::new(v, VirtualBoard::new(plant, 50.0, 0.0), 0.0);
    guided_to(&mut lb, w.goal);
    lb.run_until(8.0, |_| false);
    assert_eq!(lb.vehicle.mode(), Mode::Guided);
    assert!(moving_lately(&lb, 10));
}

/// The PARAM_VALUE messages the ground has received, as (index, id, value, count).
fn param_values(lb: &Loopback) -> Vec<(u16, String, f32, u16)> {
    lb.ground_rx
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::PARAM_VALUE(p) => Some((
                p.param_index,
                p.param_id.to_str().unwrap_or("").to_string(),
                p.param_value,
                p.param_count,
            )),
            _ => None,
        })
        .collect()
}

#[test]
fn parameters_are_listed_read_and_set_and_a_set_timeout_acts() {
    let (mut lb, w) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    lb.send_ground(&param_request_list());
    let list = param_values(&lb);
    let n = robot::mavparams::PARAMS.len();
    assert_eq!(list.len(), n);
    for (i, (index, id, _, count)) in list.iter().enumerate() {
        assert_eq!((*index as usize, *count as usize), (i, n));
        assert_eq!(id, robot::mavparams::PARAMS[i].id);
    }
    let value = |lb: &Loopback, id: &str| {
        param_values(lb)
            .iter()
            .rev()
            .find(|p| p.1 == id)
            .map(|p| p.2)
    };
    assert_eq!(value(&lb, "GCS_TIMEOUT"), Some(5.0));
    assert_eq!(value(&lb, "WHEEL_BASE"), Some(0.4));
    // Read by id (index -1) and by index; an unknown id gets no answer.
    let read = |id: &str, index: i16| param_request_read(index, id);
    lb.send_ground(&read("SONAR_COUNT", -1));
    assert_eq!(param_values(&lb).last().map(|p| p.2), Some(16.0));
    lb.send_ground(&read("", 0));
    assert_eq!(
        param_values(&lb).last().map(|p| p.1.as_str()),
        Some("CTRL_RATE_HZ")
    );
    let before = param_values(&lb).len();
    lb.send_ground(&read("NO_SUCH_PARAM", -1));
    lb.send_ground(&read("", n as i16));
    lb.send_ground(&param_set("NO_SUCH_PARAM", 1.0));
    assert_eq!(param_values(&lb).len(), before);
    // A bad value and a read-only parameter are refused with a STATUSTEXT; the answer holds
    // the value kept.
    lb.send_ground(&param_set("GCS_TIMEOUT", f32::NAN));
    assert_eq!(value(&lb, "GCS_TIMEOUT"), Some(5.0));
    assert!(
        has_text(&lb, "GCS_TIMEOUT: NaN is out of range"),
        "{:?}",
        texts(&lb)
    );
    lb.send_ground(&param_set("WHEEL_BASE", 0.5));
    assert_eq!(value(&lb, "WHEEL_BASE"), Some(0.4));
    assert!(has_text(&lb, "WHEEL_BASE is read-only"));
    // A control rate below 5 Hz would leave the board's 0.5 s watchdog without commands
    // between steps: refused, as on the command line and in the file (1 Hz was taken).
    lb.send_ground(&param_set("CTRL_RATE_HZ", 1.0));
    assert_eq!(value(&lb, "CTRL_RATE_HZ"), Some(50.0));
    assert!(
        has_text(&lb, "CTRL_RATE_HZ: 1 is out of range"),
        "{:?}",
        texts(&lb)
    );
    // A good value is taken and acts: the ground failsafe now holds after 2 s of silence.
    lb.send_ground(&param_set("GCS_TIMEOUT", 2.0));
    assert_eq!(value(&lb, "GCS_TIMEOUT"), Some(2.0));
    guided_to(&mut lb, w.goal);
    run_with_heartbeats(&mut lb, 3.0, |_| false);
    let last_hb = lb.now;
    lb.run_until(last_hb + 1.8, |_| false);
    assert_eq!(lb.vehicle.mode(), Mode::Guided);
    lb.run_until(last_hb + 2.2, |_| false);
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    assert!(has_text(&lb, "ground link lost"));
}

#[test]
fn file_transfer_requests_get_a_nak_at_once() {
    let (mut lb, _) = setup("paper", Config::default());
    lb.run_until(0.2, |_| false);
    // OpenFileRO (opcode 4) of the parameter file, sequence 7, session 2.
    let mut payload = [0u8; 251];
    payload[..2].copy_from_slice(&7u16.to_le_bytes());
    payload[2] = 2;
    payload[3] = 4;
    let name = b"@PARAM/param.pck";
    payload[4] = name.len() as u8;
    payload[12..12 + name.len()].copy_from_slice(name);
    let ftp = |payload| {
        MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: 1,
            target_component: 1,
            payload,
        })
    };
    lb.send_ground(&ftp(payload));
    let Some((_, MavMessage::FILE_TRANSFER_PROTOCOL(r))) = lb.ground_rx.last() else {
        panic!("no answer: {:?}", lb.ground_rx.last());
    };
    assert_eq!((r.target_system, r.target_component), (255, 190));
    let p = &r.payload;
    assert_eq!(
        u16::from_le_bytes([p[0], p[1]]),
        8,
        "the next sequence number"
    );
    assert_eq!(
        (p[2], p[3], p[4], p[5], p[12]),
        (2, 129, 1, 4, 7),
        "NAK UnknownCommand"
    );
    // A reply is not answered.
    let n = lb.ground_rx.len();
    payload[3] = 129;
    lb.send_ground(&ftp(payload));
    assert_eq!(lb.ground_rx.len(), n);
}

#[test]
fn a_trap_holds_with_a_statustext_and_no_item_reached() {
    let cfg = Config {
        planner: PlannerKind::Paper,
        ..Config::default()
    };
    let (mut lb, w) = setup("u-trap", cfg);
    lb.run_until(0.2, |_| false);
    lb.send_ground(&heartbeat());
    upload(&mut lb, &[w.goal]);
    arm_and_auto(&mut lb);
    run_with_heartbeats(&mut lb, 200.0, |lb| has_text(lb, "trapped"));
    assert!(has_text(&lb, "trapped"), "{:?}", texts(&lb));
    assert_eq!(lb.vehicle.mode(), Mode::Hold);
    assert!(!lb
        .ground_rx
        .iter()
        .any(|(_, m)| matches!(m, MavMessage::MISSION_ITEM_REACHED(_))));
    lb.run_until(lb.now + 1.0, |_| false);
    assert!(stopped_lately(&lb, 20));
}

#[test]
fn a_goal_beyond_the_maps_limit_is_refused_with_a_statustext_and_a_good_one_is_taken_after() {
    let (mut lb, w) = setup("paper", Config::default());
    // A goal in the wrong frame or with a typo: a million kilometres away.
    guided_to(&mut lb, (1e9, 0.0));
    run_with_heartbeats(&mut lb, 5.0, |lb| has_text(lb, "out of reach"));
    assert!(
        has_text(&lb, "trapped: goal out of reach"),
        "{:?}",
        texts(&lb)
    );
    lb.run_until(lb.now + 1.0, |_| false);
    assert!(stopped_lately(&lb, 20));
    // The robot is still there and takes the next goal.
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0));
    lb.send_ground(&position_target(w.goal.0, w.goal.1));
    let until = lb.now + 3.0;
    run_with_heartbeats(&mut lb, until, |_| false);
    assert_eq!(lb.vehicle.mode(), Mode::Guided);
    assert!(moving_lately(&lb, 20));
}

#[test]
fn garbage_on_the_board_line_is_survived_and_counted() {
    let (mut lb, w) = setup("paper", Config::default());
    let mut rng = models::rng::Rng::new(7);
    let mut n = 0u64;
    lb.fault = Some(Box::new(move |_t, bytes: Vec<u8>| {
        n += 1;
        let mut out = Vec::new();
        // Random bytes, a corrupted copy and a truncated copy of the cycle, then the cycle.
        for _ in 0..(rng.next_u64() % 64) {
            out.push((rng.next_u64() & 0xff) as u8);
        }
        if n.is_multiple_of(3) && bytes.len() > 40 {
            let mut bad = bytes[..40].to_vec();
            bad[20] ^= 0xa5;
            out.extend(bad);
            out.extend(&bytes[..17]);
        }
        if n.is_multiple_of(50) {
            // A burst: a second's worth of line at 115200 baud.
            for _ in 0..11_520 {
                out.push((rng.next_u64() & 0xff) as u8);
            }
        }
        out.extend(bytes);
        out
    }));
    guided_to(&mut lb, w.goal);
    run_with_heartbeats(&mut lb, 120.0, |lb| has_text(lb, "goal reached"));
    assert!(has_text(&lb, "goal reached"));
    let st = lb.board_decoder().stats();
    assert!(st.bad_frames > 100 && st.bytes_skipped > 100_000, "{st:?}");
    // No valid frame was lost: every board frame sent arrived.
    assert_eq!(st.frames as usize, lb.board_stream.len());
}

#[test]
fn a_replayed_board_stream_gives_the_navigators_wheel_commands() {
    let (mut lb, w) = setup("paper", Config::default());
    lb.send_ground(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 21196.0));
    lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0));
    lb.send_ground(&position_target(w.goal.0, w.goal.1));
    run_with_heartbeats(&mut lb, 10.0, |_| false);
    // The navigator fed the recorded readings directly, stepped at each WHEEL_DISTANCE.
    let cfg = Config::default();
    let mut nav = Navigator::new(cfg.clone()).expect("navigator");
    let mut odo = Odometry::new(w.start, cfg.robot.wheel_base);
    let mut ranges = vec![f64::NAN; cfg.sonar.mounts.len()];
    let mut dec = Decoder::new();
    let mut last: Option<f64> = None;
    let mut expected = Vec::new();
    for (t, bytes) in &lb.board_stream {
        dec.push(bytes);
        while let Some(f) = dec.next_frame() {
            match f.message().expect("decodes") {
                MavMessage::DISTANCE_SENSOR(d) => {
                    ranges[d.id as usize] = if d.current_distance > d.max_distance {
                        cfg.sonar.max_range
                    } else {
                        d.current_distance as f64 / 100.0
                    }
                }
                MavMessage::WHEEL_DISTANCE(wd) => {
                    odo.update(wd.distance[0], wd.distance[1]);
                    let dt = last.map_or(0.02, |l| (t - l).clamp(1e-3, 0.1));
                    last = Some(*t);
                    let out = nav.step(
                        &NavInputs {
                            pose: odo.pose(),
                            goal: Some(w.goal),
                            ranges: &ranges,
                        },
                        dt,
                    );
                    let m = cfg.robot.max_wheel_speed;
                    expected.push((
                        *t,
                        (out.left / m).clamp(-1.0, 1.0) as f32,
                        (out.right / m).clamp(-1.0, 1.0) as f32,
                    ));
                }
                _ => {}
            }
        }
    }
    // The runtime's commands at the same instants (the zero commands of idle ticks aside).
    let got: Vec<_> = lb
        .commands
        .iter()
        .filter(|c| expected.iter().any(|e| e.0 == c.0))
        .copied()
        .collect();
    assert!(expected.len() > 400);
    assert_eq!(got, expected);
    assert!(expected.iter().any(|e| e.1 != 0.0));
}

fn wheel(time_usec: u64, d: f64) -> MavMessage {
    let mut distance = [0.0; 16];
    distance[0] = d;
    distance[1] = d;
    MavMessage::WHEEL_DISTANCE(WHEEL_DISTANCE_DATA {
        time_usec,
        distance,
        count: 2,
    })
}

#[test]
fn two_board_cycles_read_together_make_two_steps_by_the_boards_clock() {
    let cfg = Config::default();
    let n = cfg.sonar.mounts.len();
    let mut v = Vehicle::new(cfg, RuntimeParams::default(), 0.0).expect("vehicle");
    let board_hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GENERIC,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let sonars = |v: &mut Vehicle, now: f64| {
        for id in 0..n {
            v.handle_board(
                now,
                1,
                158,
                &MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
                    time_boot_ms: 0,
                    min_distance: 2,
                    max_distance: 300,
                    current_distance: 150,
                    mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_ULTRASOUND,
                    id: id as u8,
                    orientation: MavSensorOrientation::MAV_SENSOR_ROTATION_NONE,
                    covariance: 0,
                    ..Default::default()
                }),
            );
        }
    };
    v.handle_board(0.0, 1, 158, &board_hb);
    sonars(&mut v, 0.0);
    v.handle_board(0.0, 1, 158, &wheel(1_000_000, 0.0));
    assert_eq!(v.stats().steps, 1);
    // A late read: the next two cycles (20 ms apart on the board) arrive at the same instant.
    sonars(&mut v, 0.045);
    v.handle_board(0.045, 1, 158, &wheel(1_020_000, 0.001));
    sonars(&mut v, 0.045);
    v.handle_board(0.045, 1, 158, &wheel(1_040_000, 0.002));
    assert_eq!(v.stats().steps, 3);
    // The same cycle again (a duplicate frame) makes no step.
    v.handle_board(0.046, 1, 158, &wheel(1_040_000, 0.002));
    assert_eq!(v.stats().steps, 3);
    // A board that sends no time falls back to the arrival time.
    v.handle_board(0.050, 1, 158, &wheel(0, 0.003));
    assert_eq!(v.stats().steps, 3, "5 ms after the last step is too soon");
    v.handle_board(0.070, 1, 158, &wheel(0, 0.004));
    assert_eq!(v.stats().steps, 4);
}

/// An f32 as a faulty or hostile ground station may send it.
fn wild_f32(rng: &mut models::rng::Rng) -> f32 {
    match rng.below(8) {
        0 => f32::NAN,
        1 => [f32::INFINITY, f32::NEG_INFINITY][rng.below(2) as usize],
        2 => [f32::MAX, -f32::MAX, 1e9, -1e9][rng.below(4) as usize],
        3 => rng.below(40) as f32 - 10.0,
        _ => rng.range(-10.0, 10.0) as f32,
    }
}

/// An i32 field (a scaled coordinate) as such a station may send it.
fn wild_i32(rng: &mut models::rng::Rng) -> i32 {
    match rng.below(4) {
        0 => [i32::MIN, i32::MAX][rng.below(2) as usize],
        1 => rng.next_u64() as i32,
        _ => rng.range(-100_000.0, 100_000.0) as i32,
    }
}

/// A well-formed ground message with fields drawn at random: the commands, modes, targets and
/// mission messages the robot handles, with NaN, infinities, extremes and wrong frames.
#[allow(deprecated)] // SET_MODE, MISSION_ITEM and older frames and commands: peers still send them.
fn wild_message(rng: &mut models::rng::Rng) -> MavMessage {
    let pick = |rng: &mut models::rng::Rng, n: usize| rng.below(n as u64) as usize;
    let frames = [
        MavFrame::MAV_FRAME_LOCAL_NED,
        MavFrame::MAV_FRAME_GLOBAL,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        MavFrame::MAV_FRAME_BODY_NED,
        MavFrame::MAV_FRAME_MISSION,
    ];
    let cmds = [
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        MavCmd::MAV_CMD_DO_SET_MODE,
        MavCmd::MAV_CMD_MISSION_START,
        MavCmd::MAV_CMD_GET_HOME_POSITION,
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        MavCmd::MAV_CMD_NAV_WAYPOINT,
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
        MavCmd::MAV_CMD_DO_REPOSITION,
        MavCmd::MAV_CMD_DO_SET_HOME,
    ];
    match rng.below(11) {
        0 => heartbeat(),
        1 | 2 => MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            // Half the time the flag that arms or selects a custom mode, so that the robot is
            // often armed and navigating while the rest goes on.
            param1: if rng.chance(0.5) { 1.0 } else { wild_f32(rng) },
            param2: if rng.chance(0.5) {
                [4.0, 10.0, 15.0, 0.0, 21196.0][pick(rng, 5)]
            } else {
                wild_f32(rng)
            },
            param3: wild_f32(rng),
            param4: wild_f32(rng),
            param5: wild_f32(rng),
            param6: wild_f32(rng),
            param7: wild_f32(rng),
            command: cmds[pick(rng, cmds.len())],
            target_system: 1,
            target_component: 1,
            confirmation: rng.below(3) as u8,
        }),
        3 => MavMessage::SET_MODE(SET_MODE_DATA {
            custom_mode: [0, 4, 10, 15, 11, u32::MAX][pick(rng, 6)],
            target_system: 1,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        }),
        4 | 5 => {
            let mut m = position_target(0.0, 0.0);
            if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) = &mut m {
                t.x = wild_f32(rng);
                t.y = wild_f32(rng);
                t.z = wild_f32(rng);
                if rng.chance(0.2) {
                    t.type_mask = PositionTargetTypemask::from_bits_truncate(rng.next_u64() as u16);
                }
                if rng.chance(0.2) {
                    t.coordinate_frame = frames[pick(rng, frames.len())];
                }
            }
            m
        }
        6 => MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
            x: rng.next_u64() as i16,
            y: rng.next_u64() as i16,
            z: rng.next_u64() as i16,
            r: rng.next_u64() as i16,
            buttons: 0,
            target: 1,
            ..Default::default()
        }),
        7 => mission_count(
            [0, 1, 3, 65535, rng.next_u64() as u16][pick(rng, 5)],
            MavMissionType::MAV_MISSION_TYPE_MISSION,
        ),
        8 => MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq: rng.below(5) as u16,
            frame: frames[pick(rng, frames.len())],
            command: cmds[pick(rng, cmds.len())],
            x: wild_i32(rng),
            y: wild_i32(rng),
            z: wild_f32(rng),
            param1: wild_f32(rng),
            // 2: a guided goal outside an upload.
            current: rng.below(3) as u8,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
        9 => MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
            seq: rng.below(5) as u16,
            frame: frames[pick(rng, frames.len())],
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            x: wild_f32(rng),
            y: wild_f32(rng),
            z: wild_f32(rng),
            current: rng.below(3) as u8,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
        _ => match rng.below(10) {
            8 => MavMessage::SET_POSITION_TARGET_GLOBAL_INT(SET_POSITION_TARGET_GLOBAL_INT_DATA {
                lat_int: wild_i32(rng),
                lon_int: wild_i32(rng),
                alt: wild_f32(rng),
                type_mask: if rng.chance(0.7) {
                    PositionTargetTypemask::from_bits_truncate(3576)
                } else {
                    PositionTargetTypemask::from_bits_truncate(rng.next_u64() as u16)
                },
                coordinate_frame: frames[pick(rng, frames.len())],
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
            9 => MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                command: cmds[pick(rng, cmds.len())],
                frame: frames[pick(rng, frames.len())],
                param1: if rng.chance(0.5) { 1.0 } else { wild_f32(rng) },
                param2: if rng.chance(0.5) { 1.0 } else { wild_f32(rng) },
                x: wild_i32(rng),
                y: wild_i32(rng),
                z: wild_f32(rng),
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
            4 => {
                let params = robot::mavparams::PARAMS;
                let id = if rng.chance(0.8) {
                    params[pick(rng, params.len())].id.to_string()
                } else {
                    (0..rng.below(17))
                        .map(|_| (rng.below(256) as u8) as char)
                        .collect()
                };
                param_set(&id, wild_f32(rng))
            }
            5 => {
                let mut b = [0u8; 16];
                for c in &mut b {
                    *c = rng.below(256) as u8;
                }
                MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                    param_index: rng.next_u64() as i16,
                    target_system: 1,
                    target_component: 1,
                    param_id: b.into(),
                })
            }
            6 => {
                let mut payload = [0u8; 251];
                for c in &mut payload {
                    *c = rng.below(256) as u8;
                }
                MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                    target_network: 0,
                    target_system: 1,
                    target_component: 1,
                    payload,
                })
            }
            7 => mission_count(
                rng.below(4) as u16,
                [
                    MavMissionType::MAV_MISSION_TYPE_FENCE,
                    MavMissionType::MAV_MISSION_TYPE_RALLY,
                    MavMissionType::MAV_MISSION_TYPE_ALL,
                ][pick(rng, 3)],
            ),
            0 => MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
                seq: rng.next_u64() as u16,
                target_system: 1,
                target_component: 1,
            }),
            1 => MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq: rng.next_u64() as u16,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
            2 => MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
            _ => MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
        },
    }
}

#[test]
fn wild_ground_messages_never_stop_the_robot_answering_or_give_bad_wheel_commands() {
    for seed in 0..6u64 {
        let (mut lb, w) = setup("paper", Config::default());
        lb.run_until(0.2, |_| false);
        let mut rng = models::rng::Rng::new(0xBAD + seed);
        // Forty seconds of a message every 50 ms on average, with ground heartbeats.
        run_injecting(&mut lb, 40.0, 0.05, |lb| {
            for _ in 0..rng.below(3) {
                let m = wild_message(&mut rng);
                lb.send_ground(&m);
            }
        });
        let at = format!("seed {seed}");
        assert!(commands_in_range(&lb), "{at}: a wheel command out of range");
        let beats = |lb: &Loopback| {
            lb.ground_rx
                .iter()
                .filter(|(_, m)| matches!(m, MavMessage::HEARTBEAT(_)))
                .count()
        };
        assert!(beats(&lb) >= 35, "{at}: {} heartbeats in 40 s", beats(&lb));
        // After all that, the operator sets the parameters back and a clean goal still drives
        // the robot.
        let (defaults, cfg) = (RuntimeParams::default(), Config::default());
        for p in robot::mavparams::PARAMS.iter().filter(|p| p.writable()) {
            lb.send_ground(&param_set(p.id, p.value(&defaults, &cfg)));
        }
        lb.send_ground(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
        lb.send_ground(&command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0));
        lb.send_ground(&position_target(w.goal.0, w.goal.1));
        let until = lb.now + 3.0;
        run_with_heartbeats(&mut lb, until, |_| false);
        assert_eq!(lb.vehicle.mode(), Mode::Guided, "{at}");
        assert!(moving_lately(&lb, 20), "{at}: {:?}", texts(&lb).last());
    }
}

/// A well-formed board message with fields drawn at random, as a faulty board may send it:
/// readings of unknown sonars, ranges beyond their limits, wheel distances that are NaN,
/// infinite, huge or negative, clocks that jump both ways.
fn wild_board_message(rng: &mut models::rng::Rng) -> MavMessage {
    let wild_f64 = |rng: &mut models::rng::Rng| match rng.below(6) {
        0 => f64::NAN,
        1 => [f64::INFINITY, f64::NEG_INFINITY][rng.below(2) as usize],
        2 => [f64::MAX, -f64::MAX, 1e9, -1e9, 0.0][rng.below(5) as usize],
        _ => rng.range(-50.0, 50.0),
    };
    match rng.below(3) {
        0 => MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
            time_boot_ms: rng.next_u64() as u32,
            min_distance: rng.next_u64() as u16,
            max_distance: rng.next_u64() as u16,
            current_distance: rng.next_u64() as u16,
            mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_ULTRASOUND,
            id: [rng.below(16) as u8, rng.next_u64() as u8][rng.below(2) as usize],
            orientation: MavSensorOrientation::MAV_SENSOR_ROTATION_NONE,
            covariance: 0,
            ..Default::default()
        }),
        1 => {
            let mut distance = [0.0; 16];
            for d in &mut distance {
                *d = wild_f64(rng);
            }
            MavMessage::WHEEL_DISTANCE(WHEEL_DISTANCE_DATA {
                time_usec: [0, u64::MAX, rng.next_u64(), rng.below(100_000_000)]
                    [rng.below(4) as usize],
                distance,
                count: rng.below(17) as u8,
            })
        }
        _ => heartbeat(),
    }
}

#[test]
fn wild_board_messages_never_give_bad_wheel_commands_nor_lose_the_pose() {
    for seed in 0..6u64 {
        let (mut lb, w) = setup("paper", Config::default());
        guided_to(&mut lb, w.goal);
        let mut rng = models::rng::Rng::new(0xB0A2D + seed);
        // Twenty seconds of the board's own cycles with a faulty message among them every
        // 100 ms on average.
        run_injecting(&mut lb, 20.0, 0.02, |lb| {
            if rng.chance(0.2) {
                let m = wild_board_message(&mut rng);
                lb.vehicle.handle_board(lb.now, 1, 158, &m);
            }
        });
        let at = format!("seed {seed}");
        assert!(commands_in_range(&lb), "{at}: a wheel command out of range");
        let b = lb.vehicle.pose();
        assert!(b.is_finite(), "{at}: pose {b:?}");
        // Every faulty travel was refused and no true one lost: dead reckoning kept to the true
        // pose (taking them, or each as a new reference, strays 0.1 to 0.3 m here).
        assert!(lb.vehicle.stats().odometry_refused > 20, "{at}");
        let p = lb.board.plant().true_pose();
        assert!(
            p.distance_to(b.x, b.y) < 0.01,
            "{at}: believed {b:?}, true {p:?}"
        );
        assert!(!lb.board.plant().collided(), "{at}");
    }
}
