# docker-compose.yml under the secure profile (docs/security.md): TLS with mutual
# authentication, user/password and the access-control list. Over the base file:
#
#   zennav keys --out build/keys --config configs/compose-secure.yaml   # once, on the host
#   docker-compose -f docker-compose.yml -f docker-compose.secure.yml up -d
#
# Each container mounts build/keys at /keys, writes its own Zenoh config there
# (/keys/zenoh/<name>.json5, with the container's paths) and then runs its service with
# configs/compose-secure.yaml: configs/compose.yaml with tls/ endpoints and the keys in /keys.

services:
  map_server:
    volumes:
      - ./build/keys:/keys
    command:
      - sh
      - -c
      - >-
        zennav security --config=/opt/zennav/configs/compose-secure.yaml map_server >/dev/null &&
        exec python -m services.map_server --config=/opt/zennav/configs/compose-secure.yaml

  global_planner:
    volumes:
      - ./build/keys:/keys
    command:
      - sh
      - -c
      - >-
        zennav security --config=/opt/zennav/configs/compose-secure.yaml global_planner >/dev/null &&
        exec python -m services.global_planner --config=/opt/zennav/configs/compose-secure.yaml

  keypoint_manager:
    volumes:
      - ./build/keys:/keys
    command:
      - sh
      - -c
      - >-
        zennav security --config=/opt/zennav/configs/compose-secure.yaml keypoint_manager >/dev/null &&
        exec python -m services.keypoint_manager --config=/opt/zennav/configs/compose-secure.yaml

  local_planner:
    volumes:
      - ./build/keys:/keys
    command:
      - sh
      - -c
      - >-
        zennav security --config=/opt/zennav/configs/compose-secure.yaml local_planner >/dev/null &&
        exec python -m services.local_planner --config=/opt/zennav/configs/compose-secure.yaml

  world_sim:
    volumes:
      - ./build/keys:/keys
    command:
      - sh
      - -c
      - >-
        zennav security --config=/opt/zennav/configs/compose-secure.yaml world_sim >/dev/null &&
        exec python -m services.world_sim --config=/opt/zennav/configs/compose-secure.yaml

  recorder:
    volumes:
      - ./build/keys:/keys
    command:
      - sh
      - -c
      - >-
        zennav security --config=/opt/zennav/configs/compose-secure.yaml recorder >/dev/null &&
        exec python -m services.recorder --config=/opt/zennav/configs/compose-secure.yaml

  rerun_sink:
    volumes:
      - ./build/keys:/keys
    command:
      - sh
      - -c
      - >-
        zennav security --config=/opt/zennav/configs/compose-secure.yaml rerun_sink >/dev/null &&
        exec python -m services.rerun_sink --config=/opt/zennav/configs/compose-secure.yaml
