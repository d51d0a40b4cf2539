"""keypoint_manager as data (common.node.ServiceSpec): holds the goal, follows the path's
key points, asks for a replan when the way is blocked."""

from common.node import ServiceSpec
from services.keypoint_manager.config import KeypointManagerConfig
from services.keypoint_manager.node import KeypointManagerNode

SPEC = ServiceSpec(
    name="keypoint_manager",
    config=KeypointManagerConfig,
    make_node=KeypointManagerNode,
    role="robot",
    inputs=("pose", "scan", "obstacles", "goal", "path", "plan_result", "vehicle", "map"),
    outputs=("goal_status", "keypoint", "replan"),
)
