"""rerun_sink as data (common.node.ServiceSpec): the bus to Rerun, for people to watch."""

from common.node import Override, ServiceSpec
from services.rerun_sink.config import RerunSinkConfig
from services.rerun_sink.node import VIEWED, RerunSinkNode

SPEC = ServiceSpec(
    name="rerun_sink",
    config=RerunSinkConfig,
    make_node=RerunSinkNode,
    role="observer",
    inputs=VIEWED,
    outputs=(),
    # what `zennav up` passes: --headless writes the .rrd into its --out
    overrides=(Override("--sink", "sink"), Override("--rrd", "rrd")),
    cpu=RerunSinkConfig.cpu,
)
