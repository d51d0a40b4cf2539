"""mavlink_bridge: the stack's velocity commands to an ArduPilot Rover, its pose back.

A link thread owns the MAVLink transport (services/mavlink_bridge/link.py): it opens it,
reads and parses, hands every message to the node with its arrival time and wakes it; on an
error or EOF it closes the transport, reports the drop and opens it again every
``reconnect_period`` s. The node's tick (one thread) does the rest through the pure core
(services/mavlink_bridge/core.py): the vehicle's messages update it and each
LOCAL_POSITION_NED is published at once as the map-frame pose (``pose``) and the measured
body velocity (``odom``); ``cmd_vel`` is stored on arrival (the bridge's monotonic clock
judges its age, never a stamp); what the core says is due (its own heartbeat at 1 Hz, the
start-up requests, the velocity target at ``command_rate``) is packed and sent.
VehicleStatus goes on ``vehicle`` every ``status_period`` s and whenever the link, the mode,
the arming or the preflight changes (and is served to late joiners);
the service's status detail is the preflight: why the vehicle will not move.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.mavlink_signing import read_signing_key
from common.messages import Pose2D, PoseStamped, Twist, VehicleStatus
from common.node import Node, NodeContext
from services.mavlink_bridge import core as c
from services.mavlink_bridge import protocol as p
from services.mavlink_bridge.config import MavlinkBridgeConfig
from services.mavlink_bridge.link import LinkError, MavLink, open_transport

READ_TIMEOUT = 0.1  # [s] longest blocking read, so the link thread sees a stop soon
UINT16_MAX = 65535
TICK = 0.005  # [s] longest wait between ticks; shorter when a command period is due sooner


@dataclass(frozen=True)
class Received:
    msg: Any  # a pymavlink message
    at: float  # [s] monotonic, on arrival


@dataclass(frozen=True)
class Signatures:
    bad: int  # frames refused for their signature since the last report
    signed: int  # frames that came signed since the last report
    at: float  # [s] monotonic


@dataclass(frozen=True)
class LinkChange:
    up: bool
    note: str
    at: float  # [s] monotonic


class LinkThread:
    """Opens the transport, reads it, reopens it after a failure; ``send`` from any thread."""

    def __init__(
        self,
        cfg: MavlinkBridgeConfig,
        key: bytes | None,
        deliver: Callable[[Received | LinkChange | Signatures], None],
    ) -> None:
        self.cfg = cfg
        self.key = key
        self.deliver = deliver
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.link: MavLink | None = None
        self.thread = threading.Thread(target=self._run, name="mavlink-link", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def _open(self) -> MavLink | None:
        cfg = self.cfg
        try:
            transport = open_transport(cfg.connection, cfg.baud)
        except LinkError as exc:
            self.deliver(LinkChange(False, str(exc), time.monotonic()))
            return None
        return MavLink(transport, cfg.source_system, cfg.source_component, self.key)

    def _run(self) -> None:
        while not self.stop.is_set():
            link = self._open()
            if link is None:
                self.stop.wait(self.cfg.reconnect_period)
                continue
            with self.lock:
                self.link = link
            self.deliver(LinkChange(True, "", time.monotonic()))
            note = ""
            counted = (0, 0)
            while not self.stop.is_set():
                try:
                    msgs = link.receive(READ_TIMEOUT)
                except (LinkError, OSError, ValueError) as exc:  # ValueError: reset() closed it
                    note = str(exc) or type(exc).__name__
                    break
                with self.lock:
                    if self.link is not link:
                        note = "reset by the bridge"
                        break
                now = time.monotonic()
                for msg in msgs:
                    self.deliver(Received(msg, now))
                seen = (link.bad_signatures, link.signed_frames)
                if seen != counted:
                    self.deliver(Signatures(seen[0] - counted[0], seen[1] - counted[1], now))
                    counted = seen
            with self.lock:
                if self.link is link:
                    self.link = None
            with contextlib.suppress(OSError):
                link.close()
            if not self.stop.is_set():
                self.deliver(LinkChange(False, note, time.monotonic()))
                self.stop.wait(self.cfg.reconnect_period)

    def send(self, build: Callable[[Any], Any]) -> bool:
        """Send ``build(mav)``; False when there is no link (or it failed: it is reset)."""
        with self.lock:
            link = self.link
        if link is None:
            return False
        try:
            link.send(build(link.mav))
        except (LinkError, OSError):
            self.reset()
            return False
        return True

    def reset(self) -> None:
        """Drop the current transport; the thread reopens it."""
        with self.lock:
            link, self.link = self.link, None
        if link is not None:
            with contextlib.suppress(OSError):
                link.close()

    def close(self) -> None:
        self.stop.set()
        self.reset()
        self.thread.join(timeout=2.0)


class MavlinkBridgeNode(Node):
    tick_period = TICK

    def __init__(self, ctx: NodeContext[MavlinkBridgeConfig]) -> None:
        super().__init__(ctx)
        self.cfg: MavlinkBridgeConfig = ctx.config
        self.core = c.BridgeCore(self.cfg.settings(), ctx.robot)
        key = None
        if self.cfg.signing_key is not None:
            key = read_signing_key(Path(ctx.resolve(self.cfg.signing_key)))
        self.inbox: queue.SimpleQueue[Received | LinkChange | Signatures] = queue.SimpleQueue()
        self.link = LinkThread(self.cfg, key, self._deliver)
        self.commands: deque[tuple[float, float, float]] = deque(maxlen=64)
        self.poses = 0
        self.note = ""
        self.last_status = -math.inf
        self.last_vehicle: VehicleStatus | None = None  # what is served to late joiners
        self.last_summary: tuple[object, ...] = ()  # link, mode, armed, preflight: on change
        self.t0 = time.monotonic()

    def _deliver(self, item: Received | LinkChange | Signatures) -> None:
        self.inbox.put(item)
        self.wake.set()

    def start(self) -> None:
        self.subscribe(self.topics.cmd_vel, Twist, self._on_cmd)
        self._subs.append(self.bus.serve(self.topics.vehicle, lambda: self.last_vehicle))
        self.link.start()

    def _on_cmd(self, msg: Twist) -> None:
        with self.lock:
            self.commands.append((msg.v, msg.w, time.monotonic()))

    def waiting_for(self) -> list[str]:
        """Ready means able to drive: else what the vehicle waits for, in the preflight's words."""
        if self.core.heartbeats == 0:
            return ["vehicle heartbeat"]
        now = time.monotonic()
        stage = self.core.stage(now)
        if stage is not c.Stage.DRIVING:
            why = "; ".join(self.core.preflight(now)) or stage.value
            return [f"the vehicle ({why})"]
        return ["vehicle pose (LOCAL_POSITION_NED and ATTITUDE)"] if self.poses == 0 else []

    # --- the tick ------------------------------------------------------------------------

    def tick(self) -> None:
        while True:
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                break
            if isinstance(item, LinkChange):
                self._link_change(item)
            elif isinstance(item, Signatures):
                self.core.on_signatures(item.bad, item.signed, item.at)
            else:
                self._received(item.msg, item.at)
        with self.lock:
            commands = list(self.commands)
            self.commands.clear()
        for v, w, at in commands:
            if not self.core.on_command(v, w, at):
                self.log.warning("refused a velocity command (%s, %s): not finite", v, w)
        now = time.monotonic()
        was_up = self.core.link_up
        for action in self.core.due(now):
            self._send(action)
        if was_up and not self.core.link_up and self.cfg.connection.startswith("tcp:"):
            self.link.reset()  # a silent TCP link: open it again
        for event in self.core.take_events():
            self.note = event
            self.log.info("%s", event)
        # wake for the next command period on time (the run loop waits tick_period at most)
        self.tick_period = min(TICK, max(0.0, self.core.next_wake() - time.monotonic()))
        self.detail = "; ".join(self.core.preflight(now))
        core = self.core
        summary = (core.stage(now), core.custom_mode, core.armed, self.detail)
        if now - self.last_status >= self.cfg.status_period or summary != self.last_summary:
            self.last_status, self.last_summary = now, summary
            self.last_vehicle = self.vehicle_status()
            self.bus.publish(self.topics.vehicle, self.last_vehicle)

    def _link_change(self, item: LinkChange) -> None:
        was = self.core.link_up
        self.core.on_link(item.up, item.at, item.note)
        if item.up and not was:  # a drop is the core's event, logged with the others
            self.log.info("link open: %s", self.cfg.connection)

    def _received(self, msg: Any, at: float) -> None:
        out = feed(self.core, msg, at, self.cfg.target_system, self.cfg.target_component)
        if out is not None:
            self._publish_pose(out)
        elif msg.get_type() == "STATUSTEXT":
            self.log.info("vehicle says: %s", status_text(msg))

    def _publish_pose(self, out: c.PoseOut) -> None:
        t = self.topics
        if not all(math.isfinite(x) for x in (out.x, out.y, out.yaw, out.v, out.w)):
            return  # a vehicle's NaN never reaches the planners
        self.poses += 1
        self.bus.publish(t.pose, PoseStamped(self.header(t.pose), Pose2D(out.x, out.y, out.yaw)))
        self.bus.publish(t.odom, Twist(self.header(t.odom), out.v, out.w))

    def _send(self, action: c.Action) -> None:
        cfg = self.cfg
        boot_ms = int((time.monotonic() - self.t0) * 1000) & 0xFFFFFFFF
        if isinstance(action, c.SetMode):
            self.log.info("asking for %s", p.mode_name(action.custom_mode))
        elif isinstance(action, c.Arm):
            self.log.info("arming (attempt %d)", self.core.backoff.attempts)
        elif isinstance(action, c.SetOrigin):
            o = action
            self.log.info("setting the EKF origin to %.7f, %.7f, %.1f m", o.lat, o.lon, o.alt)
        self.link.send(
            lambda mav: encode(mav, action, cfg.target_system, cfg.target_component, boot_ms)
        )

    def vehicle_status(self) -> VehicleStatus:
        core = self.core
        now = time.monotonic()
        mode = p.mode_name(core.custom_mode) if core.custom_mode is not None else ""
        return VehicleStatus(
            self.header(self.topics.vehicle),
            "up" if core.heartbeat_fresh(now) else "down",
            core.link_age(now),
            self.cfg.connection,
            mode,
            int(core.armed),
            -1 if core.gps_fix is None else core.gps_fix,
            core.voltage,
            core.remaining,
            core.sent,
            core.refused,
            core.suppressed,
            core.reconnects,
            core.sent_cmd[0],
            core.sent_cmd[1],
            "; ".join(core.preflight(now)),
            self.note,
            core.stage(now).value,
        )

    def close(self) -> None:
        self.link.close()
        super().close()


