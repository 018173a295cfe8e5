"""Every task net the supervisor ships (src/smart_control/nets/*.pnml) passes ``smart-petri check``.

Our own sound fixture nets are checked the same way, so this test means
something even while the nets folder is empty.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

from smart_petri import check_soundness, dump_pnml, load_pnml
from smart_petri.cli import main

PKG = Path(__file__).resolve().parents[1]
# the supervisor's nets (read as files: smart_petri does not depend on smart_control)
SHIPPED = sorted((PKG.parent / 'smart_control' / 'nets').glob('*.pnml'))
FIXTURES = [PKG / 'test' / 'data' / 'petri' / f'{name}.pnml' for name in ('woped_xor_and', 'pm4py_tau',
                                                                            'iso_pages_weighted')]


@pytest.mark.parametrize('path', SHIPPED + FIXTURES, ids=lambda p: f'{p.parent.name}/{p.name}')
def test_net_passes_smart_petri_check(path):
    out, err = io.StringIO(), io.StringIO()
    code = main(['check', str(path), '--json'], out, err)
    assert code == 0, f'{path.name}: exit {code}\n{err.getvalue()}{out.getvalue()}'
    doc = json.loads(out.getvalue())
    assert doc['is_wf_net'] and doc['sound'] and doc['bounded'] and not doc['cap_reached']
    net = load_pnml(path)
    assert check_soundness(net).sound
    # the engine's own export of the net is just as sound
    assert check_soundness(load_pnml(dump_pnml(net))).sound


def test_fixtures_exist():
    assert all(p.exists() for p in FIXTURES)
    assert len(SHIPPED) >= 5, 'the shipped nets were not found'  # they moved once and the glob found nothing
