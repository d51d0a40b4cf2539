"""mavlink_bridge: drives an ArduPilot Rover over MAVLink from the stack's velocity commands,
and puts the vehicle's pose, odometry and status on the bus."""