def status_text(msg: Any) -> str:
    """A STATUSTEXT's text (pymavlink gives str or bytes, NUL-padded)."""
    text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode(errors="replace")
    return str(text).rstrip("\x00")


def feed(core: c.BridgeCore, msg: Any, at: float, system: int, component: int) -> c.PoseOut | None:
    """A pymavlink message of the vehicle (``system``, its autopilot ``component``) into the
    core, received at ``at`` [s]; the pose to publish when it was a LOCAL_POSITION_NED."""
    if msg.get_srcSystem() != system:
        return None
    kind = msg.get_type()
    if kind == "HEARTBEAT":
        if msg.get_srcComponent() == component:
            hb = c.Heartbeat(
                msg.type, msg.autopilot, msg.base_mode, msg.custom_mode, msg.system_status
            )
            core.on_heartbeat(hb, at)
    elif kind == "LOCAL_POSITION_NED":
        return core.on_local_position(c.LocalPosition(msg.x, msg.y, msg.vx, msg.vy), at)
    elif kind == "ATTITUDE":
        core.on_boot_time(msg.time_boot_ms, at)
        core.on_attitude(c.Attitude(msg.yaw, msg.yawspeed))
    elif kind == "SYS_STATUS":
        volts = None if msg.voltage_battery == UINT16_MAX else msg.voltage_battery / 1000.0
        left = None if msg.battery_remaining < 0 else float(msg.battery_remaining)
        core.on_sys_status(c.SysStatus(volts, left))
    elif kind == "GPS_RAW_INT":
        core.on_gps_raw(c.GpsRaw(msg.fix_type))
    elif kind == "GLOBAL_POSITION_INT":
        core.on_global_position()
    elif kind == "GPS_GLOBAL_ORIGIN":
        core.on_origin(c.GpsOrigin(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1e3))
    elif kind == "COMMAND_ACK":
        core.on_ack(c.CommandAck(msg.command, msg.result), at)
    elif kind == "STATUSTEXT":
        core.on_text(c.StatusText(msg.severity, status_text(msg)), at)
    return None


