"""pymavlink as the ground station of a simulated robot (`robot sim --ground`): GUIDED, armed,
a position target (SET_POSITION_TARGET_LOCAL_NED, type_mask 3576), and LOCAL_POSITION_NED
followed until it converges on the goal, then home again in RTL; the outcome the run prints at its end (--json);
and the telemetry rates a station sets with MAV_CMD_SET_MESSAGE_INTERVAL."""

import json
import math
import time

from mavhelp import Station, free_udp_port, simulated_robot, mavutil

GUIDED, HOLD, RTL = 15, 4, 11
# A goal east of the start, in open floor of the paper world (world frame, metres).
GOAL = (2.5, 1.6)


def send_guided_goal(st):
    """GUIDED, armed, and GOAL as a position target, each accepted."""
    accepted = mavutil.mavlink.MAV_RESULT_ACCEPTED
    assert st.set_mode(GUIDED) == accepted
    assert st.arm() == accepted
    # NED: x north = world y, y east = world x.
    st.mav.mav.set_position_target_local_ned_send(
        0, 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, 3576,
        GOAL[1], GOAL[0], 0, 0, 0, 0, 0, 0, 0, 0, 0)


def test_guided_position_target_converges():
    port = free_udp_port()
    with simulated_robot(port, seconds=90):
        st = Station(port)
        try:
            hb = st.wait_heartbeat()
            assert hb.type == mavutil.mavlink.MAV_TYPE_GROUND_ROVER
            assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_GENERIC
            assert hb.custom_mode == HOLD
            send_guided_goal(st)
            echo = st.recv({"POSITION_TARGET_LOCAL_NED"}, 5)
            assert echo is not None, "the robot did not confirm the target"
            assert abs(echo.x - GOAL[1]) < 1e-4 and abs(echo.y - GOAL[0]) < 1e-4
            # Follow the position until it stays within 0.3 m of the goal for 2 s.
            deadline = time.monotonic() + 60
            near_since, start, dist = None, None, math.inf
            while time.monotonic() < deadline:
                p = st.recv({"LOCAL_POSITION_NED"}, 2)
                if p is None:
                    continue
                x, y = p.y, p.x
                if start is None:
                    start = (x, y)
                dist = math.hypot(x - GOAL[0], y - GOAL[1])
                if dist < 0.3:
                    near_since = near_since or time.monotonic()
                    if time.monotonic() - near_since >= 2.0:
                        break
                else:
                    near_since = None
            assert near_since is not None and dist < 0.3, \
                f"still {dist:.2f} m from the goal; robot said {st.texts}"
            assert math.hypot(start[0] - 0.9, start[1] - 0.9) < 0.1, start
            assert any("goal reached" in t for t in st.texts), st.texts
            # Stopped at the goal: the reported velocity is zero.
            p = st.recv({"LOCAL_POSITION_NED"}, 2)
            assert p is not None and math.hypot(p.vx, p.vy) < 0.02
            # Home again, as pymavlink asks it (MAV_CMD_NAV_RETURN_TO_LAUNCH): RTL, back to the
            # start, where the robot says so and stops.
            st.mav.set_mode_rtl()
            deadline = time.monotonic() + 40
            while "home reached" not in st.texts and time.monotonic() < deadline:
                st.recv({"STATUSTEXT"}, 1)
            assert "home reached" in st.texts, st.texts
            assert st.last["HEARTBEAT"].custom_mode == RTL or st.recv({"HEARTBEAT"}, 2).custom_mode == RTL
            p = st.recv({"LOCAL_POSITION_NED"}, 2)
            assert p is not None and math.hypot(p.y - 0.9, p.x - 0.9) < 0.3
        finally:
            st.close()


def test_a_run_from_the_ground_reports_its_outcome_as_json():
    """`robot sim --ground --json` ends, at its time limit, with how the run went: the goal the
    ground sent, whether the robot reached it, and the measures of the closed loops."""
    port = free_udp_port()
    with simulated_robot(port, seconds=25, extra=("--json",)) as proc:
        st = Station(port)
        try:
            st.wait_heartbeat()
            send_guided_goal(st)
            # Keep the ground link alive until the robot's time limit ends the run.
            deadline = time.monotonic() + 60
            while proc.poll() is None and time.monotonic() < deadline:
                st.recv(set(), 0.5)
        finally:
            st.close()
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    report = json.loads(out)
    assert report["link"] == "ground"
    # The goal as it came over MAVLink, in single precision.
    assert all(abs(g - w) < 1e-6 for g, w in zip(report["goal"], GOAL)), report
    assert report["reached"] and report["state"] == "reached", report
    assert not report["collided"] and not report["timed_out"], report
    assert report["final_goal_distance_m"] < 0.3, report
    # From the start (0.9, 0.9), 1.74 m away, along some curve.
    straight = math.hypot(GOAL[0] - 0.9, GOAL[1] - 0.9)
    assert straight <= report["path_length_m"] < 2 * straight, report
    assert report["min_clearance_m"] > 0, report
    assert 24 < report["time_s"] < 27 and report["steps"] > 1000, report


def test_message_intervals_set_by_pymavlink_change_the_telemetry_rates():
    """MAV_CMD_SET_MESSAGE_INTERVAL as pymavlink sends it (MAVSDK's telemetry rates do the
    same): GLOBAL_POSITION_INT at 10 Hz, ATTITUDE off, and the rates read back as
    MESSAGE_INTERVAL through MAV_CMD_REQUEST_MESSAGE."""
    port = free_udp_port()
    mav = mavutil.mavlink
    with simulated_robot(port, seconds=40):
        st = Station(port)
        try:
            st.wait_heartbeat()
            assert st.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 100_000) == mav.MAV_RESULT_ACCEPTED
            assert st.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1) == mav.MAV_RESULT_ACCEPTED
            assert st.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 100_000) == mav.MAV_RESULT_DENIED
            # A second to settle, then two counted.
            st.recv(set(), 1.0)
            counts = {}
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:
                m = st.recv({"GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "HEARTBEAT"},
                            deadline - time.monotonic())
                if m is not None:
                    counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
            assert 16 <= counts.get("GLOBAL_POSITION_INT", 0) <= 24, counts
            assert counts.get("ATTITUDE", 0) == 0, counts
            assert 6 <= counts.get("VFR_HUD", 0) <= 10, counts
            assert counts.get("HEARTBEAT", 0) >= 1, counts
            for msg_id, interval in [(33, 100_000), (30, -1), (74, 250_000)]:
                assert st.command(mav.MAV_CMD_REQUEST_MESSAGE, 244, msg_id) == mav.MAV_RESULT_ACCEPTED
                got = st.last.get("MESSAGE_INTERVAL")
                assert got is not None and got.message_id == msg_id, got
                assert got.interval_us == interval, got
        finally:
            st.close()
