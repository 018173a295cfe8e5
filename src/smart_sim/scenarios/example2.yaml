# The paper's Example 2: the three-legged robot (2) must reach the right side,
# but a wall of fixed boxes with one gap crosses the arena and a movable box
# blocks the gap. The four-legged robot (1) can push the box out of the gap
# (towards +x) so that robot 2 then finds its path.
name: example2
description: A movable box blocks the only gap of a wall; robot 1 pushes it away for robot 2.
robots:
  - {id: 1, x: 0.55, y: 0.35, theta: 0.0}
  - {id: 2, x: 0.30, y: 0.75, theta: 0.0}
obstacles:
  - {id: 1, x: 1.00, y: 0.275, theta: 0.0, size_x: 0.10, size_y: 0.55, height: 0.08, movable: false}
  - {id: 2, x: 1.00, y: 1.225, theta: 0.0, size_x: 0.10, size_y: 0.55, height: 0.08, movable: false}
  - {id: 3, x: 1.00, y: 0.75, theta: 0.0, size_x: 0.12, size_y: 0.30, height: 0.06, movable: true}
goals:
  2: [1.70, 0.75]