def encode(mav: Any, action: c.Action, system: int, component: int, boot_ms: int) -> Any:
    """The pymavlink message of one of the core's actions, for the vehicle (``system``,
    ``component``); ``boot_ms`` [ms] is the bridge's own time since start."""
    ts, tc = system, component

    def long(command: int, *params: float) -> Any:
        args = [*params, *([0.0] * (7 - len(params)))]
        return mav.command_long_encode(ts, tc, command, 0, *args)

    if isinstance(action, c.VelocityTarget):
        a = action
        return mav.set_position_target_local_ned_encode(
            boot_ms,
            ts,
            tc,
            a.frame,
            a.type_mask,
            0.0,
            0.0,
            0.0,
            a.vx,
            a.vy,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            a.yaw_rate,
        )
    if isinstance(action, c.SendHeartbeat):
        return mav.heartbeat_encode(
            p.MAV_TYPE_ONBOARD_CONTROLLER, p.MAV_AUTOPILOT_INVALID, 0, 0, p.MAV_STATE_ACTIVE
        )
    if isinstance(action, c.RequestInterval):
        return long(p.MAV_CMD_SET_MESSAGE_INTERVAL, action.message_id, action.interval_us)
    if isinstance(action, c.RequestMessage):
        return long(p.MAV_CMD_REQUEST_MESSAGE, action.message_id)
    if isinstance(action, c.SetMode):
        return long(p.MAV_CMD_DO_SET_MODE, p.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, action.custom_mode)
    if isinstance(action, c.Arm):
        return long(p.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    o = action  # SetOrigin
    return mav.set_gps_global_origin_encode(
        ts, round(o.lat * 1e7), round(o.lon * 1e7), round(o.alt * 1000), 0
    )
