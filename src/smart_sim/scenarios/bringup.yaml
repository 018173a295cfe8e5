# The bring-up issue's lab (issue 26, "done when"): a wide lens the product has no intrinsics for,
# a camera tilted 3 degrees (pitch) and 2 degrees (roll) and 5 cm above the arena file's position;
# all four corner markers stay in view. Nine robots (with robots9.yaml), no boxes. Add --noise 2
# for the sensor noise of the issue's figures.
name: bringup
description: Nine robots, no boxes; the true camera is k1 -0.25, k2 0.05, tilt 3/2 degrees, 5 cm high.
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
obstacles: []
camera:
  distortion: [-0.25, 0.05]
  tilt: [3.0, 2.0]
  offset: [0.0, 0.0, 0.05]
