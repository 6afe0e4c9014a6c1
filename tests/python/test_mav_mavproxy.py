"""MAVProxy as the ground station of a simulated robot (`robot sim --ground`): `wp load` uploads
a waypoint file (QGC WPL 110, global frame, from the robot's HOME_POSITION) and `wp list` reads
the mission back; then pymavlink arms the robot, starts AUTO and waits for MISSION_ITEM_REACHED.
With its default modules MAVProxy fetches the robot's parameters on connecting, sets one, and
reads no fence breach into the robot's status. And MAVProxy alone switches to GUIDED, arms, and
sends a goal in latitude and longitude (`guided`, a DO_REPOSITION), which the robot reaches at
the speed `setspeed` caps it at, and sends it home (`rtl`). Its `streamrate` setting sets the
robot's telemetry rates (REQUEST_DATA_STREAM)."""

import math
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

from mavhelp import Station, free_udp_port, geo_of, simulated_robot, mavutil

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
AUTO, GUIDED = 10, 15
# The waypoint, world frame (metres): open floor east and a little north of the start.
WAYPOINT = (2.1, 1.5)


class MavProxy:
    """mavproxy.py on udpin:127.0.0.1:PORT with the wp module, commands written to its stdin
    (MAVProxy runs `--cmd` before the link is up, and udpin cannot send before it heard the
    robot), its output lines read by a thread."""

    def __init__(self, port, workdir, modules="wp", out=None):
        """`modules`: MAVProxy's --default-modules, or None for its own default set; `out`: a
        UDP port MAVProxy forwards the robot's messages to."""
        chosen = [] if modules is None else [f"--default-modules={modules}"]
        if out is not None:
            chosen.append(f"--out=udpout:127.0.0.1:{out}")
        self.proc = subprocess.Popen(
            [sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{port}",
             f"--state-basedir={workdir}", *chosen],
            cwd=workdir, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)
        self.lines = queue.Queue()
        self.seen = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def send(self, cmd):
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()

    def expect(self, text, timeout):
        """Waits for an output line containing `text`; False after `timeout` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            self.seen.append(line)
            if text in line:
                return True
        return False

    def close(self):
        self.proc.kill()
        self.proc.wait(timeout=10)


def test_mavproxy_uploads_a_waypoint_and_the_robot_reaches_it(tmp_path):
    port = free_udp_port()
    with simulated_robot(port, seconds=120):
        st = Station(port)
        try:
            st.wait_heartbeat()
            assert st.command(mavutil.mavlink.MAV_CMD_GET_HOME_POSITION) == \
                mavutil.mavlink.MAV_RESULT_ACCEPTED
            # The robot sends HOME_POSITION just before the COMMAND_ACK.
            home = st.last.get("HOME_POSITION") or st.recv({"HOME_POSITION"}, 5)
            assert home is not None, "no HOME_POSITION"
        finally:
            st.close()
        lat, lon = geo_of(*WAYPOINT, home.latitude / 1e7, home.longitude / 1e7)
        mission = tmp_path / "mission.txt"
        mission.write_text("QGC WPL 110\n"
                           f"0\t1\t3\t16\t0\t0\t0\t0\t{lat:.10f}\t{lon:.10f}\t0\t1\n")
        mp = MavProxy(port, tmp_path)
        try:
            assert mp.expect("online system 1", 20), mp.seen
            mp.send(f"wp load {mission}")
            assert mp.expect("Sent all 1 waypoints", 15), mp.seen
            assert mp.expect("MISSION_ACK: TYPE_MISSION: ACCEPTED", 10), mp.seen
            mp.send("wp list")
            assert mp.expect("Saved 1 waypoints", 15), mp.seen
        finally:
            mp.close()
        st = Station(port)
        try:
            st.wait_heartbeat()
            # The mission downloaded with pymavlink: the waypoint as MAVProxy sent it, in its
            # global frame (3) and degrees × 1e7 (MAVProxy truncates the file's to 1e-7).
            st.mav.mav.mission_request_list_send(1, 1)
            count = st.recv({"MISSION_COUNT"}, 5)
            assert count is not None and count.count == 1
            st.mav.mav.mission_request_int_send(1, 1, 0)
            item = st.recv({"MISSION_ITEM_INT"}, 5)
            assert item is not None and item.frame == mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
            assert abs(item.x - lat * 1e7) <= 1 and abs(item.y - lon * 1e7) <= 1, (item.x, item.y)
            st.mav.mav.mission_ack_send(1, 1, mavutil.mavlink.MAV_MISSION_ACCEPTED)
            accepted = mavutil.mavlink.MAV_RESULT_ACCEPTED
            assert st.arm() == accepted
            assert st.set_mode(AUTO) == accepted
            reached = st.recv({"MISSION_ITEM_REACHED"}, 60)
            assert reached is not None and reached.seq == 0, st.texts
            p = st.recv({"LOCAL_POSITION_NED"}, 2)
            assert p is not None and math.hypot(p.y - WAYPOINT[0], p.x - WAYPOINT[1]) < 0.4
        finally:
            st.close()


def test_mavproxy_fetches_the_parameters_and_sets_one(tmp_path):
    port = free_udp_port()
    with simulated_robot(port, seconds=60):
        # MAVProxy's own modules: it tries the parameter file over MAVLink FTP first, which the
        # robot refuses at once (NAK), then asks for the list (PARAM_REQUEST_LIST).
        mp = MavProxy(port, tmp_path, modules=None)
        try:
            assert mp.expect("online system 1", 20), mp.seen
            assert mp.expect("Received 18 parameters", 10), "\n".join(mp.seen)
            assert not any("timed out" in line for line in mp.seen), "\n".join(mp.seen)
            mp.send("param set GCS_TIMEOUT 7")
            # The set is answered by PARAM_VALUE in the background: ask until it shows.
            shown = False
            for _ in range(10):
                mp.send("param show GCS_TIMEOUT")
                if mp.expect(f"{'GCS_TIMEOUT':<16} 7.0", 1):
                    shown = True
                    break
            assert shown, "\n".join(mp.seen)
            # A read-only one keeps its value, and the robot says why.
            mp.send("param set WHEEL_BASE 1")
            assert mp.expect("WHEEL_BASE is read-only", 10), "\n".join(mp.seen)
            assert not any("fence breach" in line for line in mp.seen), "\n".join(mp.seen)
        finally:
            mp.close()
        # The robot holds the new value: read back with pymavlink by id.
        st = Station(port)
        try:
            st.wait_heartbeat()
            st.mav.mav.param_request_read_send(1, 1, b"GCS_TIMEOUT", -1)
            v = st.recv({"PARAM_VALUE"}, 5)
            assert v is not None and v.param_id == "GCS_TIMEOUT" and v.param_value == 7.0, v
            st.mav.mav.param_request_read_send(1, 1, b"WHEEL_BASE", -1)
            v = st.recv({"PARAM_VALUE"}, 5)
            assert v is not None and abs(v.param_value - 0.4) < 1e-6, v
        finally:
            st.close()


def test_mavproxy_guided_to_a_latitude_and_longitude_and_home_again(tmp_path):
    port = free_udp_port()
    with simulated_robot(port, seconds=90):
        mp = MavProxy(port, tmp_path, modules="wp,mode,arm,cmdlong")
        try:
            assert mp.expect("online system 1", 20), mp.seen
            mp.send(f"mode {GUIDED}")
            assert mp.expect("DO_SET_MODE: ACCEPTED", 10), "\n".join(mp.seen)
            mp.send("arm throttle")
            assert mp.expect("armed", 10), "\n".join(mp.seen)
            # The robot's origin is 0°, 0° (its default `[runtime] origin`).
            lat, lon = geo_of(*WAYPOINT, 0.0, 0.0, home=(0.0, 0.0))
            mp.send(f"guided {lat:.9f} {lon:.9f} 0")
            assert mp.expect("DO_REPOSITION: ACCEPTED", 10), "\n".join(mp.seen)
            # Slower, please (`setspeed`, a DO_CHANGE_SPEED of type 0, airspeed: a rover's only one).
            mp.send("setspeed 0.12")
            # The robot says the cap, then acknowledges it.
            assert mp.expect("speed limit 0.12 m/s", 10), "\n".join(mp.seen)
            assert mp.expect("DO_CHANGE_SPEED: ACCEPTED", 10), "\n".join(mp.seen)
            # It names the goal (to the centimetre, from 1e-7° in the command), then reaches it.
            named = [line for line in mp.seen if "goal " in line and "reached" not in line]
            assert named, "\n".join(mp.seen)
            x, y = (float(v) for v in named[-1].split("goal ")[1].split()[:2])
            assert math.hypot(x - WAYPOINT[0], y - WAYPOINT[1]) < 0.03, named
            assert mp.expect("goal reached", 60), "\n".join(mp.seen)
            # And back home at its own speed: `setspeed -2` lifts the cap, `rtl`
            # (MAV_CMD_NAV_RETURN_TO_LAUNCH) sends it home.
            mp.send("setspeed -2")
            assert mp.expect("speed limit lifted", 10), "\n".join(mp.seen)
            mp.send("rtl")
            assert mp.expect("home reached", 60), "\n".join(mp.seen)
        finally:
            mp.close()


def rate_of(listener, kind, seconds):
    """Messages of `kind` a second that reach `listener` over the next `seconds` s (those
    waiting in its socket from before are read and passed over first)."""
    while listener.recv_match(blocking=False) is not None:
        pass
    n = 0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = listener.recv_match(type=kind, blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
            n += 1
    return n / seconds


def test_mavproxy_streamrate_sets_the_robots_telemetry_rates(tmp_path):
    port, out = free_udp_port(), free_udp_port()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{out}", dialect="common")
    with simulated_robot(port, seconds=60):
        mp = MavProxy(port, tmp_path, modules="", out=out)
        try:
            assert rate_of(listener, "HEARTBEAT", 5) > 0, "MAVProxy forwards nothing"
            mp.send("set streamrate 1")
            time.sleep(1.5)
            slow = rate_of(listener, "GLOBAL_POSITION_INT", 4)
            mp.send("set streamrate 10")
            time.sleep(1.5)
            fast = rate_of(listener, "GLOBAL_POSITION_INT", 4)
            # Every stream of the group ALL follows, SYS_STATUS too.
            status = rate_of(listener, "SYS_STATUS", 3)
        finally:
            mp.close()
            listener.close()
    assert 0.5 <= slow <= 1.5, slow
    assert 8 <= fast <= 12, fast
    assert 8 <= status <= 12, status
