# The stack of `zennav up`, one container per service, all from one image (Dockerfile).
#
# Same service names and the same stack config as `zennav up`, except that the ports are fixed
# (configs/compose.yaml, ports_base 7447): every container is on the host network and Zenoh
# runs as an explicit full mesh of loopback peers (multicast scouting off), exactly the mesh
# zennav/stack_config.mesh gives `zennav up`: 7447 is the goal sender / supervisor ("up"),
# then one port per service in the order of `services`. No router is needed.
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
      - --listen=tcp/127.0.0.1:7448
      - --connect=tcp/127.0.0.1:7447
      - --connect=tcp/127.0.0.1:7449
      - --connect=tcp/127.0.0.1:7450
      - --connect=tcp/127.0.0.1:7451
      - --connect=tcp/127.0.0.1:7452

  global_planner:
    <<: *zennav
    command:
      - python
      - -m
      - services.global_planner
      - --config=/opt/zennav/configs/compose.yaml
      - --listen=tcp/127.0.0.1:7449
      - --connect=tcp/127.0.0.1:7447
      - --connect=tcp/127.0.0.1:7448
      - --connect=tcp/127.0.0.1:7450
      - --connect=tcp/127.0.0.1:7451
      - --connect=tcp/127.0.0.1:7452

  keypoint_manager:
    <<: *zennav
    command:
      - python
      - -m
      - services.keypoint_manager
      - --config=/opt/zennav/configs/compose.yaml
      - --listen=tcp/127.0.0.1:7450
      - --connect=tcp/127.0.0.1:7447
      - --connect=tcp/127.0.0.1:7448
      - --connect=tcp/127.0.0.1:7449
      - --connect=tcp/127.0.0.1:7451
      - --connect=tcp/127.0.0.1:7452

  local_planner:
    <<: *zennav
    command:
      - python
      - -m
      - services.local_planner
      - --config=/opt/zennav/configs/compose.yaml
      - --listen=tcp/127.0.0.1:7451
      - --connect=tcp/127.0.0.1:7447
      - --connect=tcp/127.0.0.1:7448
      - --connect=tcp/127.0.0.1:7449
      - --connect=tcp/127.0.0.1:7450
      - --connect=tcp/127.0.0.1:7452

  world_sim:
    <<: *zennav
    command:
      - python
      - -m
      - services.world_sim
      - --config=/opt/zennav/configs/compose.yaml
      - --listen=tcp/127.0.0.1:7452
      - --connect=tcp/127.0.0.1:7447
      - --connect=tcp/127.0.0.1:7448
      - --connect=tcp/127.0.0.1:7449
      - --connect=tcp/127.0.0.1:7450
      - --connect=tcp/127.0.0.1:7451
