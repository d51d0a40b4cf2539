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
- nothing is sent unless the link is up, the vehicle is in GUIDED and armed, and the bridge
  has it (not the pilot); a period with a command withheld counts as suppressed;
- start-up as the autopilot behaves (measured on ArduPilot's Rover SITL): it boots in
  INITIALISING, where a mode change is refused ("Flight mode change failed") and it comes up
  in MANUAL, its initial mode, which is nobody's decision; it refuses to arm ("Arm: ...",
  "PreArm: ...") until its EKF uses GPS. So the bridge waits out the boot, asks for GUIDED
  every ``mode_period`` until it is in it (a refusal by COMMAND_ACK, STATUSTEXT or a heartbeat
  that reverts is simply asked again), arms with a doubling back-off while refused and keeps
  the autopilot's own words for why. The vehicle is the bridge's once it is GUIDED and armed
  (:class:`Stage`); only after that is a mode change or a disarm it did not ask for the
  pilot's: reported, respected, and taken back only with ``resume_after_pilot``;
- a vehicle that reboots (INITIALISING again, or its boot time going back) or whose link
  comes back is started over, as configured, without restarting the bridge;
- the preflight says in words why the vehicle will not move.
"""

from __future__ import annotations

import enum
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
    system_status: int = p.MAV_STATE_ACTIVE  # MAV_STATE

    @property
    def booting(self) -> bool:
        """The autopilot is still starting: it takes no mode change yet."""
        return self.custom_mode == p.ROVER_MODE_INITIALISING or self.system_status in (
            p.MAV_STATE_UNINIT,
            p.MAV_STATE_BOOT,
        )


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


@dataclass(frozen=True)
class StatusText:
    severity: int  # MAV_SEVERITY: 0 emergency ... 7 debug
    text: str


MODE_FAILED = "Flight mode change failed"  # Rover's STATUSTEXT when a mode change is refused
ARM_PREFIXES = ("PreArm:", "Arm:")  # Rover's STATUSTEXT for a pre-arm or arming refusal
REBOOT_SLACK = 1000  # [ms] boot time this far behind the last seen: the vehicle rebooted


class Stage(enum.Enum):
    """Where the bridge is with the vehicle; the value is the word on the wire (VehicleStatus)."""

    NO_LINK = "no_link"  # no fresh heartbeat
    BOOTING = "booting"  # INITIALISING: no mode change takes yet
    MODE = "mode"  # asking for GUIDED
    ARMING = "arming"  # in GUIDED, arming (refused while the pre-arm checks fail)
    OPERATOR = "operator"  # needs GUIDED or arming that the config leaves to someone else
    DRIVING = "driving"  # GUIDED and armed: the bridge commands it
    PILOT = "pilot"  # the pilot changed the mode or disarmed: hands off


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
    """(v, w) within the robot profile's speed and yaw-rate limits (a car's |w| <= |v| / r_min
    too); CommandRefused if either is not finite."""
    if not (math.isfinite(v) and math.isfinite(w)):
        raise CommandRefused(f"velocity command ({v}, {w}) is not finite")
    v = min(max(v, robot.min_speed), robot.max_speed)
    limit = robot.max_yaw_rate_at(v)
    w = min(max(w, -limit), limit)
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
    resume_after_pilot: bool
    arm_retry_first: float  # [s]
    arm_retry_max: float  # [s]
    ekf_origin: tuple[float, float, float] | None  # [deg, deg, m]
    placement: MapPlacement
    ignored_after: float  # [s]
    moving_speed: float  # [m/s]
    moved_distance: float  # [m]
    signing: bool  # the bridge signs what it sends (it has a signing key)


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

    def reset(self) -> None:
        self.next_at, self.wait, self.attempts = -math.inf, self.first, 0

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
        # the vehicle's start-up, and who has it (see Stage)
        self.booted = False  # seen out of INITIALISING on this link
        self.boot_ms: int | None = None  # the vehicle's newest time since boot [ms]
        self.engaged = False  # the bridge had it GUIDED and armed (since the link or a reboot)
        self.pilot = False  # after that, the pilot changed its mode or disarmed it
        self.pilot_note = ""
        self.mode_asks = 0  # GUIDED requests since the start-up began
        self.refusal = ""  # the vehicle's newest refusal of GUIDED or arming, in its words
        self.reboots = 0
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
        # signatures: when the vehicle's frames last failed the key, or last came signed
        self.bad_signature_at = -math.inf
        self.bad_signatures = 0
        self.signed_at = -math.inf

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
        """A new link or a rebooted vehicle: everything is asked for again, from the start."""
        self.seen.clear()
        self._requested.clear()
        self.custom_mode = None
        self.armed = False
        self.local = None
        self.attitude = None
        self.booted = False
        self.boot_ms = None
        self.engaged = self.pilot = False
        self.pilot_note = self.refusal = ""
        self.mode_asks = 0
        self.backoff.reset()
        self.moving_since = None

    def _rebooted(self, why: str) -> None:
        self.reboots += 1
        self.events.append(f"the vehicle rebooted ({why}): starting it over")
        self._session_reset()

    def on_signatures(self, bad: int, signed: int, now: float) -> None:
        """``bad`` frames refused for their signature (the bridge's key is not the vehicle's,
        or the vehicle does not sign), ``signed`` frames that came signed, since the last call."""
        if bad:
            self.bad_signatures += bad
            self.bad_signature_at = now
        if signed:
            self.signed_at = now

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
        if hb.booting and self.booted:
            self._rebooted(f"{p.mode_name(hb.custom_mode)} again")
        if now - self.heartbeat_at <= 1.5 / self.s.heartbeat_rate:
            self.seen.add(p.MSG_HEARTBEAT)  # at the rate asked for (or near it)
        self.heartbeat_at = now
        self.heartbeats += 1
        self.vehicle_type, self.autopilot = hb.type, hb.autopilot
        old_mode, old_armed = self.custom_mode, self.armed
        self.custom_mode = hb.custom_mode
        self.armed = bool(hb.base_mode & p.MAV_MODE_FLAG_SAFETY_ARMED)
        if not hb.booting and not self.booted:
            self.booted = True
            self.events.append(f"the vehicle is up, in {p.mode_name(hb.custom_mode)}")
        guided = hb.custom_mode == p.ROVER_MODE_GUIDED
        if old_mode is not None and old_mode != hb.custom_mode:
            self.events.append(f"mode {p.mode_name(old_mode)} -> {p.mode_name(hb.custom_mode)}")
        if old_mode is not None and old_armed != self.armed:
            self.events.append("armed" if self.armed else "disarmed")
        if self.armed:
            self.refusal = ""
        if self.engaged and not self.pilot and not (guided and self.armed):
            self.pilot = True  # the bridge asked for neither: the pilot's (or the autopilot's)
            what = "disarmed" if guided else f"mode changed to {p.mode_name(hb.custom_mode)}"
            self.pilot_note = f"{what} by the pilot: not commanding"
            self.events.append(self.pilot_note)
        elif self.pilot and guided and old_mode != hb.custom_mode:
            if self.s.resume_after_pilot:
                self.pilot, self.engaged, self.pilot_note = False, False, ""
                self.backoff.reset()
                self.events.append("the pilot gave GUIDED back: taking the vehicle again")
            else:
                self.pilot_note = (
                    "the pilot gave GUIDED back: not commanding (resume_after_pilot: false)"
                )
                self.events.append(self.pilot_note)
        if self.booted and not self.pilot and guided and self.armed and not self.engaged:
            self.engaged = True
            self.events.append("the vehicle is GUIDED and armed: commanding")

    def on_boot_time(self, ms: int, now: float) -> None:
        """The vehicle's time since boot (ATTITUDE.time_boot_ms): going back is a reboot."""
        if self.boot_ms is not None and ms + REBOOT_SLACK < self.boot_ms:
            self._rebooted(f"its boot time went back from {self.boot_ms} to {ms} ms")
            self.heartbeat_at = now  # the link is up: the next heartbeat says the rest
        self.boot_ms = ms

    def on_text(self, msg: StatusText, now: float) -> None:
        """A STATUSTEXT: a refusal of GUIDED or of arming is kept in the vehicle's words."""
        text = msg.text.strip()
        if text.startswith(MODE_FAILED) or text.startswith(ARM_PREFIXES):
            self.refusal = text
        if text.startswith(MODE_FAILED) and self.stage(now) is Stage.MODE:
            self._requested.pop("mode", None)  # asked again at once: it can take it now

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
                    f"arming refused ({p.result_name(msg.result)}), attempt "
                    f"{self.backoff.attempts}; next in {self.backoff.next_at - now:.1f} s"
                )
        elif msg.command == p.MAV_CMD_DO_SET_MODE and msg.result != p.MAV_RESULT_ACCEPTED:
            self.refusal = f"GUIDED refused ({p.result_name(msg.result)})"
            self.events.append(self.refusal)

    def stage(self, now: float) -> Stage:
        """Where the start-up is, from what the vehicle last said."""
        guided = self.custom_mode == p.ROVER_MODE_GUIDED
        if not self.heartbeat_fresh(now):
            return Stage.NO_LINK
        if not self.booted:
            return Stage.BOOTING
        if self.pilot:
            return Stage.PILOT
        if self.engaged:
            return Stage.DRIVING
        if not guided:
            return Stage.MODE if self.s.set_guided else Stage.OPERATOR
        return Stage.ARMING if self.s.arm else Stage.OPERATOR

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
        """Targets go out only to a live vehicle in GUIDED and armed that the bridge has: the
        DRIVING stage (a heartbeat out of GUIDED or disarmed turns it into PILOT)."""
        return self.stage(now) is Stage.DRIVING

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
        stage = self.stage(now)
        if stage is Stage.MODE and self._again("mode", now, s.mode_period):
            self.mode_asks += 1
            out.append(SetMode(p.ROVER_MODE_GUIDED))
        if stage is Stage.ARMING and self.backoff.due(now):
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
            if now - self.bad_signature_at <= self.s.heartbeat_timeout:
                why.append(
                    f"{self.bad_signatures} messages from the vehicle refused for their "
                    "signature: it signs with another key than signing_key, or not at all"
                )
            return why
        mode = p.mode_name(self.custom_mode) if self.custom_mode is not None else "unknown"
        refused = f": {self.refusal}" if self.refusal else ""
        stage = self.stage(now)
        if stage is Stage.BOOTING:
            why.append(f"the vehicle is starting ({mode})")
        elif stage is Stage.PILOT:
            why.append(
                f"the pilot has it (mode {mode}, {'' if self.armed else 'not '}armed): "
                f"{self.pilot_note}"
            )
        elif stage is Stage.MODE:
            why.append(f"not in GUIDED (mode {mode}): asked {self.mode_asks}x{refused}")
        elif stage is Stage.ARMING:
            tries = self.backoff.attempts
            why.append(
                f"not armed{refused} (arming attempt {tries}, retrying)"
                if tries
                else "not armed: arming"
            )
        elif stage is Stage.OPERATOR:
            if self.custom_mode != p.ROVER_MODE_GUIDED:
                why.append(f"not in GUIDED (mode {mode}; set_guided: false: set it yourself)")
            if not self.armed:
                why.append("not armed (arm: false: arm it yourself)")
        if (
            stage in (Stage.MODE, Stage.ARMING)
            and not self.s.signing
            and now - self.signed_at <= self.s.heartbeat_timeout
        ):
            why.append(
                "the vehicle signs its messages and no signing_key is set: "
                "it ignores the bridge's unsigned commands"
            )
        if self.origin is None and self.local is None:
            hint = " (set ekf_origin when there is no GPS)"
            if self.s.ekf_origin:
                hint = ""
            elif self.gps_fix is not None and self.gps_fix >= 3:
                hint = " (GPS has a 3D fix: the EKF is still converging)"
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
