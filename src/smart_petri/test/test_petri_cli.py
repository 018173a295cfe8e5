"""``smart-petri``: check (text and JSON, exit codes 0/1/2), draw, simulate."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

from smart_petri import Marking, load_pnml
from smart_petri.cli import main

DATA = Path(__file__).parent / 'data' / 'petri'
PKG = Path(__file__).resolve().parents[1]


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), out, err)
    return code, out.getvalue(), err.getvalue()


def test_check_sound_net_exits_0_and_prints_every_field():
    code, out, _ = run('check', str(DATA / 'woped_xor_and.pnml'))
    assert code == 0
    for field in ('places: 7', 'transitions: 6', 'arcs: 14', 'is_wf_net: yes', 'sound: yes', 'bounded: yes (bound 1)',
                  'safe: yes', 'live: yes', 'reachable_markings: 7', 'deadlocks: none', 'dead_transitions: none'):
        assert field in out, field
    assert 'counterexample' not in out


def test_check_json_fields():
    code, out, _ = run('check', str(DATA / 'unsound_deadlock.pnml'), '--json')
    assert code == 1
    doc = json.loads(out)
    assert doc['places'] == 7 and doc['transitions'] == 6 and doc['arcs'] == 15
    assert doc['is_wf_net'] is True and doc['sound'] is False
    assert doc['bounded'] is True and doc['bound'] == 1 and doc['safe'] is True and doc['live'] is False
    assert doc['reachable_markings'] == 8 and doc['cap_reached'] is False
    [dl] = doc['deadlocks']
    assert dl['marking'] == {'d': 1, 'e': 1} and dl['marking_text'] == '[d, e]'
    net = load_pnml(DATA / 'unsound_deadlock.pnml')
    assert len(dl['sequence']) == 4 and net.fire_sequence(Marking(i=1), dl['sequence']) == Marking(d=1, e=1)
    assert doc['dead_transitions'] == []
    assert 'deadlock' in doc['counterexample']
    assert doc['violations'][0]['property'] == 'option_to_complete'


@pytest.mark.parametrize(('name', 'code', 'needle'), [
    ('unsound_deadlock', 1, 'option to complete fails'),
    ('unsound_improper', 1, 'proper completion fails'),
    ('unsound_dead_transition', 1, 'transition t3 is dead'),
    ('producer_unbounded', 1, 'bounded: no (unbounded places: buffer)'),
    ('camera_processing', 0, 'live: yes'),
    ('iso_pages_weighted', 0, 'bounded: yes (bound 3)'),
    ('pm4py_tau', 0, 'sound: yes'),
])
def test_check_exit_codes(name, code, needle):
    got, out, _ = run('check', str(DATA / f'{name}.pnml'))
    assert got == code
    assert needle in out


def test_check_state_cap(tmp_path):
    code, out, _ = run('check', str(DATA / 'woped_xor_and.pnml'), '--max-states', '3', '--explore')
    assert code == 1
    assert 'state cap of 3 reached' in out and 'sound: not decided' in out and 'FAIL (not decided)' in out


def test_bad_input_exits_2(tmp_path):
    bad = tmp_path / 'bad.pnml'
    bad.write_text('<pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml"><net id="n" '
                   'type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="g"><place id="p"/>'
                   '<arc id="a1" source="p" target="missing"/></page></net></pnml>')
    code, out, err = run('check', str(bad))
    assert code == 2 and out == ''
    assert "<arc id='a1'>" in err and 'missing' in err and str(bad) in err
    assert run('check', str(tmp_path / 'nope.pnml'))[0] == 2
    assert run('check')[0] == 2
    assert run('frobnicate', 'x')[0] == 2
    assert run('check', str(DATA / 'pm4py_tau.pnml'), '--max-states', '0')[0] == 2
    assert run('--help')[0] == 0


def test_draw_dot(tmp_path):
    out_file = tmp_path / 'net.dot'
    code, out, _ = run('draw', str(DATA / 'woped_xor_and.pnml'), '-o', str(out_file))
    assert code == 0 and 'wrote' in out
    text = out_file.read_text()
    assert text.startswith('digraph') and '"p1" [shape=circle' in text and '●' in text
    assert '"t1" [shape=box, style=filled' in text  # enabled in the initial marking


def test_draw_with_marking(tmp_path):
    out_file = tmp_path / 'm.dot'
    code, _, _ = run('draw', str(DATA / 'iso_pages_weighted.pnml'), '-o', str(out_file), '--marking', 'parts=7')
    assert code == 0
    assert '"parts" [shape=circle, fixedsize=true, width=0.5, label="7", xlabel="parts ready"]' in out_file.read_text()
    assert run('draw', str(DATA / 'iso_pages_weighted.pnml'), '-o', str(out_file), '--marking', 'zz=1')[0] == 2


def test_draw_svg_without_dot_says_so(tmp_path, monkeypatch):
    monkeypatch.setenv('PATH', str(tmp_path))  # no dot here
    code, _, err = run('draw', str(DATA / 'woped_xor_and.pnml'), '-o', str(tmp_path / 'net.svg'))
    assert code == 1
    assert 'Graphviz "dot" is not installed' in err
    assert not (tmp_path / 'net.svg').exists()


@pytest.mark.skipif(shutil.which('dot') is None, reason='Graphviz dot is not installed on this machine')
@pytest.mark.parametrize('suffix', ['svg', 'png'])
def test_draw_image_with_dot(tmp_path, suffix):
    target = tmp_path / f'net.{suffix}'
    code, _, err = run('draw', str(DATA / 'woped_xor_and.pnml'), '-o', str(target))
    assert code == 0, err
    data = target.read_bytes()
    assert (b'<svg' in data[:400]) if suffix == 'svg' else data.startswith(b'\x89PNG')


def test_simulate_is_reproducible_and_replays():
    net_file = str(DATA / 'woped_xor_and.pnml')
    code, out, _ = run('simulate', net_file, '--steps', '3', '--seed', '4')
    assert code == 0
    assert out == run('simulate', net_file, '--steps', '3', '--seed', '4')[1]
    lines = out.splitlines()
    assert lines[0] == '0: [p1]' and len(lines) == 4
    assert lines[1] == '1: fire check (t1) -> [p2]'


def test_simulate_stops_at_a_dead_marking():
    net = load_pnml(DATA / 'unsound_deadlock.pnml')
    code, out, _ = run('simulate', str(DATA / 'unsound_deadlock.pnml'), '--steps', '50', '--seed', '1', '--json')
    assert code == 0
    doc = json.loads(out)
    assert doc['dead'] is True and len(doc['steps']) <= 6
    m = Marking(doc['steps'][0]['marking'])
    for step in doc['steps'][1:]:
        m = net.fire(m, step['fired'])
        assert m == Marking(step['marking'])
    assert doc['final'] in ({'o': 1}, {'d': 1, 'e': 1})


def test_real_process_exit_codes(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(PKG) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    cmd = [sys.executable, '-m', 'smart_petri.cli', 'check']
    bad = tmp_path / 'bad.pnml'
    bad.write_text('<pnml><net id="x" type="http://www.pnml.org/version-2009/grammar/symmetricnet"/></pnml>')
    for path, code in ((DATA / 'pm4py_tau.pnml', 0), (DATA / 'unsound_improper.pnml', 1), (bad, 2)):
        done = subprocess.run([*cmd, str(path), '--json'], capture_output=True, text=True, env=env, timeout=120,
                              check=False)
        assert done.returncode == code, done.stderr
        if code < 2:
            assert json.loads(done.stdout)['sound'] is (code == 0)
        else:
            assert 'not a P/T net type' in done.stderr


def test_dot_text_and_render_errors(tmp_path):
    from smart_petri import OMEGA, PetriError, render, to_dot

    net = load_pnml(DATA / 'producer_unbounded.pnml')
    text = to_dot(net, {'idle': 1, 'buffer': OMEGA})
    assert '"buffer" [shape=circle, fixedsize=true, width=0.5, label="ω"' in text
    assert 'label="2"' in text  # the weight of buffer -> consume
    with pytest.raises(PetriError, match='unknown picture format'):
        render(net, tmp_path / 'x.bmp')
    assert render(net, tmp_path / 'x.gv').read_text() == to_dot(net)
