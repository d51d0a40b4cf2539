# The default stack of `zennav up` (see zennav/stack_config.py for every key).
robot: robot0
scenario: ../zennav/scenarios/paper_fusion.yaml
services: [map_server, global_planner, keypoint_manager, local_planner, world_sim]
speedup: 1.0
ports_base: 0
timeout: 300.0
