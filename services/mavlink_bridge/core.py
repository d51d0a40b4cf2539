"""The bridge's MAVLink logic as a plain state machine: no sockets, no pymavlink, no bus.

The node feeds it what the vehicle said (:class:`Heartbeat`, :class:`LocalPosition`, ...) and
the stack's velocity commands, each with the time on the bridge's own monotonic clock, and
calls :meth:`BridgeCore.due` to learn what to send now (plain :data:`Action` values that the
node packs into MAVLink). Everything it decides is here, so it is tested exactly:

- a command (v forward [m/s], w CCW [rad/s]) becomes SET_POSITION_TARGET_LOCAL_NED in
  MAV_FRAME_BODY_NED with type_mask 1511, vx = v, vy = 0 (Rover adds a non-zero vy to the
  speed), yaw_rate = -w (MAVLink is clockwise-positive), clamped to the robot profile; a
  non-finite command is refused and never sent;
- the newest command is repeated at the command rate; none fresh for ``command_timeout`` s
  (the dead-man) means zero, sent that moment, and zero keeps being sent;
- nothing is sent unless the link is up, the vehicle is in GUIDED and armed; a period with a
  command withheld counts as suppressed;
- GUIDED is asked for (when configured) until the vehicle has been seen in it once; after
  that a mode change is the pilot's: reported, never overridden. Arming (only with
  ``arm``) likewise, retried with a doubling back-off while refused;
- the preflight says in words why the vehicle will not move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeAlias

from common.kinematics import RobotParams
from services.mavlink_bridge import protocol as p
from services.mavlink_bridge.frames import (
    MapPlacement,
    body_forward_speed,
    ned_to_enu,
    yaw_rate_enu,
)


class CommandRefused(ValueError):
    """A velocity command that cannot be sent (NaN or infinite)."""


# --- vehicle messages, as the core sees them -----------------------------------------------


@dataclass(frozen=True)
class Heartbeat:
    type: int  # MAV_TYPE
    autopilot: int  # MAV_AUTOPILOT
    base_mode: int  # MAV_MODE_FLAG bits
    custom_mode: int  # Rover's mode number


@dataclass(frozen=True)
class LocalPosition:
    x: float  # [m] north of the EKF origin
    y: float  # [m] east
    vx: float  # [m/s] north
    vy: float  # [m/s] east


@dataclass(frozen=True)
class Attitude:
    yaw: float  # [rad] clockwise from north
    yawspeed: float  # [rad/s] clockwise-positive


@dataclass(frozen=True)
class SysStatus:
    voltage: float | None  # [V] None: not measured
    remaining: float | None  # [%] None: not estimated


@dataclass(frozen=True)
class GpsRaw:
    fix_type: int  # GPS_FIX_TYPE: 0-1 no fix, 2 2D, 3 3D, ...


@dataclass(frozen=True)
class GpsOrigin:
    lat: float  # [deg]
    lon: float  # [deg]
    alt: float  # [m] AMSL


@dataclass(frozen=True)
class CommandAck:
    command: int  # MAV_CMD
    result: int  # MAV_RESULT


# --- what to send --------------------------------------------------------------------------


@dataclass(frozen=True)
class VelocityTarget:
    """SET_POSITION_TARGET_LOCAL_NED's fields for a body-frame velocity and yaw rate."""

    vx: float  # [m/s] forward
    vy: float  # [m/s] right (always 0: Rover adds it to the speed)
    yaw_rate: float  # [rad/s] clockwise-positive
    type_mask: int = p.TYPE_MASK_VELOCITY_YAW_RATE
    frame: int = p.MAV_FRAME_BODY_NED


@dataclass(frozen=True)
class SendHeartbeat:
    pass


@dataclass(frozen=True)
class RequestInterval:
    message_id: int
    interval_us: int  # [us] between messages


@dataclass(frozen=True)
class RequestMessage:
    message_id: int


@dataclass(frozen=True)
class SetMode:
    custom_mode: int


@dataclass(frozen=True)
class Arm:
    pass


@dataclass(frozen=True)
class SetOrigin:
    lat: float  # [deg]
    lon: float  # [deg]
    alt: float  # [m] AMSL


Action: TypeAlias = (
    SendHeartbeat | RequestInterval | RequestMessage | SetMode | Arm | SetOrigin | VelocityTarget
)


