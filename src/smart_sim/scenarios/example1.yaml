# The paper's Example 1: a robot must go around an obstacle that stands on its
# straight way to the goal (the vision sees it, the planner plans around it).
name: example1
description: Robot 1 must walk around a fixed box between it and its goal.
robots:
  - {id: 1, x: 0.35, y: 0.75, theta: 0.0}
  - {id: 2, x: 0.35, y: 0.25, theta: 0.0}
obstacles:
  - {id: 1, x: 1.00, y: 0.75, theta: 0.0, size_x: 0.20, size_y: 0.40, height: 0.08, movable: false}
goals:
  1: [1.65, 0.75]
  2: [1.65, 0.25]
