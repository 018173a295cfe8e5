"""Test helper: write a grid as a Nav2 map_server map (YAML + PGM), the files the planner's ``map_file`` reads.

Only tests write maps (the product reads them: ``smart_planner.map_io.load_map``),
so the writer lives here. ``test/test_planner_process.py`` imports it too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from smart_planner.grid import GridMap


def save_map(grid: GridMap, yaml_path: str | Path) -> Path:
    """Write ``grid`` as a map_server YAML + binary PGM (obstacle 0 black, free 254, unknown 205)."""
    path = Path(yaml_path)
    pgm = path.with_suffix('.pgm')
    img = np.full(grid.obstacle.shape, 254, dtype=np.uint8)
    if grid.unknown is not None:
        img[grid.unknown] = 205
    img[grid.obstacle] = 0
    img = np.flipud(img)
    pgm.write_bytes(f'P5\n{grid.width} {grid.height}\n255\n'.encode() + img.tobytes())
    doc = {
        'image': pgm.name,
        'resolution': grid.resolution,
        'origin': [grid.origin_x, grid.origin_y, 0.0],
        'negate': 0,
        'occupied_thresh': 0.65,
        'free_thresh': 0.196,  # as map_saver: 205 (unknown) reads back as unknown
        'mode': 'trinary',
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path
