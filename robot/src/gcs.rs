//! The messages a ground station sends the robot, built in one place for `ground` and the tests;
//! which changes of speed the robot takes, for the robot and `ground` alike; and the joining of
//! the robot's chunked STATUSTEXTs.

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

/// MISSION_COUNT to the robot: an upload of `count` items of `mission_type`.
pub fn mission_count(count: u16, mission_type: MavMissionType) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count,
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
        mission_type,
        ..Default::default()
    })
}

/// MISSION_REQUEST_LIST to the robot: a download of its mission.
pub fn mission_request_list() -> MavMessage {
    MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

/// MISSION_REQUEST_INT to the robot: item `seq` of a download of its mission.
pub fn mission_request_int(seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

/// MISSION_CLEAR_ALL to the robot: its mission cleared.
pub fn mission_clear_all() -> MavMessage {
    MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

/// MISSION_ACK to the robot: `result` of a download of its mission.
pub fn mission_ack(result: MavMissionResult) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
        mavtype: result,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        ..Default::default()
    })
}

/// The mission's item `seq` for the robot: a NAV_WAYPOINT at `x`, `y` in MISSION_ITEM_INT's
/// scaled units for `frame` (local NED: metres × 1e4; global: degrees × 1e7), the first one
/// current.
pub fn waypoint(seq: u16, frame: MavFrame, x: i32, y: i32) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x,
        y,
        z: 0.0,
        seq,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
        frame,
        current: (seq == 0) as u8,
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }
}

/// The mission's item `seq` for the robot: a DO_JUMP to item `to`, `repeat` times (−1: for
/// ever), in the mission frame.
pub fn jump(seq: u16, to: u16, repeat: i32) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        command: MavCmd::MAV_CMD_DO_JUMP,
        param1: f32::from(to),
        param2: repeat as f32,
        ..waypoint(seq, MavFrame::MAV_FRAME_MISSION, 0, 0)
    }
}

/// Whether a DO_JUMP's repeat (param 2) is one the robot takes: −1 (for ever) or a whole
/// number from 0 to 32767.
pub fn jump_repeat_taken(repeat: f32) -> bool {
    repeat.fract() == 0.0 && (-1.0..=32767.0).contains(&repeat)
}

/// Whether a DO_JUMP at item `seq` of a mission of `count` items may go to item `to` (param 1):
/// the whole number of another item of the mission.
pub fn jump_target_taken(to: f32, seq: u16, count: u16) -> bool {
    to.fract() == 0.0 && to >= 0.0 && to < f32::from(count) && to != f32::from(seq)
}

/// The mission's item `seq` for the robot: a NAV_RETURN_TO_LAUNCH (drive home), with no
/// position, in the mission frame.
pub fn return_to_launch(seq: u16) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
        frame: MavFrame::MAV_FRAME_MISSION,
        x: 0,
        y: 0,
        ..waypoint(seq, MavFrame::MAV_FRAME_MISSION, 0, 0)
    }
}

/// The mission's item `seq` for the robot: a DO_CHANGE_SPEED to `speed` m/s of ground speed
/// (−1 no change, −2 the cap lifted), with no position, in the mission frame.
pub fn change_speed(seq: u16, speed: f32) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        command: MavCmd::MAV_CMD_DO_CHANGE_SPEED,
        param1: 1.0,
        param2: speed,
        ..return_to_launch(seq)
    }
}

/// Whether `kind` is a DO_CHANGE_SPEED type that the robot takes: 0 (airspeed) or 1 (ground
/// speed), the same to a rover.
pub fn speed_type_taken(kind: f32) -> bool {
    kind == 0.0 || kind == 1.0
}

/// Whether `speed` is a DO_CHANGE_SPEED speed that the robot takes: a cap (finite, positive),
/// −1 (no change) or −2 (the cap lifted).
pub fn speed_taken(speed: f32) -> bool {
    speed == -1.0 || speed == -2.0 || (speed.is_finite() && speed > 0.0)
}

/// PARAM_REQUEST_LIST to the robot: every parameter.
pub fn param_request_list() -> MavMessage {
    MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
    })
}

/// PARAM_REQUEST_READ to the robot: the parameter at `index`, or when it is -1 the one named
/// `id`.
pub fn param_request_read(index: i16, id: &str) -> MavMessage {
    MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: index,
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
        param_id: crate::mavparams::param_id(id),
    })
}