def clamp_command(v: float, w: float, robot: RobotParams) -> tuple[float, float]:
    """(v, w) within the robot profile's speed and yaw-rate limits; CommandRefused if either
    is not finite."""
    if not (math.isfinite(v) and math.isfinite(w)):
        raise CommandRefused(f"velocity command ({v}, {w}) is not finite")
    v = min(max(v, robot.min_speed), robot.max_speed)
    w = min(max(w, -robot.max_yaw_rate), robot.max_yaw_rate)
    return v, w


def velocity_target(v: float, w: float, robot: RobotParams) -> VelocityTarget:
    """The MAVLink target of a FLU command (v [m/s], w CCW [rad/s]), clamped to the profile."""
    v, w = clamp_command(v, w, robot)
    return VelocityTarget(vx=v, vy=0.0, yaw_rate=-w + 0.0)  # + 0.0: no -0.0 on the wire


class DeadMan:
    """The newest command, or zero once none is fresher than ``timeout`` [s]."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._cmd = (0.0, 0.0)
        self._at = -math.inf

    def command(self, v: float, w: float, now: float) -> None:
        self._cmd, self._at = (v, w), now

    def fresh(self, now: float) -> bool:
        return 0.0 <= now - self._at <= self.timeout

    def current(self, now: float) -> tuple[float, float]:
        return self._cmd if self.fresh(now) else (0.0, 0.0)

    @property
    def expires(self) -> float:
        """[s] when the newest command stops being fresh."""
        return self._at + self.timeout


@dataclass(frozen=True)
class BridgeSettings:
    """The core's part of the bridge's config (services/mavlink_bridge/config.py has the
    defaults and the meaning of each)."""

    command_rate: float  # [Hz]
    command_timeout: float  # [s]
    telemetry_rate: float  # [Hz] LOCAL_POSITION_NED, ATTITUDE
    status_rate: float  # [Hz] GLOBAL_POSITION_INT, SYS_STATUS, GPS_RAW_INT
    heartbeat_rate: float  # [Hz] the vehicle's HEARTBEAT (a mode change is seen sooner)
    heartbeat_timeout: float  # [s]
    request_period: float  # [s] between repeats of an unanswered request
    mode_period: float  # [s] between GUIDED requests
    set_guided: bool
    arm: bool
    arm_retry_first: float  # [s]
    arm_retry_max: float  # [s]
    ekf_origin: tuple[float, float, float] | None  # [deg, deg, m]
    placement: MapPlacement
    ignored_after: float  # [s]
    moving_speed: float  # [m/s]
    moved_distance: float  # [m]


@dataclass(frozen=True)
class PoseOut:
    """A pose and body velocity to put on the bus (map frame, FLU)."""

    x: float  # [m]
    y: float  # [m]
    yaw: float  # [rad]
    v: float  # [m/s]
    w: float  # [rad/s]


class ArmBackoff:
    """When to try arming next: at once, then after first, 2 first, ... up to max [s]."""

    def __init__(self, first: float, most: float) -> None:
        self.first, self.most = first, most
        self.next_at = -math.inf
        self.wait = first
        self.attempts = 0

    def due(self, now: float) -> bool:
        return now >= self.next_at

    def tried(self, now: float) -> None:
        self.attempts += 1
        self.next_at = now + self.wait
        self.wait = min(self.wait * 2.0, self.most)


SLACK = 1e-6  # [s] a tick this early still counts as on time (float rounding)

STREAMED = (
    p.MSG_HEARTBEAT,
    p.MSG_LOCAL_POSITION_NED,
    p.MSG_ATTITUDE,
    p.MSG_GLOBAL_POSITION_INT,
    p.MSG_SYS_STATUS,
    p.MSG_GPS_RAW_INT,
)


class BridgeCore:
    """The bridge's state and decisions; every method takes ``now`` [s] on the bridge's clock."""

    def __init__(self, settings: BridgeSettings, robot: RobotParams) -> None:
        self.s = settings
        self.robot = robot
        self.deadman = DeadMan(settings.command_timeout)
        self.backoff = ArmBackoff(settings.arm_retry_first, settings.arm_retry_max)
        # the link and the vehicle
        self.link_up = False
        self.link_note = "no link yet"
        self.heartbeat_at = -math.inf
        self.heartbeats = 0
        self.vehicle_type: int | None = None
        self.autopilot: int | None = None
        self.custom_mode: int | None = None
        self.armed = False
        self.gps_fix: int | None = None
        self.voltage: float | None = None
        self.remaining: float | None = None
        self.origin: GpsOrigin | None = None
        self.local: LocalPosition | None = None
        self.attitude: Attitude | None = None
        self.reconnects = 0
        # what we asked for, and what the pilot did
        self.guided_seen = False  # once seen in GUIDED, mode changes are the pilot's
        self.armed_seen = False  # once seen armed, a disarm is the pilot's
        self.pilot_note = ""
        self.events: list[str] = []  # for the log, taken by the node
        self.seen: set[int] = set()  # message ids heard since the link came up
        self._requested: dict[str, float] = {}  # request kind -> when last sent
        self.last_heartbeat_sent = -math.inf
        self.next_command = -math.inf  # when the next command period starts
        # counters
        self.sent = 0
        self.refused = 0
        self.suppressed = 0
        self.sent_cmd = (0.0, 0.0)  # (v, w) of the last target sent
        self.moving_target = False  # the last target sent moves the vehicle
        # the preflight's "targets ignored": commanding motion without the position moving
        self.moving_since: float | None = None
        self.moving_from: tuple[float, float] | None = None

    # --- the link ------------------------------------------------------------------------

    def on_link(self, up: bool, now: float, note: str = "") -> None:
        """The transport connected (up) or dropped; a drop stops all commanding at once."""
        if up == self.link_up:
            if not up and note:
                self.link_note = note  # still down: the newest reason
            return
        self.link_up = up
        if up:
            self.link_note = ""
            self._session_reset()
        else:
            self.link_note = note or "link lost"
            self.heartbeat_at = -math.inf
            self.reconnects += 1
            self.events.append(f"link down: {self.link_note}")
        self.moving_since = None

    def _session_reset(self) -> None:
        self.seen.clear()
        self._requested.clear()
        self.custom_mode = None
        self.armed = False
        self.local = None
        self.attitude = None

    def heartbeat_fresh(self, now: float) -> bool:
        return self.link_up and 0.0 <= now - self.heartbeat_at <= self.s.heartbeat_timeout

    def link_age(self, now: float) -> float | None:
        """[s] since the vehicle's last heartbeat; None before any (on this link)."""
        return None if self.heartbeat_at == -math.inf else max(0.0, now - self.heartbeat_at)

    # --- what the vehicle said -----------------------------------------------------------

    def on_heartbeat(self, hb: Heartbeat, now: float) -> None:
        if hb.type == p.MAV_TYPE_GCS or hb.autopilot == p.MAV_AUTOPILOT_INVALID:
            return  # a ground station or another companion, not the vehicle
        if not self.link_up:
            self.on_link(True, now)
        if self.heartbeat_at == -math.inf and self.heartbeats:
            self.events.append("vehicle heartbeat back")
        if now - self.heartbeat_at <= 1.5 / self.s.heartbeat_rate:
            self.seen.add(p.MSG_HEARTBEAT)  # at the rate asked for (or near it)
        self.heartbeat_at = now
        self.heartbeats += 1
        self.vehicle_type, self.autopilot = hb.type, hb.autopilot
        old_mode, old_armed = self.custom_mode, self.armed
        self.custom_mode = hb.custom_mode
        self.armed = bool(hb.base_mode & p.MAV_MODE_FLAG_SAFETY_ARMED)
        guided = hb.custom_mode == p.ROVER_MODE_GUIDED
        if old_mode is not None and old_mode != hb.custom_mode:
            name = p.mode_name(hb.custom_mode)
            if self.guided_seen and not guided:
                self.pilot_note = f"mode changed to {name} by the pilot: not commanding"
                self.events.append(self.pilot_note)
            else:
                self.events.append(f"mode {p.mode_name(old_mode)} -> {name}")
                if guided:
                    self.pilot_note = ""
        if guided:
            self.guided_seen = True
        if old_armed != self.armed and (old_mode is not None):
            self.events.append("armed" if self.armed else "disarmed")
        if self.armed:
            self.armed_seen = True
        elif self.armed_seen and old_armed:
            self.events.append("disarmed by the pilot or the autopilot: not arming again")

    def on_local_position(self, msg: LocalPosition, now: float) -> PoseOut | None:
        """The pose to publish (None until an ATTITUDE gave the yaw)."""
        self.local = msg
        self.seen.add(p.MSG_LOCAL_POSITION_NED)
        self._watch_motion(now)
        return self.pose()

    def on_attitude(self, msg: Attitude) -> None:
        self.attitude = msg
        self.seen.add(p.MSG_ATTITUDE)

    def on_sys_status(self, msg: SysStatus) -> None:
        self.voltage, self.remaining = msg.voltage, msg.remaining
        self.seen.add(p.MSG_SYS_STATUS)

    def on_gps_raw(self, msg: GpsRaw) -> None:
        self.gps_fix = msg.fix_type
        self.seen.add(p.MSG_GPS_RAW_INT)

    def on_global_position(self) -> None:
        self.seen.add(p.MSG_GLOBAL_POSITION_INT)

    def on_origin(self, msg: GpsOrigin) -> None:
        self.origin = msg

    def on_ack(self, msg: CommandAck, now: float) -> None:
        if msg.command == p.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.result == p.MAV_RESULT_ACCEPTED:
                self.events.append("arming accepted")
                # the heartbeat will say so; until then (or its timeout) no second attempt
                self.backoff.next_at = now + self.s.heartbeat_timeout
            else:
                self.events.append(
                    f"arming refused (result {msg.result}), attempt {self.backoff.attempts}; "
                    f"next in {self.backoff.next_at - now:.1f} s"
                )
        elif msg.command == p.MAV_CMD_DO_SET_MODE and msg.result != p.MAV_RESULT_ACCEPTED:
            self.events.append(f"GUIDED refused (result {msg.result})")

    def pose(self) -> PoseOut | None:
        """The newest pose in the map frame and the body velocity (FLU)."""
        if self.local is None or self.attitude is None:
            return None
        a, lp = self.attitude, self.local
        x, y, yaw = ned_to_enu(lp.x, lp.y, a.yaw)
        mx, my, myaw = self.s.placement.to_map(x, y, yaw)
        v = body_forward_speed(lp.vx, lp.vy, a.yaw)
        return PoseOut(mx, my, myaw, v, yaw_rate_enu(a.yawspeed))

    # --- the stack's commands ------------------------------------------------------------

    def on_command(self, v: float, w: float, now: float) -> bool:
        """Take a velocity command; False (and counted refused) when it cannot be sent."""
        try:
            v, w = clamp_command(v, w, self.robot)
        except CommandRefused:
            self.refused += 1
            return False
        self.deadman.command(v, w, now)
        return True

    def commanding_allowed(self, now: float) -> bool:
        """Targets go out only to a live vehicle that is in GUIDED and armed."""
        return self.heartbeat_fresh(now) and self.custom_mode == p.ROVER_MODE_GUIDED and self.armed

    # --- what to send now ----------------------------------------------------------------

    def due(self, now: float) -> list[Action]:
        """Everything to send at ``now``: heartbeat, start-up requests, the command."""
        out: list[Action] = []
        if now - self.last_heartbeat_sent >= 1.0:
            self.last_heartbeat_sent = now
            out.append(SendHeartbeat())
        if self.link_up and self.heartbeat_at > -math.inf and not self.heartbeat_fresh(now):
            age = now - self.heartbeat_at
            self.on_link(False, now, f"no heartbeat for {age:.1f} s")
        if not self.heartbeat_fresh(now):
            self.moving_since = None
            if self._command_period(now) and self.deadman.fresh(now):
                self.suppressed += 1
            return out
        out += self._startup(now)
        # A moving target whose command went stale is replaced by zero at once, not at the
        # next period: the vehicle hears "stop" within command_timeout of the last command.
        expired = self.moving_target and not self.deadman.fresh(now)
        if expired or self._command_period(now):
            if expired:  # handled now: zero sent, or nothing can be sent at all
                self.moving_target = False
                self.next_command = now + 1.0 / self.s.command_rate
            if self.commanding_allowed(now):
                v, w = self.deadman.current(now)
                target = velocity_target(v, w, self.robot)
                self.sent += 1
                self.sent_cmd = (v, w)
                self.moving_target = (v, w) != (0.0, 0.0)
                out.append(target)
                self._command_motion(v, now)
            else:
                self.moving_since = None
                if self.deadman.fresh(now):
                    self.suppressed += 1
        return out

    def next_wake(self) -> float:
        """[s] when ``due`` next has a command to send: the next period, or sooner the moment
        the moving command goes stale."""
        if self.moving_target:
            return min(self.next_command, self.deadman.expires + SLACK)
        return self.next_command

    def _command_period(self, now: float) -> bool:
        """Whether a command period starts at ``now``: on a fixed schedule of 1/command_rate
        (a late tick does not shift the ones after it; one far behind starts it over)."""
        if now < self.next_command - SLACK:
            return False
        period = 1.0 / self.s.command_rate
        self.next_command += period
        if self.next_command <= now:
            self.next_command = now + period
        return True

    def _again(self, kind: str, now: float, period: float) -> bool:
        if now - self._requested.get(kind, -math.inf) < period:
            return False
        self._requested[kind] = now
        return True

    def _startup(self, now: float) -> list[Action]:
        out: list[Action] = []
        s = self.s
        for msg_id in STREAMED:
            if msg_id not in self.seen and self._again(f"interval {msg_id}", now, s.request_period):
                fast = msg_id in (p.MSG_LOCAL_POSITION_NED, p.MSG_ATTITUDE)
                rate = s.telemetry_rate if fast else s.status_rate
                rate = s.heartbeat_rate if msg_id == p.MSG_HEARTBEAT else rate
                out.append(RequestInterval(msg_id, round(1e6 / rate)))
        if self.origin is None and self.local is None:
            if self._again("origin?", now, s.request_period):
                out.append(RequestMessage(p.MSG_GPS_GLOBAL_ORIGIN))
            no_gps = self.gps_fix is None or self.gps_fix < 3
            if s.ekf_origin is not None and no_gps and self._again("origin", now, s.request_period):
                out.append(SetOrigin(*s.ekf_origin))
        guided = self.custom_mode == p.ROVER_MODE_GUIDED
        if (
            s.set_guided
            and not self.guided_seen
            and not guided
            and self._again("mode", now, s.mode_period)
        ):
            out.append(SetMode(p.ROVER_MODE_GUIDED))
        if s.arm and not self.armed_seen and not self.armed and guided and self.backoff.due(now):
            self.backoff.tried(now)
            out.append(Arm())
        return out

    def _command_motion(self, v: float, now: float) -> None:
        if abs(v) < self.s.moving_speed:
            self.moving_since = None
            return
        if self.moving_since is None and self.local is not None:
            self.moving_since = now
            self.moving_from = (self.local.x, self.local.y)

    def _watch_motion(self, now: float) -> None:
        if self.moving_since is None or self.moving_from is None or self.local is None:
            return
        moved = math.dist(self.moving_from, (self.local.x, self.local.y))
        if moved >= self.s.moved_distance:
            self.moving_since = now
            self.moving_from = (self.local.x, self.local.y)

    # --- in words ------------------------------------------------------------------------

    def preflight(self, now: float) -> list[str]:
        """Why the vehicle will not move, in words (empty: nothing in the way)."""
        why: list[str] = []
        if not self.heartbeat_fresh(now):
            age = self.link_age(now)
            note = f" ({self.link_note})" if self.link_note else ""
            if age is None:
                why.append(f"no heartbeat from the vehicle{note}")
            else:
                why.append(f"no heartbeat for {age:.1f} s{note}")
            return why
        if self.custom_mode != p.ROVER_MODE_GUIDED:
            mode = p.mode_name(self.custom_mode) if self.custom_mode is not None else "unknown"
            extra = f"; {self.pilot_note}" if self.pilot_note else ""
            why.append(f"not in GUIDED (mode {mode}){extra}")
        if not self.armed:
            hint = "" if self.s.arm else " (arm: false: arm it yourself)"
            if self.s.arm and self.backoff.attempts:
                hint = f" (arming refused {self.backoff.attempts}x, retrying)"
            why.append(f"not armed{hint}")
        if self.origin is None and self.local is None:
            hint = "" if self.s.ekf_origin else " (set ekf_origin when there is no GPS)"
            why.append(f"no EKF origin: no LOCAL_POSITION_NED{hint}")
        if self.moving_since is not None and now - self.moving_since >= self.s.ignored_after:
            why.append(
                f"targets ignored: no LOCAL_POSITION change while commanding for "
                f"{now - self.moving_since:.1f} s"
            )
        return why

    def take_events(self) -> list[str]:
        out, self.events = self.events, []
        return out
