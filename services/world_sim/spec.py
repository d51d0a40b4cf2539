"""world_sim as data (common.node.ServiceSpec): the simulated world and its robot, the sim
clock and the verdict. With ``sensors_only`` it reads a vehicle's pose instead of publishing
its own robot's (and neither the clock nor odometry): the wiring here is the sim's own robot."""

from common.node import FileKey, Override, ServiceSpec
from services.world_sim.config import WorldSimConfig
from services.world_sim.node import make_node

SPEC = ServiceSpec(
    name="world_sim",
    config=WorldSimConfig,
    make_node=make_node,
    role="robot",
    inputs=("cmd_vel", "goal", "goal_status"),
    outputs=("clock", "obstacles", "scan", "odom", "pose", "sim_outcome"),
    files=(FileKey("scenario", "scenario", goal=True),),
    overrides=(
        Override("--checkpoint", "checkpoint"),
        Override("--start", "start"),
        Override("--goal", "goal"),
        Override("--fleet", "fleet"),
    ),
    check=WorldSimConfig.check_time_base,
)
