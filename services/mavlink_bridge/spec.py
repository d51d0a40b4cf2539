"""mavlink_bridge as data (common.node.ServiceSpec): a MAVLink vehicle's pose and status on
the bus, the stack's velocity commands to it."""

from common.node import ServiceSpec
from services.mavlink_bridge.config import MavlinkBridgeConfig
from services.mavlink_bridge.node import MavlinkBridgeNode

SPEC = ServiceSpec(
    name="mavlink_bridge",
    config=MavlinkBridgeConfig,
    make_node=MavlinkBridgeNode,
    role="robot",
    inputs=("cmd_vel",),
    outputs=("pose", "odom", "vehicle"),
)
