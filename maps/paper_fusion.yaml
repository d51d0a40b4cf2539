# The known map of the paper's scenario (zennav/scenarios/paper_fusion.yaml), the map the demo's
# map_server serves: sim.scenario.save_known_map(load_scenario(that file), this file).
# 20 m x 20 m of 1 m cells; tests/test_shipped_map.py checks it is the scenario's.
image: paper_fusion.pgm
mode: trinary
resolution: 1.0
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
