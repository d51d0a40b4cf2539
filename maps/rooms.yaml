# A rooms map of the project's own generator, shipped for the README's examples:
# common.maps.indoor.generate_indoor_map("rooms", seed=7, resolution=0.25), saved with
# common.maps.rosmap.save_ros_map. 48.5 m x 52.75 m; start (29, 204), goal (182, 27) [cells].
image: rooms.pgm
mode: trinary
resolution: 0.25
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
