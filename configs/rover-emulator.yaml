# The whole stack driving a MAVLink vehicle instead of the sim's robot: the rover emulator
# (sim/rover_emulator.py, an ArduPilot-Rover-like vehicle over MAVLink on TCP 5770, car-like
# by default) started by `zennav up` as this config's `vehicle`, mavlink_bridge talking to
# it, and world_sim in sensors_only mode supplying the paper scenario's world around the
# vehicle's pose (the scan, the unknown and the moving obstacles, the verdict).
#
#   zennav up --config configs/rover-emulator.yaml --headless --until-goal
#
# The kinematics is stated once, in robot: the emulator's --kinematics is that value (the YAML
# alias *kinematics), so the planners plan for the vehicle that drives. Skid steer instead:
# robot.kinematics: unicycle, with the SITL skid's --response 0.25,0.5,0.1,0.35. The emulator
# answers as ArduPilot's Rover SITL car does (its measured turning radius, dead times and time
# constants), and the planners are set for that car as configs/sitl.yaml is.
namespace: robot0
time_base: wall            # a vehicle has no sim clock
services: [map_server, global_planner, keypoint_manager, local_planner, mavlink_bridge, world_sim]
timeout: 300.0             # [s] wall, --until-goal gives up after this
robot:                     # the SITL car's, as configs/sitl.yaml
  kinematics: &kinematics car  # ArduPilot's default rover steers like a car; unicycle: skid
  min_turn_radius: 1.0     # [m] the emulator's (the SITL's) 0.92 m, with a margin
  max_accel: 0.8           # [m/s^2]
  max_yaw_accel: 2.0       # [rad/s^2]
vehicle:
  module: sim.rover_emulator
  args: [--tcp, "127.0.0.1:5770", --kinematics, *kinematics, --min-turn-radius, "0.92",
         --response, "0.35,0.6,0.15,0.3",  # [s] the SITL car's dead times and time constants
         --arm-delay, "2",              # [s] arming (and the EKF origin) after this
         "--home=-35.363261,149.165230,584,45"]  # heading 45 deg: the start_yaw
map_server:
  map: ../maps/paper_fusion.yaml   # the paper scenario's known map
global_planner: {}
keypoint_manager:
  skip_ahead: 3.0          # [m] as configs/sitl.yaml: the car's carrot cuts small bends
local_planner:             # as configs/sitl.yaml: the car's lag, and a carrot to steer for
  latency: 0.4             # [s]
  lookahead: 2.0           # [m]
  dwa: {speed_tau: 0.6, yaw_tau: 0.3}  # [s]
mavlink_bridge:
  connection: tcp:127.0.0.1:5770
  set_guided: true
  arm: true
  map_origin: [1.5, 1.5]   # [m] the vehicle's EKF origin (home) is the scenario's start
  map_heading: 0.0         # [rad] the local frame's east is the map's +x
world_sim:
  scenario: ../zennav/scenarios/paper_fusion.yaml
  sensors_only: true       # the pose comes from the bridge; the world around it from here
