# The stack of docker-compose.yml: configs/stack.yaml with fixed ports, because each service
# runs in its own container and finds the others by port (see zennav/stack_config.py).
# On the host network: the goal sender/supervisor listens on tcp/127.0.0.1:7447 ("up" in
# stack_config.mesh), map_server 7448, global_planner 7449, keypoint_manager 7450,
# local_planner 7451, world_sim 7452; every process connects to all the others.
robot: robot0
scenario: ../zennav/scenarios/paper_fusion.yaml
services: [map_server, global_planner, keypoint_manager, local_planner, world_sim]
speedup: 1.0
ports_base: 7447
timeout: 300.0
