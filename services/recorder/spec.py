"""recorder as data (common.node.ServiceSpec): every key of the robot into MCAP."""

from common.node import Override, ServiceSpec
from common.topics import REGISTRY
from services.recorder.config import RecorderConfig
from services.recorder.node import RecorderNode

SPEC = ServiceSpec(
    name="recorder",
    config=RecorderConfig,
    make_node=RecorderNode,
    role="observer",
    inputs=tuple(t.name for t in REGISTRY),  # its section's keys may narrow it
    outputs=(),
    overrides=(Override("--out", "out"),),  # `zennav up --out DIR`: DIR/recording.mcap
    cpu=RecorderConfig.cpu,
)
