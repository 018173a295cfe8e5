"""The shipped task nets: sound WF-nets whose every transition is one its task promises; bad ones are refused."""

from __future__ import annotations

from pathlib import Path
import shutil

import pytest

from smart_control.supervisor.builtin_nets import BUILTINS, default_nets_dir, load_builtin_nets
from smart_control.supervisor.cases import Binding, Case
from smart_control.supervisor.exceptions import NetLoadError
from smart_control.supervisor.model import CaseState
from smart_petri import Marking, load_pnml

NETS = default_nets_dir()


@pytest.fixture(scope='module')
def builtin():
    return load_builtin_nets(NETS)


@pytest.mark.parametrize('name', sorted(BUILTINS))
def test_every_shipped_net_is_sound_and_bound(builtin, name):
    net = builtin[name]
    assert (net.source, net.sink) == ('i', 'o')
    # Every name the task promises occurs in the net (no dead name), and vice versa.
    assert {net.name_of(t) for t in net.net.transitions} == BUILTINS[name].handler_names()
    assert net.roles == BUILTINS[name].roles


def test_example1_has_the_papers_elements():
    net = load_pnml(NETS / 'example1.pnml')
    assert {f'P{k}' for k in range(1, 10)} <= set(net.places)
    assert {f'T{k}' for k in range(1, 9)} <= {t.name for t in net.transitions.values()}
    # T1 synchronises camera and processing: it needs the image (P1) and a ready processor (P5).
    assert set(net.preset('T1')) == {'P1', 'P5'}


def _copy_nets(tmp_path: Path) -> Path:
    folder = tmp_path / 'nets'
    shutil.copytree(NETS, folder, ignore=shutil.ignore_patterns('examples'))
    return folder


def test_a_renamed_transition_is_refused_naming_it(tmp_path):
    folder = _copy_nets(tmp_path)
    path = folder / 'free_ride.pnml'
    path.write_text(path.read_text().replace('<text>send_move</text>', '<text>teleport</text>'))
    with pytest.raises(NetLoadError, match='teleport unknown, send_move missing'):
        load_builtin_nets(folder)


def test_a_broken_builtin_net_is_refused_with_the_verdict(tmp_path):
    folder = _copy_nets(tmp_path)
    path = folder / 'free_ride.pnml'
    # done's arc into the sink removed: its token would vanish (no longer a WF-net, never sound).
    text = path.read_text()
    path.write_text(text.replace('<arc id="a_t_done_o" source="t_done" target="o">', '<arc id="a_t_done_o" '
                                 'source="t_done" target="i">'))
    with pytest.raises(NetLoadError, match=r'free_ride\.pnml: .*(WF-net|sound)'):
        load_builtin_nets(folder)


def test_missing_net_directory_is_refused(tmp_path):
    with pytest.raises(NetLoadError, match='missing'):
        load_builtin_nets(tmp_path)


def test_case_fires_by_guard_and_priority_and_ends_in_the_sink(builtin):
    net = builtin['free_ride']
    published = []
    flags = {'done': False, 'lost': False}
    case = Case('c-1', net, [1], {
        'send_move': Binding(),
        'done': Binding(guard=lambda _t: flags['done']),
        'link_lost': Binding(guard=lambda _t: flags['lost'], outcome=CaseState.FAILED, priority=0),
        'step_timeout': Binding(guard=lambda _t: False, outcome=CaseState.FAILED),
    }, published.append, lambda: 0.0)
    assert case.step() == 1 and case.marking == Marking(moving=1)
    assert case.step() == 0  # nothing enabled is allowed yet
    flags['done'] = flags['lost'] = True  # both enabled: the higher priority (link_lost) wins
    case.step()
    assert case.final and case.state == CaseState.FAILED and case.history == ['send_move', 'link_lost']
    assert published[-1].marking == {'o': 1} and published[-1].state == CaseState.FAILED


def test_cancel_is_a_cancellation_region(builtin):
    net = builtin['collision']
    published = []
    # Only 'stop' may fire (a name without a binding never fires).
    case = Case('c-2', net, [1, 2], {'stop': Binding()}, published.append, lambda: 0.0)
    assert case.step() == 1
    assert case.marking == Marking(hi_stopped=1, lo_stopped=1)
    case.cancel('preempted')
    assert case.state == CaseState.CANCELLED and case.marking == Marking(o=1)
    assert published[-1].message == 'preempted'
    case.step()  # an ended case never fires again
    assert case.history == ['stop']
