"""map_server as data (common.node.ServiceSpec): the known map, marked and cleared by the
robot's sensing, served to the planners."""

from common.node import FileKey, ServiceSpec
from services.map_server.config import MapServerConfig
from services.map_server.node import MapServerNode

SPEC = ServiceSpec(
    name="map_server",
    config=MapServerConfig,
    make_node=MapServerNode,
    role="robot",
    inputs=("pose", "scan", "obstacles"),
    outputs=("map",),
    files=(FileKey("map", "map"),),
)
