# A 4.2 m x 2.3 m arena for the 40-robot scenario (src/smart_sim/scenarios/forty.yaml); same fields as
# config/arena.yaml. The simulated camera (1280x720, 2 m up) fits the 2.5 m band y in [-0.1, 2.4] into
# the 720 rows: 288 px/m, so an 8 cm robot marker is ~23 px wide (on the 2 m x 1.5 m arena: ~420 px/m);
# 4.2 m is about the longest side that still fits the 1280 columns at that scale (4.44 m of floor).
arena:
  length: 4.2        # m, along x
  width: 2.3         # m, along y
  cell: 0.01         # m, occupancy-grid cell
corner_markers:
  dictionary: DICT_4X4_50
  size: 0.10         # m, side of the black square of each corner marker
  positions:
    46: [0.0, 0.0]
    47: [4.2, 0.0]
    48: [4.2, 2.3]
    49: [0.0, 2.3]
camera:
  position: [2.1, 1.15, 2.0]
