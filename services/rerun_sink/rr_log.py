"""The scene's shapes (services/rerun_sink/scene.py) as Rerun calls, the default blueprint,
and the sinks: an .rrd file, a served viewer (gRPC, for a browser or a viewer on another
machine), or a spawned viewer. Everything goes through one explicit RecordingStream (no
global recording), on the ``stamp`` timeline: the messages' own stamps [s].

The world is ENU (x east, y north); Rerun's 2D views draw y down, so ``world`` carries one
static transform that flips y for display, and every entity below it logs ENU metres as they
are. The map is an image placed by its own transform (row 0, the north edge, at the top).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Literal

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from services.rerun_sink.scene import Arrows, Frame, Grid, Points, Scalar, Strips

TIMELINE = "stamp"
APP_ID = "zennav"
SinkKind = Literal["rrd", "serve", "spawn"]
SCALARS = ("v", "w", "distance_to_goal", "plan_ms", "loop_latency_ms")


def blueprint() -> rrb.Blueprint:
    """The default layout: the world on the left, the scalars stacked on the right."""
    plots = [rrb.TimeSeriesView(origin=f"plots/{name}", name=name) for name in SCALARS]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/", contents="world/**", name="world (ENU)"),
            rrb.Vertical(*plots),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def new_stream(recording_id: str | None = None) -> rr.RecordingStream:
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    # y up on screen: the ENU world flipped once, for display only
    rec.log("world", rr.Transform3D(mat3x3=np.diag([1.0, -1.0, 1.0])), static=True)
    return rec


def connect(
    rec: rr.RecordingStream,
    kind: SinkKind,
    rrd: Path | None,
    grpc_port: int,
    memory_limit: str,
    bind: str = "127.0.0.1",
) -> str:
    """Send ``rec`` to its sink; what a user opens to see it (a path or a URL)."""
    bp = blueprint()
    if kind == "rrd":
        assert rrd is not None
        rrd.parent.mkdir(parents=True, exist_ok=True)
        rec.save(rrd, default_blueprint=bp)
        return str(rrd)
    if kind == "serve":
        # the server keeps at most memory_limit, dropping the oldest: a slow viewer costs nothing
        server = rr.RelayServerSink(
            bind_ip=bind, port=grpc_port, server_memory_limit=memory_limit, newest_first=True
        )
        rec.set_sinks(server, default_blueprint=bp)
        return f"rerun+http://{bind}:{grpc_port}/proxy"
    os.environ["PATH"] = viewer_path(os.environ.get("PATH", ""))
    rec.spawn(port=grpc_port, memory_limit=memory_limit, default_blueprint=bp)
    return f"rerun+http://127.0.0.1:{grpc_port}/proxy"


def viewer_path(path: str) -> str:
    """``path`` (a PATH value) with this interpreter's scripts directory first when the
    viewer (rerun-sdk's ``rerun`` executable) is installed there: rerun-sdk looks for it on
    PATH only, and a stack started as ``.venv/bin/zennav up`` without the venv activated
    failed with "Failed to find Rerun Viewer executable in PATH"."""
    scripts = Path(sys.executable).parent
    if not (scripts / "rerun").is_file() or str(scripts) in path.split(os.pathsep):
        return path
    return os.pathsep.join([str(scripts), path]) if path else str(scripts)


def log_frame(rec: rr.RecordingStream, frame: Frame) -> None:
    """Every shape of ``frame`` at its stamp."""
    rec.set_time(TIMELINE, duration=frame.stamp)
    for s in frame.shapes:
        if isinstance(s, Points):
            rec.log(
                s.path,
                rr.Points2D(s.positions, radii=s.radii, colors=np.asarray(s.colors, np.uint8)),
            )
        elif isinstance(s, Strips):
            rec.log(
                s.path,
                rr.LineStrips2D(
                    list(s.strips), radii=s.width / 2, colors=np.asarray(s.colors, np.uint8)
                ),
            )
        elif isinstance(s, Arrows):
            rec.log(s.path, rr.Arrows2D(origins=s.origins, vectors=s.vectors, colors=[s.color]))
        elif isinstance(s, Grid):
            _grid(rec, s)
        elif isinstance(s, Scalar):
            rec.log(s.path, rr.Scalars(s.value))


def _grid(rec: rr.RecordingStream, g: Grid) -> None:
    h = g.blocked.shape[0]
    ox, oy = g.origin
    res = g.resolution
    # pixel (col, row) -> ENU (ox + col*res, oy + (h - row)*res): row 0 is the north edge
    rec.log(
        g.path,
        rr.Transform3D(translation=[ox, oy + h * res, 0.0], mat3x3=np.diag([res, -res, 1.0])),
    )
    gray = np.where(g.blocked, 30, 235).astype(np.uint8)
    rec.log(g.path, rr.Image(gray, color_model="L", draw_order=-10.0))
