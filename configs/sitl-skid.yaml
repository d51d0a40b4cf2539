# The whole stack driving an ArduPilot Rover SITL (skid steer: `--model rover-skid`) on its
# default MAVLink port, with world_sim in sensors_only mode supplying the paper scenario's world
# around the vehicle. Start the SITL first (README: "A MAVLink rover"), then
#
#   zennav up --config configs/sitl-skid.yaml --headless --until-goal
#
# The SITL's home is the scenario's start: start it with heading 45 deg (the start_yaw), e.g.
# --home -35.363261,149.165230,584,45. It refuses to arm until its EKF uses GPS (about 48 s
# after start); the bridge retries with back-off and the robot moves once it is armed.
namespace: robot0
time_base: wall            # a vehicle has no sim clock
services: [map_server, global_planner, keypoint_manager, local_planner, mavlink_bridge, world_sim]
timeout: 400.0             # [s] wall: arming alone takes the SITL about 48 s
ready_timeout: 120.0       # [s] wall: its first LOCAL_POSITION_NED comes once the EKF has GPS
robot:
  kinematics: unicycle     # --model rover-skid turns on the spot
map_server:
  map: ../maps/paper_fusion.yaml   # the paper scenario's known map
global_planner: {}
keypoint_manager:
  vehicle_wait: 180.0      # [s] a goal whose vehicle cannot drive this long is aborted, with why
local_planner: {}
mavlink_bridge:
  connection: tcp:127.0.0.1:5760   # the SITL's first serial port (SERIAL0)
  set_guided: true
  arm: true
  map_origin: [1.5, 1.5]   # [m] the SITL's home (its EKF origin) is the scenario's start
  map_heading: 0.0         # [rad] the local frame's east is the map's +x
world_sim:
  scenario: ../zennav/scenarios/paper_fusion.yaml
  sensors_only: true
