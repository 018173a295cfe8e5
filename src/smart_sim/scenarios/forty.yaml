# Forty robots (see robots40.yaml) on the 4.2 m x 2.3 m arena config/arena_large.yaml, no boxes, for the
# cost-growth benchmark: five lanes along x, 0.45 m apart, eight robots per lane 0.52 m apart, all facing +x.
# Each robot shuttles between its start and its goal 6 cm ahead (bench/graph_cpu.py --goals lanes): every
# centre stays >= 0.45 m from the others wherever each robot is on its segment, a few cm of drift clear of the
# supervisor's collision distance (safety 0.30 + margin 0.12 m), and every goal is far from the planner's
# ~0.33 m "too close to robot" limit.
#   scripts/run.sh --scenario forty --robots src/smart_sim/scenarios/robots40.yaml --arena config/arena_large.yaml
name: forty
description: Forty robots in five lanes of eight (0.45 m x 0.52 m apart), each shuttling 6 cm along its lane.
robots:
  - {id: 1, x: 0.25, y: 0.25, theta: 0.0}
  - {id: 2, x: 0.77, y: 0.25, theta: 0.0}
  - {id: 3, x: 1.29, y: 0.25, theta: 0.0}
  - {id: 4, x: 1.81, y: 0.25, theta: 0.0}
  - {id: 5, x: 2.33, y: 0.25, theta: 0.0}
  - {id: 6, x: 2.85, y: 0.25, theta: 0.0}
  - {id: 7, x: 3.37, y: 0.25, theta: 0.0}
  - {id: 8, x: 3.89, y: 0.25, theta: 0.0}
  - {id: 9, x: 0.25, y: 0.70, theta: 0.0}
  - {id: 10, x: 0.77, y: 0.70, theta: 0.0}
  - {id: 11, x: 1.29, y: 0.70, theta: 0.0}
  - {id: 12, x: 1.81, y: 0.70, theta: 0.0}
  - {id: 13, x: 2.33, y: 0.70, theta: 0.0}
  - {id: 14, x: 2.85, y: 0.70, theta: 0.0}
  - {id: 15, x: 3.37, y: 0.70, theta: 0.0}
  - {id: 16, x: 3.89, y: 0.70, theta: 0.0}
  - {id: 17, x: 0.25, y: 1.15, theta: 0.0}
  - {id: 18, x: 0.77, y: 1.15, theta: 0.0}
  - {id: 19, x: 1.29, y: 1.15, theta: 0.0}
  - {id: 20, x: 1.81, y: 1.15, theta: 0.0}
  - {id: 21, x: 2.33, y: 1.15, theta: 0.0}
  - {id: 22, x: 2.85, y: 1.15, theta: 0.0}
  - {id: 23, x: 3.37, y: 1.15, theta: 0.0}
  - {id: 24, x: 3.89, y: 1.15, theta: 0.0}
  - {id: 25, x: 0.25, y: 1.60, theta: 0.0}
  - {id: 26, x: 0.77, y: 1.60, theta: 0.0}
  - {id: 27, x: 1.29, y: 1.60, theta: 0.0}
  - {id: 28, x: 1.81, y: 1.60, theta: 0.0}
  - {id: 29, x: 2.33, y: 1.60, theta: 0.0}
  - {id: 30, x: 2.85, y: 1.60, theta: 0.0}
  - {id: 31, x: 3.37, y: 1.60, theta: 0.0}
  - {id: 32, x: 3.89, y: 1.60, theta: 0.0}
  - {id: 33, x: 0.25, y: 2.05, theta: 0.0}
  - {id: 34, x: 0.77, y: 2.05, theta: 0.0}
  - {id: 35, x: 1.29, y: 2.05, theta: 0.0}
  - {id: 36, x: 1.81, y: 2.05, theta: 0.0}
  - {id: 37, x: 2.33, y: 2.05, theta: 0.0}
  - {id: 38, x: 2.85, y: 2.05, theta: 0.0}
  - {id: 39, x: 3.37, y: 2.05, theta: 0.0}
  - {id: 40, x: 3.89, y: 2.05, theta: 0.0}
goals:                   # the other end of each robot's lane segment
  1: [0.31, 0.25]
  2: [0.83, 0.25]
  3: [1.35, 0.25]
  4: [1.87, 0.25]
  5: [2.39, 0.25]
  6: [2.91, 0.25]
  7: [3.43, 0.25]
  8: [3.95, 0.25]
  9: [0.31, 0.70]
  10: [0.83, 0.70]
  11: [1.35, 0.70]
  12: [1.87, 0.70]
  13: [2.39, 0.70]
  14: [2.91, 0.70]
  15: [3.43, 0.70]
  16: [3.95, 0.70]
  17: [0.31, 1.15]
  18: [0.83, 1.15]
  19: [1.35, 1.15]
  20: [1.87, 1.15]
  21: [2.39, 1.15]
  22: [2.91, 1.15]
  23: [3.43, 1.15]
  24: [3.95, 1.15]
  25: [0.31, 1.60]
  26: [0.83, 1.60]
  27: [1.35, 1.60]
  28: [1.87, 1.60]
  29: [2.39, 1.60]
  30: [2.91, 1.60]
  31: [3.43, 1.60]
  32: [3.95, 1.60]
  33: [0.31, 2.05]
  34: [0.83, 2.05]
  35: [1.35, 2.05]
  36: [1.87, 2.05]
  37: [2.39, 2.05]
  38: [2.91, 2.05]
  39: [3.43, 2.05]
  40: [3.95, 2.05]
