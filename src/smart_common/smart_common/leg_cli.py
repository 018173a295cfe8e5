"""``smart-leg``: look at a leg's workspace.

    smart-leg workspace ROBOT.yaml -o ws.png [--leg NAME] [--step 0.01] [--scale PX_PER_M]

Samples the foot workspace of one leg (default: the first) on a ``--step`` grid
for both knee configurations (:meth:`smart_common.kinematics.Leg.workspace`)
and draws it like the paper's Fig. 5: an x-y view (seen from above) and an x-z
view (seen from the side), in the leg frame (hip at the origin, leg along -y).
Forward-knee points are blue, backward-knee points orange, the blind gap a
red circle, the floor at stand height a grey line. Prints the point counts.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

import numpy as np

from smart_common.exceptions import ModelError
from smart_common.kinematics import Leg
from smart_common.robot_config import load_description

COLOURS = {'forward': (200, 110, 30), 'backward': (30, 140, 240)}  # BGR


def draw_workspace(leg: Leg, points: dict[str, np.ndarray], floor_z: float, scale: float = 1500.0) -> np.ndarray:
    """A BGR image with the x-y view (left) and the x-z view (right) of the workspace points."""
    import cv2

    allp = np.vstack([np.zeros((1, 3)), *[p for p in points.values() if len(p)]])
    lo, hi = allp.min(axis=0) - 0.02, allp.max(axis=0) + 0.02
    w = int((hi[0] - lo[0]) * scale)
    hy = int((hi[1] - lo[1]) * scale)
    hz = int((hi[2] - lo[2]) * scale)
    h = max(hy, hz) + 40
    img = np.full((h, 2 * w + 30, 3), 255, np.uint8)
    r = max(1, int(scale * 0.003))

    def xy(p):  # top view: image right = +x, image up = +y
        return int((p[0] - lo[0]) * scale), 30 + int((hi[1] - p[1]) * scale)

    def xz(p):  # side view: image right = +x, image up = +z
        return w + 30 + int((p[0] - lo[0]) * scale), 30 + int((hi[2] - p[2]) * scale)

    for config, pts in points.items():
        for p in pts:
            cv2.circle(img, xy(p), r, COLOURS[config], -1)
            cv2.circle(img, xz(p), r, COLOURS[config], -1)
    cv2.circle(img, xy((0, 0, 0)), max(2, int(leg.blind_gap * scale)), (0, 0, 255), 1)
    cv2.circle(img, xy((0, 0, 0)), 3, (0, 0, 0), -1)
    cv2.circle(img, xz((0, 0, 0)), 3, (0, 0, 0), -1)
    y_floor = xz((0, 0, floor_z))[1]
    cv2.line(img, (w + 30, y_floor), (2 * w + 30, y_floor), (128, 128, 128), 1)
    cv2.putText(img, 'x-y (top)', (5, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    cv2.putText(img, 'x-z (side)', (w + 35, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    return img


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='smart-leg', description='Leg kinematics tools.')
    sub = parser.add_subparsers(dest='command', required=True)
    ws = sub.add_parser('workspace', help='sample and draw a leg workspace')
    ws.add_argument('robot', help='robot description YAML (or a kind name)')
    ws.add_argument('-o', '--output', type=Path, required=True, help='image file (png, bmp, jpg)')
    ws.add_argument('--leg', help='leg name (default: the first leg)')
    ws.add_argument('--step', type=float, default=0.01, help='grid step in m (default 0.01)')
    ws.add_argument('--scale', type=float, default=1500.0, help='pixels per metre')
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        desc = load_description(args.robot)
        leg = (desc.leg(args.leg) if args.leg else desc.legs[0]).kinematics
        points = {c: leg.workspace(c, step=args.step) for c in ('forward', 'backward')}
        import cv2

        img = draw_workspace(leg, points, -leg.mount[2], args.scale)
        if not cv2.imwrite(str(args.output), img):
            raise ModelError(f'cannot write image {args.output}')
    except ModelError as err:
        sys.stderr.write(f'smart-leg: {err}\n')
        return 1
    for c, p in points.items():
        sys.stdout.write(f'{leg.name} {c} knee: {len(p)} points on a {args.step} m grid\n')
    sys.stdout.write(f'wrote {args.output}\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
