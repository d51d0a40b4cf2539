"""local_planner as data (common.node.ServiceSpec): the velocity command toward the key
point."""

from common.node import ServiceSpec
from services.local_planner.config import LocalPlannerConfig
from services.local_planner.node import LocalPlannerNode

SPEC = ServiceSpec(
    name="local_planner",
    config=LocalPlannerConfig,
    make_node=LocalPlannerNode,
    role="robot",
    inputs=("pose", "scan", "obstacles", "odom", "keypoint", "path", "goal_status", "map"),
    outputs=("cmd_vel", "candidates", "local_status", "replan"),
)
