"""A MAVLink vehicle that behaves like ArduPilot Rover for everything the bridge uses.

``python -m sim.rover_emulator [--tcp HOST:PORT] [--udp HOST:PORT] [--kinematics unicycle|car]``
(``--help`` lists every option; ``--kinematics skid``, ArduPilot's name, is the unicycle). It
listens on TCP like SITL's 5760 (any number of clients: the bridge, and a test playing the
pilot) and on UDP (answering the last sender), speaks MAVLink 2 as system 1, component 1, and
integrates its motion in real time.

What it copies from Rover (ArduPilot's GCS_MAVLink_Rover.cpp, mode_guided.cpp, AP_Arming):

- HEARTBEAT at 1 Hz: MAV_TYPE_GROUND_ROVER, MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode Rover's
  mode number (MANUAL 0, HOLD 4, GUIDED 15, ...), SAFETY_ARMED in base_mode when armed;
- mode changes by SET_MODE and MAV_CMD_DO_SET_MODE; GUIDED needs a position estimate, so it
  is refused (MAV_RESULT_FAILED) while the EKF has no origin;
- arming (MAV_CMD_COMPONENT_ARM_DISARM) refused until ``arm_delay`` s after start (the EKF
  settling; a SITL takes about 40 s), with a STATUSTEXT "PreArm: ...", then accepted;
- MAV_CMD_SET_MESSAGE_INTERVAL for the streamed messages (LOCAL_POSITION_NED, ATTITUDE,
  GLOBAL_POSITION_INT, SYS_STATUS, GPS_RAW_INT); nothing but HEARTBEAT is streamed unasked;
  MAV_CMD_REQUEST_MESSAGE for GPS_GLOBAL_ORIGIN;
- the EKF origin: with ``gps`` the EKF takes home as its origin after ``origin_delay``; without,
  only SET_GPS_GLOBAL_ORIGIN sets it. Without an origin there is no LOCAL_POSITION_NED;
- SET_POSITION_TARGET_LOCAL_NED is silently dropped (no ack, as Rover does) unless in GUIDED,
  with an origin, in a supported frame (LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED,
  BODY_OFFSET_NED) and with a supported type_mask (velocity with or without yaw rate or yaw,
  or yaw rate alone); the speed is |(vx, vy)| (so a non-zero vy adds to it), its sign vx's
  when a yaw rate comes with it, the yaw rate clockwise-positive;
- the GUIDED timeout: no target for 3 s and the rover stops; out of GUIDED, or disarmed, it
  stops;
- MAVLink 2 signing (GCS_Signing.cpp), with ``--signing-key`` or set over the link by
  SETUP_SIGNING (refused while armed, "ERROR: Won't setup signing when armed"; an all-zero key
  and timestamp turn it off): once keyed, every link signs what it sends and drops, unread,
  every frame not signed with the key, but RADIO_STATUS and RADIO. ArduPilot also accepts
  anything unsigned on its first link (channel 0, SERIAL0: the SITL's TCP 5760, a board's
  USB), taken as physically secure; the emulator's links are all like its SERIAL1 and up,
  where signing is enforced. The key lives as long as the process (ArduPilot stores it);
- the motion: common.kinematics' model of the robot profile (its speed, yaw-rate and
  acceleration limits, and its kinematics: a unicycle, as Rover's skid steering (the SITL's
  rover-skid) turns on the spot, or a car, as Rover's separate steering and throttle (the
  SITL's rover) keeps |w| <= |v| / min_turn_radius).

``--events FILE`` writes one JSON line per target received (accepted or why dropped), mode
change and arming attempt, so tests can see what reached the vehicle. SIGUSR1 drops every
link for ``--drop-for`` s (the vehicle keeps its state), as a radio link drop would.

The vehicle is :class:`RoverModel`, plain state stepped in time and unit-tested; the
MAVLink I/O (:class:`EmulatorServer`) is a thin layer over it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import select
import signal
import socket
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import astuple, dataclass, field
from pathlib import Path
from types import FrameType
from typing import IO, Any, get_args

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from common.kinematics import Kinematics, Lag, Response, RobotParams, RobotState, step, wrap_angle
from common.mavlink_signing import read_signing_key, signing_timestamp

# What ArduPilot calls the kinematics (its skid steering), accepted for common.kinematics' name.
KINEMATICS_ALIASES: dict[str, Kinematics] = {"skid": "unicycle"}

# Rover's settable custom modes, from the dialect's ROVER_MODE enum (INITIALISING is a state
# Rover reports, never a mode it takes; ENUM_END is no mode).
MODES = {
    k: e.name.removeprefix("ROVER_MODE_")
    for k, e in mavlink2.enums["ROVER_MODE"].items()
    if k < mavlink2.ROVER_MODE_INITIALIZING
}
MANUAL, HOLD, GUIDED, INITIALISING = (
    int(mavlink2.ROVER_MODE_MANUAL),
    int(mavlink2.ROVER_MODE_HOLD),
    int(mavlink2.ROVER_MODE_GUIDED),
    int(mavlink2.ROVER_MODE_INITIALIZING),
)
NEEDS_POSITION = {5, 6, 8, 9, 10, 11, 12, 15}  # Rover's modes that need a position estimate
FRAMES = {1, 7, 8, 9}  # LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED
BODY_FRAMES = {8, 9}
POS_IGNORE, VEL_IGNORE, ACC_IGNORE = 0b111, 0b111000, 0b111000000
YAW_IGNORE, YAW_RATE_IGNORE = 1024, 2048
STREAMABLE = {0, 1, 24, 30, 32, 33}  # HEARTBEAT, SYS_STATUS, GPS_RAW_INT, ATTITUDE, LPN, GPI
# What ArduPilot takes unsigned once keyed (GCS_Signing.cpp): the telemetry radios' own
# messages, as those radios cannot sign.
UNSIGNED_ACCEPTED = {mavlink2.MAVLINK_MSG_ID_RADIO_STATUS, mavlink2.MAVLINK_MSG_ID_RADIO}
EARTH_RADIUS = 6378137.0  # [m] WGS-84 equatorial, for the local offsets of lat/lon


# Fitted to ArduPilot's Rover SITL (`zennav experiment vehicle`, tests/data/sitl_response.json);
# a first-order answer, so the SITL's speed overshoot (33% for the car) and its quicker small
# yaw-rate steps are not in it.
SITL_RESPONSE: dict[Kinematics, Response] = {
    "car": Response(speed_delay=0.35, speed_tau=0.6, yaw_delay=0.15, yaw_tau=0.3),
    "unicycle": Response(speed_delay=0.25, speed_tau=0.5, yaw_delay=0.1, yaw_tau=0.35),
}
SITL_TURN_RADIUS = 0.92  # [m] the SITL car's at full steering, 0.5 and 1 m/s


@dataclass(frozen=True)
class EmulatorConfig:
    """The emulated vehicle. These defaults are the only defaults."""

    robot: RobotParams = field(default_factory=RobotParams)  # its limits and its kinematics
    arm_delay: float = 5.0  # [s] after start, arming is refused until then (EKF settling)
    gps: bool = True  # [-] the EKF takes home as origin after origin_delay; False: only by message
    origin_delay: float = 1.0  # [s] after start, with GPS: the EKF has its origin (GUIDED possible)
    home: tuple[float, float, float] = (-35.363261, 149.165230, 584.0)  # [deg, deg, m] SITL's
    heading: float = 0.0  # [deg] start heading, clockwise from north (as SITL's --home)
    start: tuple[float, float] = (0.0, 0.0)  # [m] start north, east of home
    guided_timeout: float = 3.0  # [s] Rover's GUIDED: no target this long -> stop
    # Grounded on ArduPilot's Rover SITL (`zennav experiment vehicle`, README): it reports
    # INITIALISING for boot_time; a mode change asked for then is acked, then fails at the end
    # of it ("Flight mode change failed") and the rover comes up in MANUAL.
    boot_time: float = 2.3  # [s] after start, INITIALISING (the SITL: 2.3 s)
    # Then Rover reads its RC mode switch once, when the RC input starts, and takes the
    # switch's mode (MANUAL): a GUIDED taken right after the boot is lost then, with no word
    # (the SITL: 0.5 s after "ArduPilot Ready").
    rc_switch_delay: float = 0.5  # [s] after the boot
    response: Response = field(default_factory=Response)  # the answer to a target; SITL_RESPONSE
    step: float = 0.02  # [s] integration step
    battery: float = 12.6  # [V] reported in SYS_STATUS

    def __post_init__(self) -> None:
        for name in ("guided_timeout", "step"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in (
            "arm_delay",
            "origin_delay",
            "boot_time",
            "rc_switch_delay",
        ):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")


@dataclass
class Target:
    speed: float  # [m/s] forward (< 0 backwards)
    turn_rate: float  # [rad/s] clockwise-positive
    at: float  # [s] when it arrived


class RoverModel:
    """The vehicle's state: mode, arming, EKF origin, the guided target and the motion. Times
    are seconds since the emulator started; positions NED from home."""

    def __init__(self, cfg: EmulatorConfig) -> None:
        self.cfg = cfg
        north, east = cfg.start
        # kept as an ENU RobotState (the stack's kinematics), reported NED
        self.state = RobotState(east, north, wrap_angle(math.pi / 2 - math.radians(cfg.heading)))
        self.mode = MANUAL
        self.armed = False
        self.origin: tuple[float, float, float] | None = None
        self.target: Target | None = None
        self.accepted = 0
        self.dropped: dict[str, int] = {}
        self.t = 0.0
        self.booted = cfg.boot_time <= 0.0
        self.boot_mode_asked = False  # a mode change asked for while INITIALISING
        self.rc_switch_read = False
        self.texts: list[str] = []  # STATUSTEXT to send, taken by the server
        self.lag = Lag(cfg.response)  # the commands of its dead time

    @property
    def reported_mode(self) -> int:
        """HEARTBEAT.custom_mode: INITIALISING while booting."""
        return self.mode if self.booted else INITIALISING

    def take_texts(self) -> list[str]:
        out, self.texts = self.texts, []
        return out

    # --- state as MAVLink reports it -----------------------------------------------------

    def ekf_ready(self, now: float) -> bool:
        return now >= self.cfg.arm_delay

    def local_ned(self) -> tuple[float, float, float, float]:
        """(x north, y east [m], vx north, vy east [m/s])."""
        s = self.state
        return s.y, s.x, s.v * math.sin(s.yaw), s.v * math.cos(s.yaw)

    def yaw_ned(self) -> float:
        """[rad] clockwise from north, wrapped."""
        return wrap_angle(math.pi / 2 - self.state.yaw)

    def yawspeed_ned(self) -> float:
        """[rad/s] clockwise-positive."""
        return -self.state.w + 0.0

    def lat_lon(self) -> tuple[float, float]:
        lat0, lon0, _ = self.origin or self.cfg.home
        north, east, _, _ = self.local_ned()
        lat = lat0 + math.degrees(north / EARTH_RADIUS)
        lon = lon0 + math.degrees(east / (EARTH_RADIUS * math.cos(math.radians(lat0))))
        return lat, lon

    # --- what a ground station or companion asks -----------------------------------------

    def set_mode(self, mode: int) -> tuple[bool, str]:
        """(accepted, why not)."""
        if mode not in MODES:
            return False, f"unknown mode {mode}"
        if not self.booted:  # acked, as the SITL does, and failed at the end of the boot
            self.boot_mode_asked = True
            return True, ""
        if mode in NEEDS_POSITION and self.origin is None:
            return False, f"Mode change to {MODES[mode]} failed: requires position"
        if mode != self.mode:
            self.mode = mode
            self.target = None
        return True, ""

    def arm(self, arm: bool, now: float) -> tuple[bool, str]:
        if not arm:
            self.armed = False
            return True, ""
        if not self.rc_switch_read:  # the SITL: its RC input starts after the boot
            return False, "Arm: RC not found"
        if not self.ekf_ready(now):
            return False, "Arm: AHRS: not using configured AHRS type" if self.cfg.gps else (
                "Arm: AHRS: waiting for home"
            )
        self.armed = True
        return True, ""

    def set_origin(self, lat: float, lon: float, alt: float) -> bool:
        """Rover takes an origin only while it has none."""
        if self.origin is not None:
            return False
        self.origin = (lat, lon, alt)
        return True

    def position_target(
        self, frame: int, type_mask: int, vx: float, vy: float, yaw_rate: float, now: float
    ) -> str:
        """Take a SET_POSITION_TARGET_LOCAL_NED; "" when used, else why Rover drops it."""
        why = self._target_check(frame, type_mask, vx, vy, yaw_rate)
        if why:
            self.dropped[why] = self.dropped.get(why, 0) + 1
            return why
        vel_ignore = type_mask & VEL_IGNORE == VEL_IGNORE
        yaw_rate_ignore = bool(type_mask & YAW_RATE_IGNORE)
        yaw_ignore = bool(type_mask & YAW_IGNORE)
        speed = 0.0
        if not vel_ignore:
            speed = min(math.hypot(vx, vy), self.cfg.robot.max_speed)
            if (not yaw_ignore or not yaw_rate_ignore) and vx < 0:
                speed = -speed
        turn = 0.0 if yaw_rate_ignore else yaw_rate
        self.target = Target(speed, turn, now)
        self.accepted += 1
        return ""

    def _target_check(
        self, frame: int, type_mask: int, vx: float, vy: float, yaw_rate: float
    ) -> str:
        if self.mode != GUIDED:
            return f"not in GUIDED ({MODES.get(self.mode, self.mode)})"
        if self.origin is None:
            return "no EKF origin"
        if frame not in FRAMES:
            return f"unsupported frame {frame}"
        if not all(math.isfinite(x) for x in (vx, vy, yaw_rate)):
            return "not finite"
        pos = type_mask & POS_IGNORE == POS_IGNORE
        vel = type_mask & VEL_IGNORE == VEL_IGNORE
        acc = type_mask & ACC_IGNORE == ACC_IGNORE
        yaw = bool(type_mask & YAW_IGNORE)
        rate = bool(type_mask & YAW_RATE_IGNORE)
        velocity_forms = pos and not vel and acc and (yaw or rate)
        turn_only = pos and vel and acc and (yaw != rate)
        if not (velocity_forms or turn_only):
            return f"unsupported type_mask {type_mask}"
        if not yaw:
            return f"type_mask {type_mask}: yaw targets are not emulated"
        return ""

    # --- time ----------------------------------------------------------------------------

    def step(self, dt: float, now: float) -> None:
        """Advance ``dt`` [s] to ``now``: the EKF, the guided timeout, then the motion."""
        self.t = now
        if not self.booted and now >= self.cfg.boot_time:
            self.booted = True
            if self.boot_mode_asked:
                self.texts.append("Flight mode change failed")
            self.texts.append("ArduPilot Ready")
        rc_at = self.cfg.boot_time + self.cfg.rc_switch_delay
        if self.booted and not self.rc_switch_read and now >= rc_at:
            self.rc_switch_read = True
            if self.mode != MANUAL:
                self.mode, self.target = MANUAL, None
        if self.cfg.gps and self.origin is None and now >= self.cfg.origin_delay:
            self.origin = self.cfg.home
        v_cmd = w_cmd = 0.0
        tgt = self.target
        if tgt is not None and now - tgt.at > self.cfg.guided_timeout:
            self.target = tgt = None  # Rover's GUIDED timeout: stop
        if self.armed and self.mode == GUIDED and tgt is not None:
            v_cmd, w_cmd = tgt.speed, -tgt.turn_rate  # FLU: counter-clockwise
        v_cmd, w_cmd = self.lag.answer(now, v_cmd, w_cmd, self.state, dt)
        self.state = step(self.state, v_cmd, w_cmd, dt, self.cfg.robot)


# --- the MAVLink side ---------------------------------------------------------------------


class _Peer:
    """One TCP client, or the UDP peer: its own parser (and signing state)."""

    def __init__(self, server: EmulatorServer, sock: socket.socket, addr: Any, udp: bool) -> None:
        self.server, self.sock, self.addr, self.udp = server, sock, addr, udp
        self.mav = mavlink2.MAVLink(self, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self.mav.signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_ACCEPTED
        self.use_key(server.key)
        self.dead = False

    def use_key(self, key: bytes | None, timestamp: int = 0) -> None:
        """Sign with ``key`` and refuse what is not signed with it (None: signing off)."""
        signing = self.mav.signing
        signing.secret_key = key
        signing.sign_outgoing = key is not None
        signing.timestamp = max(signing.timestamp, signing_timestamp(), timestamp)

    def write(self, data: bytes) -> None:
        try:
            if self.udp:
                self.sock.sendto(bytes(data), self.addr)
            else:
                self.sock.sendall(bytes(data))
        except OSError:
            self.dead = True


class EmulatorServer:
    """The rover on TCP (listen) and UDP; ``run`` serves until stopped."""

    def __init__(
        self,
        model: RoverModel,
        tcp: tuple[str, int] | None,
        udp: tuple[str, int] | None,
        key: bytes | None = None,
        events: IO[str] | None = None,
        drop_for: float = 2.0,
        wait: bool = True,
    ) -> None:
        self.model = model
        # As the SITL's SERIAL0 does ("Waiting for connection"), the vehicle starts (its boot,
        # its EKF, its clock) when its first client connects.
        self.wait = wait
        self.tcp_addr, self.udp_addr = tcp, udp
        self.key = key
        self.events = events
        self.drop_for = drop_for
        self.listener: socket.socket | None = None
        self.udp: socket.socket | None = None
        self.peers: list[_Peer] = []
        self.udp_peer: _Peer | None = None
        self.intervals: dict[int, float] = {}  # message id -> [s] between sends
        self.next_due: dict[int, float] = {}
        self.t0 = time.monotonic()
        self.stop = False
        self.drop_until = -math.inf
        self.drop_requested = False
        # hooks for a harness in the same process (the bridge benchmark): every message
        # sent (after it went out) and received, with the monotonic time
        self.on_sent: Callable[[Any, float], None] | None = None
        self.on_received: Callable[[Any, float], None] | None = None
        self._open()

    def now(self) -> float:
        return time.monotonic() - self.t0

    def _open(self) -> None:
        if self.tcp_addr is not None:
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(self.tcp_addr)
            s.listen(4)
            self.listener = s
        if self.udp_addr is not None:
            u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            u.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            u.bind(self.udp_addr)
            self.udp = u

    def _close_links(self) -> None:
        for p in self.peers:
            p.sock.close()
        self.peers.clear()
        self.udp_peer = None
        for s in (self.listener, self.udp):
            if s is not None:
                s.close()
        self.listener = self.udp = None

    def drop_links(self) -> None:
        """Every link goes away for ``drop_for`` s (the vehicle keeps its state)."""
        self._event("link_drop", seconds=self.drop_for)
        self._close_links()
        self.drop_until = self.now() + self.drop_for

    def _event(self, kind: str, **fields: Any) -> None:
        if self.events is None:
            return
        m = self.model
        doc = {
            "t": round(self.now(), 4),  # [s] since the vehicle started (its first client)
            "mono": time.monotonic(),  # [s] the machine's monotonic clock, for other processes
            "event": kind,
            "mode": MODES.get(m.mode, m.mode),
        }
        doc |= {"armed": m.armed, **fields}
        self.events.write(json.dumps(doc) + "\n")
        self.events.flush()

    # --- sending --------------------------------------------------------------------------

    def broadcast(self, build: Any) -> None:
        """Send ``build(mav)`` (a message) to every peer, each packed with its own sequence."""
        msg = None
        for p in [*self.peers, *([self.udp_peer] if self.udp_peer else [])]:
            msg = build(p.mav)
            with contextlib.suppress(Exception):
                p.mav.send(msg)
        self._prune()
        if msg is not None and self.on_sent is not None:
            self.on_sent(msg, time.monotonic())

    def _prune(self) -> None:
        """Forget (and close) the TCP clients that went away."""
        for p in self.peers:
            if p.dead:
                p.sock.close()
        self.peers = [p for p in self.peers if not p.dead]

    def send_heartbeat(self) -> None:
        m = self.model
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if m.armed:
            base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        state = mavlink2.MAV_STATE_ACTIVE if m.armed else mavlink2.MAV_STATE_STANDBY
        if not m.booted:
            state = mavlink2.MAV_STATE_CALIBRATING
        mode = m.reported_mode
        self.broadcast(
            lambda mav: mav.heartbeat_encode(
                mavlink2.MAV_TYPE_GROUND_ROVER,
                mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                base,
                mode,
                state,
            )
        )

    def boot_ms(self) -> int:
        return int(self.now() * 1000) & 0xFFFFFFFF

    def send_stream(self, msg_id: int) -> None:
        m = self.model
        t = self.boot_ms()
        if msg_id == 0:
            self.send_heartbeat()
        elif msg_id == 32:
            if m.origin is None:
                return  # no position estimate without an origin
            x, y, vx, vy = m.local_ned()
            self.broadcast(lambda mav: mav.local_position_ned_encode(t, x, y, 0.0, vx, vy, 0.0))
        elif msg_id == 30:
            yaw, rate = m.yaw_ned(), m.yawspeed_ned()
            self.broadcast(lambda mav: mav.attitude_encode(t, 0.0, 0.0, yaw, 0.0, 0.0, rate))
        elif msg_id == 33:
            lat, lon = m.lat_lon()
            _, _, vx, vy = m.local_ned()
            hdg = round(math.degrees(m.yaw_ned()) % 360.0 * 100) % 36000
            alt = int((m.origin or m.cfg.home)[2] * 1000)
            self.broadcast(
                lambda mav: mav.global_position_int_encode(
                    t,
                    int(lat * 1e7),
                    int(lon * 1e7),
                    alt,
                    0,
                    int(vx * 100),
                    int(vy * 100),
                    0,
                    hdg,
                )
            )
        elif msg_id == 1:
            mv = int(m.cfg.battery * 1000)
            self.broadcast(
                lambda mav: mav.sys_status_encode(0, 0, 0, 300, mv, 150, 87, 0, 0, 0, 0, 0, 0)
            )
        elif msg_id == 24:
            locked = m.cfg.gps and self.now() >= m.cfg.origin_delay  # the EKF's origin from it
            fix = 3 if locked else (1 if m.cfg.gps else 0)
            lat, lon = m.lat_lon()
            self.broadcast(
                lambda mav: mav.gps_raw_int_encode(
                    int(self.now() * 1e6),
                    fix,
                    int(lat * 1e7),
                    int(lon * 1e7),
                    int(m.cfg.home[2] * 1000),
                    100,
                    100,
                    0,
                    0,
                    12 if fix == 3 else 0,
                )
            )

    def send_origin(self) -> None:
        o = self.model.origin
        if o is None:
            return
        self.broadcast(
            lambda mav: mav.gps_global_origin_encode(
                int(o[0] * 1e7), int(o[1] * 1e7), int(o[2] * 1000), int(self.now() * 1e6)
            )
        )

    def ack(self, peer: _Peer, command: int, result: int) -> None:
        with contextlib.suppress(Exception):
            peer.mav.send(peer.mav.command_ack_encode(command, result))

    def statustext(self, text: str, severity: int = 4) -> None:
        self.broadcast(lambda mav: mav.statustext_encode(severity, text[:50].encode()))

    # --- receiving ------------------------------------------------------------------------

    def handle(self, peer: _Peer, msg: Any) -> None:
        kind = msg.get_type()
        m = self.model
        now = self.now()
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            if msg.target_system not in (0, 1):
                return
            why = m.position_target(
                msg.coordinate_frame, msg.type_mask, msg.vx, msg.vy, msg.yaw_rate, now
            )
            self._event(
                "target",
                sysid=msg.get_srcSystem(),
                accepted=why == "",
                why=why,
                frame=msg.coordinate_frame,
                type_mask=msg.type_mask,
                vx=msg.vx,
                vy=msg.vy,
                yaw_rate=msg.yaw_rate,
            )
        elif kind == "SET_MODE":
            ok, why = m.set_mode(msg.custom_mode)
            self._event(
                "set_mode", sysid=msg.get_srcSystem(), to=msg.custom_mode, accepted=ok, why=why
            )
            if not ok:
                self.statustext(why)
        elif kind == "SET_GPS_GLOBAL_ORIGIN":
            ok = m.set_origin(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000)
            self._event("set_origin", accepted=ok)
            if ok:
                self.send_origin()
        elif kind == "COMMAND_LONG":
            self.command(peer, msg, now)
        elif kind == "SETUP_SIGNING":
            self.setup_signing(msg)

    def setup_signing(self, msg: Any) -> None:
        """ArduPilot's handle_setup_signing: the key for every link, at once."""
        if msg.target_system not in (0, 1):
            return
        if self.model.armed:
            self._event("setup_signing", accepted=False)
            self.statustext("ERROR: Won't setup signing when armed", severity=3)
            return
        key = bytes(msg.secret_key)
        off = msg.initial_timestamp == 0 and not any(key)
        self.key = None if off else key
        for p in [*self.peers, *([self.udp_peer] if self.udp_peer else [])]:
            p.use_key(self.key, msg.initial_timestamp)
        self._event("setup_signing", accepted=True, signing=not off)

    def command(self, peer: _Peer, msg: Any, now: float) -> None:
        m = self.model
        cmd = msg.command
        if cmd == mavlink2.MAV_CMD_DO_SET_MODE:
            ok, why = m.set_mode(int(msg.param2))
            self._event(
                "set_mode", sysid=msg.get_srcSystem(), to=int(msg.param2), accepted=ok, why=why
            )
            if not ok:
                self.statustext(why)
            self.ack(peer, cmd, 0 if ok else mavlink2.MAV_RESULT_FAILED)
        elif cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            ok, why = m.arm(msg.param1 > 0.5, now)
            self._event(
                "arm", sysid=msg.get_srcSystem(), want=msg.param1 > 0.5, accepted=ok, why=why
            )
            if not ok:
                self.statustext(why)
            self.ack(peer, cmd, 0 if ok else mavlink2.MAV_RESULT_FAILED)
        elif cmd == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, us = int(msg.param1), msg.param2
            if msg_id not in STREAMABLE:
                self.ack(peer, cmd, mavlink2.MAV_RESULT_FAILED)
                return
            if us > 0:
                self.intervals[msg_id] = us / 1e6
                self.next_due[msg_id] = now
            else:
                self.intervals.pop(msg_id, None)
            self.ack(peer, cmd, 0)
        elif cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            if int(msg.param1) == 49 and m.origin is not None:
                self.ack(peer, cmd, 0)
                self.send_origin()
            elif int(msg.param1) in STREAMABLE:
                self.ack(peer, cmd, 0)
                self.send_stream(int(msg.param1))
            else:
                self.ack(peer, cmd, mavlink2.MAV_RESULT_FAILED)
        else:
            self.ack(peer, cmd, mavlink2.MAV_RESULT_UNSUPPORTED)

    def _receive(self, peer: _Peer, data: bytes) -> None:
        for msg in peer.mav.parse_buffer(data) or ():
            if msg.get_type() != "BAD_DATA":
                if self.on_received is not None:
                    self.on_received(msg, time.monotonic())
                self.handle(peer, msg)

    def poll(self, timeout: float) -> None:
        socks: list[Any] = [p.sock for p in self.peers]
        socks += [s for s in (self.listener, self.udp) if s is not None]
        if not socks:
            time.sleep(max(0.0, timeout))
            return
        try:
            ready, _, _ = select.select(socks, [], [], max(0.0, timeout))
        except InterruptedError:
            return
        for s in ready:
            if self.listener is not None and s is self.listener:
                conn, addr = s.accept()
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self.peers.append(_Peer(self, conn, addr, udp=False))
                self._event("connect", peer=f"{addr[0]}:{addr[1]}")
            elif self.udp is not None and s is self.udp:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if self.udp_peer is None or self.udp_peer.addr != addr:
                    self.udp_peer = _Peer(self, self.udp, addr, udp=True)
                self._receive(self.udp_peer, data)
            else:
                peer = next((p for p in self.peers if p.sock is s), None)
                if peer is None:
                    continue
                try:
                    data = s.recv(4096)
                except OSError:
                    data = b""
                if not data:
                    peer.dead = True
                    s.close()
                    self._event("disconnect")
                else:
                    self._receive(peer, data)
        self._prune()

    def run(self) -> None:
        dt = self.model.cfg.step
        while self.wait and not self.stop and not self.peers and self.udp_peer is None:
            self.poll(0.05)
        self.t0 = time.monotonic()
        next_step = next_hb = self.now()
        while not self.stop:
            if self.drop_requested:
                self.drop_requested = False
                self.drop_links()
            now = self.now()
            if self.listener is None and self.udp is None and now >= self.drop_until:
                self._open()
                self._event("link_back")
            while now >= next_step:
                next_step += dt
                self.model.step(dt, next_step)
            for text in self.model.take_texts():
                self.statustext(text)
            if now >= next_hb:
                next_hb += 1.0
                if 0 not in self.intervals:  # 1 Hz unless asked for another rate
                    self.send_heartbeat()
            for msg_id, period in list(self.intervals.items()):
                if now >= self.next_due.get(msg_id, now):
                    self.next_due[msg_id] = max(self.next_due.get(msg_id, now) + period, now)
                    self.send_stream(msg_id)
            due = min([next_step, next_hb, *self.next_due.values()])
            self.poll(min(max(0.0, due - self.now()), 0.05))

    def close(self) -> None:
        self._close_links()


