# An empty arena: the robots of the robots YAML start along the lower edge.
name: empty
description: No obstacles.
robots:
  - {id: 1, x: 0.40, y: 0.40, theta: 0.0}
  - {id: 2, x: 0.40, y: 1.10, theta: 0.0}
obstacles: []
