"""The shipped task nets: sound WF-nets whose every transition is bound; bad nets are refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from smart_control.supervisor.cases import Binding, Case, load_task_net
from smart_control.supervisor.core import TASK_CLASSES, default_nets_dir, load_nets
from smart_control.supervisor.exceptions import NetLoadError
from smart_control.supervisor.model import CaseState
from smart_petri import Marking, load_pnml

NETS = default_nets_dir()


@pytest.mark.parametrize('name', sorted(TASK_CLASSES))
def test_every_shipped_net_is_sound_and_bound(name):
    net = load_task_net(NETS / f'{name}.pnml', TASK_CLASSES[name].handler_names())
    assert (net.source, net.sink) == ('i', 'o')
    # Every name the handlers bind occurs in the net (no dead handler), and vice versa.
    assert net.transition_names == TASK_CLASSES[name].handler_names()


def test_example1_has_the_papers_elements():
    net = load_pnml(NETS / 'example1.pnml')
    assert {f'P{k}' for k in range(1, 10)} <= set(net.places)
    assert {f'T{k}' for k in range(1, 9)} <= {t.name for t in net.transitions.values()}
    # T1 synchronises camera and processing: it needs the image (P1) and a ready processor (P5).
    assert set(net.preset('T1')) == {'P1', 'P5'}


def _write(tmp_path: Path, body: str) -> Path:
    p = tmp_path / 'bad.pnml'
    p.write_text(
        '<?xml version="1.0"?><pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">'
        '<net id="bad" type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="pg">'
        f'{body}</page></net></pnml>'
    )
    return p


def _arcs(*pairs: tuple[str, str]) -> str:
    return ''.join(f'<arc id="a{k}" source="{s}" target="{t}"/>' for k, (s, t) in enumerate(pairs))


def test_unsound_net_is_refused_with_the_counterexample(tmp_path):
    # An AND-split whose branches end in an XOR-join: a token is left behind in the other branch.
    body = ('<place id="i"/><place id="a"/><place id="b"/><place id="o"/>'
            '<transition id="split"><name><text>plan</text></name></transition>'
            '<transition id="ja"><name><text>planned</text></name></transition>'
            '<transition id="jb"><name><text>no_path</text></name></transition>'
            + _arcs(('i', 'split'), ('split', 'a'), ('split', 'b'), ('a', 'ja'), ('ja', 'o'), ('b', 'jb'),
                    ('jb', 'o')))
    with pytest.raises(NetLoadError, match='not sound') as err:
        load_task_net(_write(tmp_path, body), {'plan', 'planned', 'no_path'})
    # The verdict names the offending marking or transition.
    assert 'o' in str(err.value) and ('ja' in str(err.value) or 'planned' in str(err.value))


def test_not_a_workflow_net_is_refused(tmp_path):
    body = '<place id="i"/><place id="x"/><transition id="t"/>' + _arcs(('i', 't'))
    with pytest.raises(NetLoadError, match='not a WF-net'):
        load_task_net(_write(tmp_path, body))


def test_a_transition_without_handler_is_refused(tmp_path):
    body = ('<place id="i"/><place id="o"/><transition id="t"><name><text>teleport</text></name></transition>'
            + _arcs(('i', 't'), ('t', 'o')))
    with pytest.raises(NetLoadError, match='teleport'):
        load_task_net(_write(tmp_path, body), {'plan'})


def test_missing_net_directory_is_refused(tmp_path):
    with pytest.raises(NetLoadError, match='missing'):
        load_nets(tmp_path)


def test_case_fires_by_guard_and_priority_and_ends_in_the_sink():
    net = load_task_net(NETS / 'free_ride.pnml')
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


def test_cancel_is_a_cancellation_region():
    net = load_task_net(NETS / 'collision.pnml')
    published = []
    case = Case('c-2', net, [1, 2], {}, published.append, lambda: 0.0)
    case.fire_named('stop')
    assert case.marking == Marking(hi_stopped=1, lo_stopped=1)
    case.cancel('preempted')
    assert case.state == CaseState.CANCELLED and case.marking == Marking(o=1)
    assert published[-1].message == 'preempted'
    case.step()  # an ended case never fires again
    assert case.history == ['stop']
