"""Helpers of the MAVLink tests: a free UDP port on 127.0.0.1, `robot sim --ground` as a
simulated robot that is always killed, and a pymavlink ground station (MAVLink 2, system 255,
component 190) with bounded waits that keeps its heartbeat going."""

import math
import os
import socket
import subprocess
import time
from contextlib import contextmanager

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402  (MAVLINK20 must be set before the import)

from paths import PREPARE, ROBOT  # noqa: E402

# The paper world's start, where `robot sim` puts the robot (world frame, metres).
START = (0.9, 0.9)
EARTH_RADIUS_M = 6_378_137.0


def free_udp_port():
    """A UDP port on 127.0.0.1 that nothing holds right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def simulated_robot(port, seconds=120, extra=()):
    """`robot sim --ground udpout:127.0.0.1:PORT` for at most `seconds`, killed on the way out."""
    assert ROBOT.exists(), f"no {ROBOT}: {PREPARE}"
    proc = subprocess.Popen(
        [str(ROBOT), "sim", "--ground", f"udpout:127.0.0.1:{port}",
         "--time-limit", str(seconds), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        yield proc
    finally:
        proc.kill()
        proc.communicate(timeout=10)


class Station:
    """A pymavlink ground station on udpin:127.0.0.1:PORT."""

    def __init__(self, port):
        self.mav = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
            dialect="common")
        self.next_hb = 0.0
        self.texts = []
        # The last message of each type seen, also those a wait passed over.
        self.last = {}

    def close(self):
        self.mav.close()

    def heartbeat_if_due(self):
        if time.monotonic() >= self.next_hb:
            self.next_hb = time.monotonic() + 1.0
            self.mav.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                        mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, types, timeout):
        """The next message of one of `types` from the robot within `timeout` s, or None."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.heartbeat_if_due()
            m = self.mav.recv_match(blocking=True, timeout=0.2)
            if m is None or m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
                continue
            self.last[m.get_type()] = m
            if m.get_type() == "STATUSTEXT":
                self.texts.append(m.text)
            if m.get_type() in types:
                return m
        return None

    def wait_heartbeat(self, timeout=15):
        hb = self.recv({"HEARTBEAT"}, timeout)
        assert hb is not None, "no heartbeat from the robot"
        return hb

    def command(self, cmd, p1=0.0, p2=0.0, timeout=3.0):
        """COMMAND_LONG to the robot; its COMMAND_ACK result (3 tries). A temporary refusal
        (arming before the board's first readings) is tried again a second later, as a ground
        station does."""
        result = None
        for _ in range(3):
            self.mav.mav.command_long_send(1, 1, cmd, 0, p1, p2, 0, 0, 0, 0, 0)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                ack = self.recv({"COMMAND_ACK"}, deadline - time.monotonic())
                if ack is not None and ack.command == cmd:
                    result = ack.result
                    break
            if result is not None and result != mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED:
                return result
            if result is not None:
                time.sleep(1.0)
        if result is None:
            raise AssertionError(f"no COMMAND_ACK for command {cmd}")
        return result

    def set_mode(self, custom_mode):
        return self.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                            mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)

    def arm(self):
        return self.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)


def geo_of(x, y, home_lat_deg, home_lon_deg, home=START):
    """Latitude and longitude of world (x, y), from the home position's (the robot's start),
    on the robot's spherical approximation (metres north and east over the Earth's radius)."""
    north, east = y - home[1], x - home[0]
    lat = home_lat_deg + math.degrees(north / EARTH_RADIUS_M)
    lon = home_lon_deg + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat))))
    return lat, lon
