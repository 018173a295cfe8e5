# A 3 m x 2 m arena for the 40-robot scenario (src/smart_sim/scenarios/forty.yaml);
# same fields as config/arena.yaml. The simulated camera (1280x720) sees it at
# about 330 px/m, so a 9 cm robot marker is ~30 px wide (on the 2 m x 1.5 m arena: ~420 px/m).
arena:
  length: 3.0        # m, along x
  width: 2.0         # m, along y
  cell: 0.01         # m, occupancy-grid cell
corner_markers:
  dictionary: DICT_4X4_50
  size: 0.10         # m, side of the black square of each corner marker
  positions:
    46: [0.0, 0.0]
    47: [3.0, 0.0]
    48: [3.0, 2.0]
    49: [0.0, 2.0]
camera:
  position: [1.5, 1.0, 2.0]