def _pair(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} numbers, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{what}: expected {n} finite numbers, got {text!r}")
    return vals


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def parser() -> argparse.ArgumentParser:
    d = EmulatorConfig()
    r = d.robot
    p = argparse.ArgumentParser(
        prog="python -m sim.rover_emulator",
        description="A MAVLink vehicle that behaves like ArduPilot Rover (for the bridge).",
    )
    p.add_argument("--tcp", type=_host_port, default=None, help="listen HOST:PORT (e.g. 5760)")
    p.add_argument("--udp", type=_host_port, default=None, help="UDP HOST:PORT to bind")
    p.add_argument(
        "--kinematics",
        type=lambda s: KINEMATICS_ALIASES.get(s, s),
        choices=get_args(Kinematics),
        default=r.kinematics,
        help="unicycle (ArduPilot's skid steering; 'skid' says the same) or car",
    )
    p.add_argument("--min-turn-radius", type=float, default=r.min_turn_radius, help="[m] car")
    p.add_argument("--arm-delay", type=float, default=d.arm_delay, help="[s] arming refused")
    p.add_argument("--no-gps", action="store_true", help="no GPS: origin only by message")
    p.add_argument(
        "--origin-delay", type=float, default=d.origin_delay, help="[s] GPS: EKF origin after"
    )
    p.add_argument(
        "--home",
        type=lambda s: _pair(s, 4, "--home"),
        default=(*d.home, d.heading),
        help="LAT,LON,ALT,HEADING [deg, deg, m, deg clockwise from north] (as SITL's --home)",
    )
    p.add_argument(
        "--start",
        type=lambda s: _pair(s, 2, "--start"),
        default=d.start,
        help="N,E [m] from home",
    )
    p.add_argument("--max-speed", type=float, default=r.max_speed, help="[m/s]")
    p.add_argument("--min-speed", type=float, default=r.min_speed, help="[m/s]")
    p.add_argument("--max-yaw-rate", type=float, default=r.max_yaw_rate, help="[rad/s]")
    p.add_argument("--max-accel", type=float, default=r.max_accel, help="[m/s^2]")
    p.add_argument("--max-brake", type=float, default=r.max_brake, help="[m/s^2]")
    p.add_argument("--max-yaw-accel", type=float, default=r.max_yaw_accel, help="[rad/s^2]")
    p.add_argument("--guided-timeout", type=float, default=d.guided_timeout, help="[s]")
    p.add_argument("--boot-time", type=float, default=d.boot_time, help="[s] INITIALISING")
    p.add_argument(
        "--response",
        type=lambda s: _pair(s, 4, "--response"),
        default=astuple(d.response),
        help="SPEED_DELAY,SPEED_TAU,YAW_DELAY,YAW_TAU [s]: the answer to a target",
    )
    p.add_argument("--signing-key", type=Path, default=None, help="MAVLink 2 signing key file")
    p.add_argument("--events", type=Path, default=None, help="JSON lines of what it received")
    p.add_argument("--drop-for", type=float, default=2.0, help="[s] link drop on SIGUSR1")
    p.add_argument(
        "--no-wait", action="store_true", help="start at once, not at the first client's connect"
    )
    return p


