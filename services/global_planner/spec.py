"""global_planner as data (common.node.ServiceSpec): the path to the goal on the map."""

from common.node import ServiceSpec
from services.global_planner.config import GlobalPlannerConfig
from services.global_planner.node import GlobalPlannerNode

SPEC = ServiceSpec(
    name="global_planner",
    config=GlobalPlannerConfig,
    make_node=GlobalPlannerNode,
    role="robot",
    inputs=("pose", "replan", "goal_status", "map"),
    outputs=("path", "plan_result"),
)
