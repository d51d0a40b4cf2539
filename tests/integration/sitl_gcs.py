"""A second MAVLink client of an ArduPilot Rover SITL, for the tests; it runs inside the
SITL's network namespace (conftest.py's ``loopback_host``) and prints one JSON line.

    python sitl_gcs.py fastboot PORT   wait until the EKF uses GPS, then set SIM_SPEEDUP 1
    python sitl_gcs.py mode PORT NAME  set a mode (HOLD, GUIDED, ...) as a pilot's GCS would

``fastboot`` is for a SITL started with ``--speedup N``: its boot (about 40 s of simulated
time until the EKF uses GPS) then takes 40/N s of wall time, in the same order of events,
and everything after it runs in real time as the stack expects. It connects to a serial port
other than the bridge's (SERIAL1 5762 or SERIAL2 5763).
"""

from __future__ import annotations

import json
import sys
import time

from pymavlink import mavutil

CONNECT_TIMEOUT = 60.0  # [s] for the SITL's port to accept
GPS_TIMEOUT = 120.0  # [s] wall, for the EKF to use GPS (about 45 s at speedup 1)
ACK_TIMEOUT = 5.0  # [s] for a COMMAND_ACK
ROVER_MODES = {"MANUAL": 0, "HOLD": 4, "GUIDED": 15}


def connect(port: int) -> mavutil.mavfile:
    deadline = time.monotonic() + CONNECT_TIMEOUT
    while True:
        try:
            conn = mavutil.mavlink_connection(
                f"tcp:127.0.0.1:{port}",
                source_system=255,
                source_component=190,
                autoreconnect=False,
            )
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    # a heartbeat makes the channel active: the autopilot's STATUSTEXT then comes here too
    conn.mav.heartbeat_send(
        mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
    )
    return conn


def fastboot(port: int) -> dict[str, object]:
    conn = connect(port)
    t0 = time.monotonic()
    last_hb = 0.0
    while time.monotonic() - t0 < GPS_TIMEOUT:
        if time.monotonic() - last_hb >= 1.0:
            last_hb = time.monotonic()
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        msg = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
        if msg is not None and "is using GPS" in msg.text:
            conn.mav.param_set_send(
                1, 1, b"SIM_SPEEDUP", 1.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32
            )
            got = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=ACK_TIMEOUT)
            return {
                "speedup": 1.0,
                "ekf_gps_after": round(time.monotonic() - t0, 2),
                "ack": got is not None,
            }
    return {"error": f"the EKF did not use GPS within {GPS_TIMEOUT:g} s"}


def set_mode(port: int, name: str) -> dict[str, object]:
    conn = connect(port)
    number = ROVER_MODES[name]
    conn.mav.command_long_send(
        1,
        1,
        mavutil.mavlink.MAV_CMD_DO_SET_MODE,
        0,
        mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        number,
        0,
        0,
        0,
        0,
        0,
    )
    at = time.monotonic()
    ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=ACK_TIMEOUT)
    return {"mode": name, "sent_mono": at, "result": None if ack is None else ack.result}


def main(argv: list[str]) -> int:
    what, port = argv[0], int(argv[1])
    out = fastboot(port) if what == "fastboot" else set_mode(port, argv[2])
    print(json.dumps(out), flush=True)
    return 1 if "error" in out else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
