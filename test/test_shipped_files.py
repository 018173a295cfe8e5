"""Every shipped YAML file loads through the loader that reads it in use, with its checks (unknown and duplicate keys).

``config/*.yaml`` (arena, robots, lab, node parameters), ``src/*/scenarios/*.yaml``
(scenarios and their robots files) and the robot descriptions; a new YAML file in
those folders that no loader here claims fails the test, so it cannot go unchecked.
"""

from __future__ import annotations

from pathlib import Path

from params_docs import NODES  # scripts/: the nodes and their shipped parameters files
import pytest
from smart_run import check_robots_file, load_lab

from smart_common.arena import load_arena
from smart_common.robot_config import load_description, load_robots
from smart_ros.params_file import check_params_file
from smart_sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
#: Scenarios drawn for another arena than config/arena.yaml.
SCENARIO_ARENA = {'forty': 'arena_large.yaml'}


def load_shipped(path: Path) -> str:
    """Load ``path`` with its loader (raising what that loader raises); the loader's name."""
    name = path.name
    if path.parent == CONFIG and name.startswith('arena'):
        load_arena(path)
        return 'load_arena'
    if name.startswith('robots'):
        assert load_robots(path).robots
        return 'load_robots'
    if path.parent == CONFIG and name in {Path(e.yaml).name for e in NODES}:
        check_params_file(str(path))
        return 'check_params_file'
    if path == CONFIG / 'my_lab.yaml':
        lab = load_lab(str(path))
        check_robots_file(Path(lab['robots_file']))
        return 'load_lab'
    if path.parent.name == 'scenarios':
        load_scenario(str(path), load_arena(CONFIG / SCENARIO_ARENA.get(path.stem, 'arena.yaml')))
        return 'load_scenario'
    if path.parent.name == 'kinds':
        assert load_description(path).legs
        return 'load_description'
    raise AssertionError(f'{path.relative_to(ROOT)}: no loader of ours claims this shipped YAML file')


def test_every_shipped_yaml_file_loads_with_its_checks():
    files = sorted([*CONFIG.glob('*.yaml'), *ROOT.glob('src/*/scenarios/*.yaml'), *ROOT.glob('src/*/kinds/*.yaml')])
    loaded = {str(p.relative_to(ROOT)): load_shipped(p) for p in files}
    # the test sees the files it is about (a wrong glob would pass on nothing)
    assert loaded['config/arena.yaml'] == 'load_arena' and loaded['config/arena_large.yaml'] == 'load_arena'
    assert loaded['config/robots.yaml'] == loaded['config/robots_lab.yaml'] == 'load_robots'
    assert loaded['config/my_lab.yaml'] == 'load_lab'
    assert loaded['src/smart_sim/scenarios/example2.yaml'] == 'load_scenario'
    assert loaded['src/smart_sim/scenarios/robots40.yaml'] == 'load_robots'
    assert sum(v == 'check_params_file' for v in loaded.values()) == len(NODES)
    assert sum(v == 'load_scenario' for v in loaded.values()) >= 6


def test_an_unclaimed_yaml_file_fails():
    with pytest.raises(AssertionError, match=r'config/stray\.yaml: no loader of ours claims'):
        load_shipped(CONFIG / 'stray.yaml')
