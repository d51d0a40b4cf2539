# The stack of `zennav up`, one container per service, all from one image (Dockerfile).
#
# Same service names and the same stack config as `zennav up` (configs/stack.yaml), except that
# the endpoints are explicit (configs/compose.yaml): every container is on the host network and
# Zenoh runs as an explicit full mesh of loopback peers (multicast scouting off), each service
# listening on its own endpoint of the config and connecting to all the others': 7447 is the
# supervisor and the command-line tools ("up"), map_server 7448, global_planner 7449,
# keypoint_manager 7450, local_planner 7451, world_sim 7452, recorder 7453 (it writes its MCAP
# recordings into ./build/recordings on the host), rerun_sink 7454 (./out/rerun_sink.rrd). No
# router is needed, and a
# container is `python -m services.<name> --config FILE` and nothing more: the same command
# runs the service on a robot with that robot's config.
#
#   .venv/bin/pip wheel --wheel-dir build/wheelhouse .   # once: the image installs offline
#   docker-compose up -d            # or `docker compose up -d` (compose v2)
#   docker-compose logs -f world_sim
#   docker-compose down
#
# The stack waits for a goal (world_sim starts on the first goal); `make compose-test` builds
# everything from scratch, sends the goal and waits for the robot to reach it.
# Kept to what both docker-compose 1.29 and compose v2 accept (no top-level `name:`).

x-zennav: &zennav
  image: ${ZENNAV_IMAGE:-zennav:latest}
  build:
    context: .
    args:
      BASE_IMAGE: ${ZENNAV_BASE_IMAGE:-python:3.11-slim}
  network_mode: host
  restart: on-failure
  stop_grace_period: 5s

services:
  map_server:
    <<: *zennav
    command:
      - python
      - -m
      - services.map_server
      - --config=/opt/zennav/configs/compose.yaml

  global_planner:
    <<: *zennav
    command:
      - python
      - -m
      - services.global_planner
      - --config=/opt/zennav/configs/compose.yaml

  keypoint_manager:
    <<: *zennav
    command:
      - python
      - -m
      - services.keypoint_manager
      - --config=/opt/zennav/configs/compose.yaml

  local_planner:
    <<: *zennav
    command:
      - python
      - -m
      - services.local_planner
      - --config=/opt/zennav/configs/compose.yaml

  world_sim:
    <<: *zennav
    command:
      - python
      - -m
      - services.world_sim
      - --config=/opt/zennav/configs/compose.yaml

  recorder:
    <<: *zennav
    command:
      - python
      - -m
      - services.recorder
      - --config=/opt/zennav/configs/compose.yaml
    volumes:
      - ./build/recordings:/recordings

  # The Rerun view of the run: out/rerun_sink.rrd, relative to / in the container, is
  # ./out/rerun_sink.rrd here (open it with `rerun out/rerun_sink.rrd`).
  rerun_sink:
    <<: *zennav
    volumes:
      - ./out:/out
    command:
      - python
      - -m
      - services.rerun_sink
      - --config=/opt/zennav/configs/compose.yaml
