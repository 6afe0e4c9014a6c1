//! The messages a ground station sends the robot, built in one place for `ground` and the tests.

use crate::frames::enu_to_ned;
use crate::vehicle::{ROBOT_COMPONENT, SYSTEM_ID};
use mavlink::dialects::common::*;

/// SET_POSITION_TARGET_LOCAL_NED's type mask for "position only" (x, y and z used).
pub const POSITION_ONLY_TYPE_MASK: u16 = 3576;

/// A ground station's HEARTBEAT (type GCS, no autopilot).
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A COMMAND_LONG to the robot with the first two parameters set, the others zero.
pub fn command(cmd: MavCmd, p1: f32, p2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: cmd,
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
        confirmation: 0,
    })
}

/// A goal for GUIDED: the world-frame (ENU) point (x, y) as a position-only
/// SET_POSITION_TARGET_LOCAL_NED to the robot.
pub fn position_target(x: f64, y: f64) -> MavMessage {
    let (n, e) = enu_to_ned(x, y);
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 0,
        x: n as f32,
        y: e as f32,
        z: 0.0,
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: 0.0,
        yaw_rate: 0.0,
        type_mask: PositionTargetTypemask::from_bits_truncate(POSITION_ONLY_TYPE_MASK),
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}
