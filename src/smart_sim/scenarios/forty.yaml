# Forty robots (see robots40.yaml) on the 4.0 m x 2.2 m arena config/arena_large.yaml, no boxes, for the
# cost-growth benchmark: five lanes along x, 0.425 m apart, eight robots per lane 0.49 m apart, all facing +x.
# Each robot shuttles between its start and its goal 6 cm ahead (bench/graph_cpu.py --goals lanes): every
# centre stays >= 0.42 m (the supervisor's collision distance, safety 0.30 + margin 0.12) from the others
# and every goal >= 0.35 m from the others (the planner refuses a goal closer than ~0.33 m to a robot).
#   scripts/run.sh --scenario forty --robots src/smart_sim/scenarios/robots40.yaml --arena config/arena_large.yaml
name: forty
description: Forty robots in five lanes of eight (0.425 m x 0.49 m apart), each shuttling 6 cm along its lane.
robots:
  - {id: 1, x: 0.25, y: 0.250, theta: 0.0}
  - {id: 2, x: 0.74, y: 0.250, theta: 0.0}
  - {id: 3, x: 1.23, y: 0.250, theta: 0.0}
  - {id: 4, x: 1.72, y: 0.250, theta: 0.0}
  - {id: 5, x: 2.21, y: 0.250, theta: 0.0}
  - {id: 6, x: 2.70, y: 0.250, theta: 0.0}
  - {id: 7, x: 3.19, y: 0.250, theta: 0.0}
  - {id: 8, x: 3.68, y: 0.250, theta: 0.0}
  - {id: 9, x: 0.25, y: 0.675, theta: 0.0}
  - {id: 10, x: 0.74, y: 0.675, theta: 0.0}
  - {id: 11, x: 1.23, y: 0.675, theta: 0.0}
  - {id: 12, x: 1.72, y: 0.675, theta: 0.0}
  - {id: 13, x: 2.21, y: 0.675, theta: 0.0}
  - {id: 14, x: 2.70, y: 0.675, theta: 0.0}
  - {id: 15, x: 3.19, y: 0.675, theta: 0.0}
  - {id: 16, x: 3.68, y: 0.675, theta: 0.0}
  - {id: 17, x: 0.25, y: 1.100, theta: 0.0}
  - {id: 18, x: 0.74, y: 1.100, theta: 0.0}
  - {id: 19, x: 1.23, y: 1.100, theta: 0.0}
  - {id: 20, x: 1.72, y: 1.100, theta: 0.0}
  - {id: 21, x: 2.21, y: 1.100, theta: 0.0}
  - {id: 22, x: 2.70, y: 1.100, theta: 0.0}
  - {id: 23, x: 3.19, y: 1.100, theta: 0.0}
  - {id: 24, x: 3.68, y: 1.100, theta: 0.0}
  - {id: 25, x: 0.25, y: 1.525, theta: 0.0}
  - {id: 26, x: 0.74, y: 1.525, theta: 0.0}
  - {id: 27, x: 1.23, y: 1.525, theta: 0.0}
  - {id: 28, x: 1.72, y: 1.525, theta: 0.0}
  - {id: 29, x: 2.21, y: 1.525, theta: 0.0}
  - {id: 30, x: 2.70, y: 1.525, theta: 0.0}
  - {id: 31, x: 3.19, y: 1.525, theta: 0.0}
  - {id: 32, x: 3.68, y: 1.525, theta: 0.0}
  - {id: 33, x: 0.25, y: 1.950, theta: 0.0}
  - {id: 34, x: 0.74, y: 1.950, theta: 0.0}
  - {id: 35, x: 1.23, y: 1.950, theta: 0.0}
  - {id: 36, x: 1.72, y: 1.950, theta: 0.0}
  - {id: 37, x: 2.21, y: 1.950, theta: 0.0}
  - {id: 38, x: 2.70, y: 1.950, theta: 0.0}
  - {id: 39, x: 3.19, y: 1.950, theta: 0.0}
  - {id: 40, x: 3.68, y: 1.950, theta: 0.0}
goals:                   # the other end of each robot's lane segment
  1: [0.31, 0.250]
  2: [0.80, 0.250]
  3: [1.29, 0.250]
  4: [1.78, 0.250]
  5: [2.27, 0.250]
  6: [2.76, 0.250]
  7: [3.25, 0.250]
  8: [3.74, 0.250]
  9: [0.31, 0.675]
  10: [0.80, 0.675]
  11: [1.29, 0.675]
  12: [1.78, 0.675]
  13: [2.27, 0.675]
  14: [2.76, 0.675]
  15: [3.25, 0.675]
  16: [3.74, 0.675]
  17: [0.31, 1.100]
  18: [0.80, 1.100]
  19: [1.29, 1.100]
  20: [1.78, 1.100]
  21: [2.27, 1.100]
  22: [2.76, 1.100]
  23: [3.25, 1.100]
  24: [3.74, 1.100]
  25: [0.31, 1.525]
  26: [0.80, 1.525]
  27: [1.29, 1.525]
  28: [1.78, 1.525]
  29: [2.27, 1.525]
  30: [2.76, 1.525]
  31: [3.25, 1.525]
  32: [3.74, 1.525]
  33: [0.31, 1.950]
  34: [0.80, 1.950]
  35: [1.29, 1.950]
  36: [1.78, 1.950]
  37: [2.27, 1.950]
  38: [2.76, 1.950]
  39: [3.25, 1.950]
  40: [3.74, 1.950]