def config_of(args: argparse.Namespace) -> EmulatorConfig:
    robot = RobotParams(
        max_speed=args.max_speed,
        min_speed=args.min_speed,
        max_yaw_rate=args.max_yaw_rate,
        max_accel=args.max_accel,
        max_brake=args.max_brake,
        max_yaw_accel=args.max_yaw_accel,
        kinematics=args.kinematics,
        min_turn_radius=args.min_turn_radius,
    )
    lat, lon, alt, heading = args.home
    return EmulatorConfig(
        robot=robot,
        arm_delay=args.arm_delay,
        gps=not args.no_gps,
        origin_delay=args.origin_delay,
        home=(lat, lon, alt),
        heading=heading,
        start=(args.start[0], args.start[1]),
        guided_timeout=args.guided_timeout,
        boot_time=args.boot_time,
        response=Response(*args.response),
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.tcp is None and args.udp is None:
        print("rover_emulator: give --tcp HOST:PORT and/or --udp HOST:PORT", file=sys.stderr)
        return 2
    try:
        cfg = config_of(args)
    except ValueError as exc:
        print(f"rover_emulator: {exc}", file=sys.stderr)
        return 2
    try:
        key = read_signing_key(args.signing_key) if args.signing_key is not None else None
    except (OSError, ValueError) as exc:
        print(f"rover_emulator: signing key: {exc}", file=sys.stderr)
        return 2
    events = args.events.open("a") if args.events is not None else None
    try:
        server = EmulatorServer(
            RoverModel(cfg), args.tcp, args.udp, key, events, args.drop_for, not args.no_wait
        )
    except OSError as exc:
        print(f"rover_emulator: cannot listen: {exc.strerror or exc}", file=sys.stderr)
        return 1

    def on_stop(_signum: int, _frame: FrameType | None) -> None:
        server.stop = True

    def on_drop(_signum: int, _frame: FrameType | None) -> None:
        server.drop_requested = True

    signal.signal(signal.SIGTERM, on_stop)
    signal.signal(signal.SIGINT, on_stop)
    signal.signal(signal.SIGUSR1, on_drop)
    where = ", ".join(
        f"{k} {a[0]}:{a[1]}" for k, a in (("tcp", args.tcp), ("udp", args.udp)) if a is not None
    )
    print(f"rover_emulator: {cfg.robot.kinematics} rover on {where}", file=sys.stderr, flush=True)
    try:
        server.run()
    finally:
        server.close()
        if events is not None:
            events.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
