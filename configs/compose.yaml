# The stack of docker-compose.yml: configs/stack.yaml with explicit endpoints, because each
# service runs in its own container and finds the others by port (common/stack.py). On the
# host network every process listens on its own endpoint and connects to all the others (a
# full mesh, multicast scouting off): the supervisor and the command-line tools ("up") on
# 7447, then map_server 7448, global_planner 7449, keypoint_manager 7450, local_planner 7451,
# world_sim 7452, recorder 7453 (it writes into /recordings, a volume of docker-compose.yml),
# rerun_sink 7454. Each container runs `python -m services.<name> --config` this file and
# reads its endpoints from here.
namespace: robot0
time_base: sim
services: [map_server, global_planner, keypoint_manager, local_planner, world_sim, recorder, rerun_sink]
endpoints:
  up: tcp/127.0.0.1:7447
  map_server: tcp/127.0.0.1:7448
  global_planner: tcp/127.0.0.1:7449
  keypoint_manager: tcp/127.0.0.1:7450
  local_planner: tcp/127.0.0.1:7451
  world_sim: tcp/127.0.0.1:7452
  recorder: tcp/127.0.0.1:7453
  rerun_sink: tcp/127.0.0.1:7454
robot: {}
map_server:
  map: ../maps/paper_fusion.yaml   # the paper scenario's known map
global_planner: {}
keypoint_manager: {}
local_planner: {}
world_sim:
  scenario: ../zennav/scenarios/paper_fusion.yaml
  # in the container's own files: a restart (restart: on-failure) resumes the run; a new
  # container (down, then up) starts a new one
  checkpoint: /tmp/world_sim.checkpoint.json
recorder:
  out: /recordings/zennav-{time}.mcap   # a volume: the host's build/recordings
rerun_sink: {}          # writes out/rerun_sink.rrd: /out in its container, ./out on the host
