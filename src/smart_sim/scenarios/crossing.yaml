# Two robots whose straight paths cross in the middle of the arena: robot 1
# from lower left to upper right, robot 2 from upper left to lower right.
name: crossing
description: Straight paths cross at the arena centre.
robots:
  - {id: 1, x: 0.35, y: 0.35, theta: 0.5517}  # facing its goal
  - {id: 2, x: 0.35, y: 1.15, theta: -0.5517}
obstacles: []
goals:
  1: [1.65, 1.15]
  2: [1.65, 0.35]
