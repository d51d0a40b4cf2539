# configs/compose.yaml under the secure profile (docs/security.md), for docker-compose.yml with
# docker-compose.secure.yml: the same stack and ports, every endpoint tls/, and the keys in
# /keys, where each container mounts the host's build/keys (zennav keys --out build/keys
# --config configs/compose-secure.yaml makes them). Each container writes its own Zenoh
# config there (zennav security) before it starts its service.
namespace: robot0
time_base: sim
services: [map_server, global_planner, keypoint_manager, local_planner, world_sim, recorder, rerun_sink]
endpoints:
  up: tls/127.0.0.1:7447
  map_server: tls/127.0.0.1:7448
  global_planner: tls/127.0.0.1:7449
  keypoint_manager: tls/127.0.0.1:7450
  local_planner: tls/127.0.0.1:7451
  world_sim: tls/127.0.0.1:7452
  recorder: tls/127.0.0.1:7453
  rerun_sink: tls/127.0.0.1:7454
robot: {}
security: {enabled: true, dir: /keys}
map_server:
  map: ../maps/paper_fusion.yaml   # the paper scenario's known map
global_planner: {}
keypoint_manager: {}
local_planner: {}
world_sim:
  scenario: ../zennav/scenarios/paper_fusion.yaml
  checkpoint: /tmp/world_sim.checkpoint.json   # in the container's own files, as compose.yaml
recorder:
  out: /recordings/zennav-{time}.mcap   # a volume: the host's build/recordings
rerun_sink: {}          # writes out/rerun_sink.rrd: /out in its container, ./out on the host
