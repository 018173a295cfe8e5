# Forty robots (see robots40.yaml) on the 3 m x 2 m arena (config/arena_large.yaml), no boxes (the
# robots fill it), for the cost-growth benchmark: scripts/run.sh --scenario forty --robots src/smart_sim/scenarios/robots40.yaml
# --arena config/arena_large.yaml
name: forty
description: Forty robots in five rows of eight, 0.36 m apart.
robots:
  - {id: 1, x: 0.24, y: 0.28, theta: 0.0}
  - {id: 2, x: 0.60, y: 0.28, theta: 1.5708}
  - {id: 3, x: 0.96, y: 0.28, theta: 3.1416}
  - {id: 4, x: 1.32, y: 0.28, theta: -1.5708}
  - {id: 5, x: 1.68, y: 0.28, theta: 0.0}
  - {id: 6, x: 2.04, y: 0.28, theta: 1.5708}
  - {id: 7, x: 2.40, y: 0.28, theta: 3.1416}
  - {id: 8, x: 2.76, y: 0.28, theta: -1.5708}
  - {id: 9, x: 0.24, y: 0.64, theta: 1.5708}
  - {id: 10, x: 0.60, y: 0.64, theta: 3.1416}
  - {id: 11, x: 0.96, y: 0.64, theta: -1.5708}
  - {id: 12, x: 1.32, y: 0.64, theta: 0.0}
  - {id: 13, x: 1.68, y: 0.64, theta: 1.5708}
  - {id: 14, x: 2.04, y: 0.64, theta: 3.1416}
  - {id: 15, x: 2.40, y: 0.64, theta: -1.5708}
  - {id: 16, x: 2.76, y: 0.64, theta: 0.0}
  - {id: 17, x: 0.24, y: 1.00, theta: 3.1416}
  - {id: 18, x: 0.60, y: 1.00, theta: -1.5708}
  - {id: 19, x: 0.96, y: 1.00, theta: 0.0}
  - {id: 20, x: 1.32, y: 1.00, theta: 1.5708}
  - {id: 21, x: 1.68, y: 1.00, theta: 3.1416}
  - {id: 22, x: 2.04, y: 1.00, theta: -1.5708}
  - {id: 23, x: 2.40, y: 1.00, theta: 0.0}
  - {id: 24, x: 2.76, y: 1.00, theta: 1.5708}
  - {id: 25, x: 0.24, y: 1.36, theta: -1.5708}
  - {id: 26, x: 0.60, y: 1.36, theta: 0.0}
  - {id: 27, x: 0.96, y: 1.36, theta: 1.5708}
  - {id: 28, x: 1.32, y: 1.36, theta: 3.1416}
  - {id: 29, x: 1.68, y: 1.36, theta: -1.5708}
  - {id: 30, x: 2.04, y: 1.36, theta: 0.0}
  - {id: 31, x: 2.40, y: 1.36, theta: 1.5708}
  - {id: 32, x: 2.76, y: 1.36, theta: 3.1416}
  - {id: 33, x: 0.24, y: 1.72, theta: 0.0}
  - {id: 34, x: 0.60, y: 1.72, theta: 1.5708}
  - {id: 35, x: 0.96, y: 1.72, theta: 3.1416}
  - {id: 36, x: 1.32, y: 1.72, theta: -1.5708}
  - {id: 37, x: 1.68, y: 1.72, theta: 0.0}
  - {id: 38, x: 2.04, y: 1.72, theta: 1.5708}
  - {id: 39, x: 2.40, y: 1.72, theta: 3.1416}
  - {id: 40, x: 2.76, y: 1.72, theta: -1.5708}
obstacles: []