/// PARAM_SET to the robot: the REAL32 parameter `id` to `value`.
pub fn param_set(id: &str, value: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: SYSTEM_ID,
        target_component: ROBOT_COMPONENT,
        param_id: crate::mavparams::param_id(id),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// Joins STATUSTEXT chunks again (MAVLink 2: a text longer than 50 bytes comes in chunks under
/// one non-zero `id`, numbered by `chunk_seq`, the last shorter than 50 bytes).
#[derive(Debug, Default)]
pub struct TextJoiner {
    /// Texts begun: id, next chunk_seq, the text's bytes so far (chunks are cut by bytes, so a
    /// character may straddle two).
    open: Vec<(u16, u8, Vec<u8>)>,
}

impl TextJoiner {
    /// Most texts begun at once; the oldest is dropped beyond (its last chunk was lost).
    const MAX_OPEN: usize = 8;

    /// The whole text once `t` completes one: at once for an unchunked text (id 0), at the
    /// last chunk for a chunked one. A chunk out of order drops what was begun under its id
    /// (a chunk was lost) and shows what it carries, marked by "…". Bytes that are not UTF-8
    /// show as U+FFFD.
    pub fn push(&mut self, t: &STATUSTEXT_DATA) -> Option<String> {
        let raw: &[u8] = &t.text[..];
        let part = &raw[..raw.iter().position(|&b| b == 0).unwrap_or(raw.len())];
        let complete = part.len() < 50;
        let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
        if t.id == 0 {
            return Some(text(part));
        }
        let i = match self.open.iter().position(|o| o.0 == t.id) {
            Some(i) if self.open[i].1 == t.chunk_seq => i,
            found => {
                if let Some(i) = found {
                    self.open.remove(i);
                }
                if self.open.len() == Self::MAX_OPEN {
                    self.open.remove(0);
                }
                let begun = if t.chunk_seq == 0 { "" } else { "…" };
                self.open
                    .push((t.id, t.chunk_seq, begun.as_bytes().to_vec()));
                self.open.len() - 1
            }
        };
        let o = &mut self.open[i];
        o.2.extend_from_slice(part);
        o.1 = o.1.wrapping_add(1);
        // chunk_seq counts 256 chunks: a text has no more (else its chunks, all full, would be
        // joined on and on, never shown).
        if complete || t.chunk_seq == u8::MAX {
            Some(text(&self.open.remove(i).2))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk(text: &str, id: u16, chunk_seq: u8) -> STATUSTEXT_DATA {
        raw_chunk(text.as_bytes(), id, chunk_seq)
    }

    fn raw_chunk(text: &[u8], id: u16, chunk_seq: u8) -> STATUSTEXT_DATA {
        let mut t = [0u8; 50];
        t[..text.len()].copy_from_slice(text);
        STATUSTEXT_DATA {
            severity: MavSeverity::MAV_SEVERITY_INFO,
            text: t.into(),
            id,
            chunk_seq,
        }
    }

    #[test]
    fn chunks_are_joined_and_a_lost_one_is_marked() {
        let mut j = TextJoiner::default();
        assert_eq!(j.push(&chunk("plain", 0, 0)).as_deref(), Some("plain"));
        let fifty = "a".repeat(50);
        assert_eq!(j.push(&chunk(&fifty, 3, 0)), None);
        // Another text's chunks interleave.
        assert_eq!(j.push(&chunk(&fifty, 4, 0)), None);
        assert_eq!(j.push(&chunk("end", 3, 1)), Some(format!("{fifty}end")));
        assert_eq!(j.push(&chunk("", 4, 1)), Some(fifty.clone()));
        // Chunk 1 of id 5 lost: what chunk 2 carries is shown, marked.
        assert_eq!(j.push(&chunk(&fifty, 5, 0)), None);
        assert_eq!(j.push(&chunk("tail", 5, 2)).as_deref(), Some("…tail"));
    }

    #[test]
    fn a_character_split_between_chunks_and_bad_bytes_are_kept() {
        // The robot cuts a long text every 50 bytes, so a character of two bytes may straddle
        // two chunks: neither chunk is UTF-8 on its own.
        let text = format!("{}é and the rest", "a".repeat(49));
        let b = text.as_bytes();
        let mut j = TextJoiner::default();
        assert_eq!(j.push(&raw_chunk(&b[..50], 9, 0)), None);
        assert_eq!(j.push(&raw_chunk(&b[50..], 9, 1)), Some(text.clone()));
        // Bytes that are no UTF-8 at all show as U+FFFD, the rest of the text kept.
        assert_eq!(
            j.push(&raw_chunk(b"trapped \xff\xfe near x", 0, 0))
                .as_deref(),
            Some("trapped \u{fffd}\u{fffd} near x")
        );
        // 50 bytes and no NUL: the whole of them, unchunked.
        let fifty = "b".repeat(50);
        assert_eq!(j.push(&chunk(&fifty, 0, 0)), Some(fifty));
    }

    #[test]
    fn a_text_of_full_chunks_ends_at_the_256th() {
        let fifty = "c".repeat(50);
        let mut j = TextJoiner::default();
        for seq in 0..255 {
            assert_eq!(j.push(&chunk(&fifty, 6, seq)), None, "chunk {seq}");
        }
        let text = j
            .push(&chunk(&fifty, 6, 255))
            .expect("the 256th chunk ends it");
        assert_eq!(text.len(), 256 * 50);
        // A chunk 0 under the id again begins a new text.
        assert_eq!(j.push(&chunk("new", 6, 0)).as_deref(), Some("new"));
    }
}
