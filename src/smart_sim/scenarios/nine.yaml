# Nine robots (see robots9.yaml) and six obstacles, for benchmarks.
name: nine
description: Nine robots in three rows, six boxes (two movable).
robots:
  - {id: 1, x: 0.25, y: 0.25, theta: 0.0}
  - {id: 2, x: 0.25, y: 0.75, theta: 0.0}
  - {id: 3, x: 0.25, y: 1.25, theta: 0.0}
  - {id: 4, x: 1.00, y: 0.25, theta: 1.5708}
  - {id: 5, x: 1.00, y: 0.75, theta: 3.1416}
  - {id: 6, x: 1.00, y: 1.25, theta: -1.5708}
  - {id: 7, x: 1.75, y: 0.25, theta: 3.1416}
  - {id: 8, x: 1.75, y: 0.75, theta: 3.1416}
  - {id: 9, x: 1.75, y: 1.25, theta: 3.1416}
obstacles:
  - {id: 1, x: 0.62, y: 0.50, theta: 0.0, size_x: 0.12, size_y: 0.20, height: 0.08, movable: false}
  - {id: 2, x: 0.62, y: 1.00, theta: 0.3, size_x: 0.15, size_y: 0.10, height: 0.06, movable: true}
  - {id: 3, x: 1.38, y: 0.50, theta: 0.0, size_x: 0.10, size_y: 0.25, height: 0.08, movable: false}
  - {id: 4, x: 1.38, y: 1.00, theta: -0.2, size_x: 0.20, size_y: 0.10, height: 0.05, movable: true}
  - {id: 5, x: 1.00, y: 0.50, theta: 0.0, size_x: 0.25, size_y: 0.06, height: 0.07, movable: false}
  - {id: 6, x: 1.00, y: 1.00, theta: 0.0, size_x: 0.25, size_y: 0.06, height: 0.07, movable: false}
