# The default stack of `zennav up`: the whole simulation on this machine, on the paper's
# fusion scenario. common/stack.py documents the launch keys; `zennav defaults` lists every
# section's keys with their defaults and units (an empty section takes them all).
namespace: robot0
time_base: sim
services: [map_server, global_planner, keypoint_manager, local_planner, world_sim, recorder, rerun_sink]
robot: {}               # the robot profile: radius, speed, yaw-rate and acceleration limits
map_server:
  map: ../maps/paper_fusion.yaml   # the paper scenario's known map (a real robot: its own map)
global_planner: {}
keypoint_manager: {}
local_planner: {}
world_sim:
  scenario: ../zennav/scenarios/paper_fusion.yaml
recorder: {}            # every key of the robot into MCAP (zennav up --out DIR: DIR/recording.mcap)
rerun_sink: {}          # the view: an .rrd (zennav up --headless: into --out), or a viewer
