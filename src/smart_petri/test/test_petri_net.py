"""The net model, markings, the firing rule (with weights) and the WF-net structure check."""

from __future__ import annotations

import pytest

from smart_petri import (
    Marking,
    NetError,
    NotEnabledError,
    PetriNet,
    check_workflow,
    short_circuit,
)


def weighted_net() -> PetriNet:
    """p1 --2--> t --3--> p2, p3 --1--> t; t also puts 1 back in p3 (a self-loop)."""
    net = PetriNet('w')
    net.add_place('p1', 'input', 5)
    net.add_place('p2', 'output')
    net.add_place('p3', 'resource', 1)
    net.add_transition('t', 'work')
    net.add_arc('p1', 't', 2)
    net.add_arc('p3', 't')
    net.add_arc('t', 'p2', 3)
    net.add_arc('t', 'p3')
    return net


def test_preset_postset_with_weights():
    net = weighted_net()
    assert net.preset('t') == {'p1': 2, 'p3': 1}  # •t
    assert net.postset('t') == {'p2': 3, 'p3': 1}  # t•
    assert net.preset('p2') == {'t': 3}  # •p
    assert net.postset('p1') == {'t': 2}  # p•
    assert net.arc('p1', 't').weight == 2
    assert net.arc('t', 'p1') is None


def test_firing_rule_with_weights():
    net = weighted_net()
    m0 = net.initial_marking()
    assert m0 == Marking(p1=5, p3=1)
    assert net.enabled(m0, 't')
    m1 = net.fire(m0, 't')
    assert m1 == Marking(p1=3, p2=3, p3=1)  # -2 from p1, +3 to p2, p3 unchanged by the self-loop
    m2 = net.fire(m1, 't')
    assert m2 == Marking(p1=1, p2=6, p3=1)
    # one token left in p1 < W(p1, t) = 2: not enabled
    assert not net.enabled(m2, 't')
    assert net.enabled_transitions(m2) == []
    assert net.is_dead(m2)
    with pytest.raises(NotEnabledError) as info:
        net.fire(m2, 't')
    assert info.value.missing == {'p1': (2, 1)}
    assert 'p1 needs 2 has 1' in str(info.value)


def test_enabled_needs_every_input_place():
    net = weighted_net()
    assert not net.enabled(Marking(p1=5), 't')  # the resource p3 is empty
    assert net.enabled(Marking(p1=2, p3=1), 't')
    assert net.fire_sequence(net.initial_marking(), ['t', 't']) == Marking(p1=1, p2=6, p3=1)


def test_fire_does_not_change_the_given_marking():
    net = weighted_net()
    m0 = net.initial_marking()
    net.fire(m0, 't')
    assert m0 == Marking(p1=5, p3=1)


def test_marking_is_an_immutable_hashable_mapping():
    m = Marking({'a': 1, 'b': 0, 'c': 2})
    assert m['b'] == 0 and m['zzz'] == 0
    assert 'b' not in m and len(m) == 2
    assert m == Marking(c=2, a=1) and hash(m) == hash(Marking(c=2, a=1))
    assert m == {'a': 1, 'c': 2, 'x': 0}
    assert str(m) == '[a, 2·c]'
    assert str(Marking()) == '[]'
    assert m.covers({'a': 1}) and not m.covers({'a': 2})
    assert {m: 1}[Marking(a=1, c=2)] == 1
    with pytest.raises(NetError):
        Marking(a=-1)
    with pytest.raises(NetError):
        Marking(a=1.5)


def test_marking_vectors_follow_place_order():
    net = weighted_net()
    assert net.place_ids == ['p1', 'p2', 'p3']
    assert net.marking_vector(Marking(p3=2)) == (0, 0, 2)
    assert net.marking_from_vector((1, 0, 4)) == Marking(p1=1, p3=4)
    with pytest.raises(NetError):
        net.marking_vector(Marking(nope=1))


def test_names_are_labels_ids_are_keys():
    net = PetriNet()
    net.add_place('p', 'place')
    net.add_transition('t1', 'move')
    net.add_transition('t2', 'move')
    net.add_transition('t3')
    assert [t.id for t in net.transitions_named('move')] == ['t1', 't2']
    assert net.transitions_named('nothing') == []
    assert net.transitions['t3'].label == 't3'
    assert net.transitions['t1'].label == 'move'
    assert net.label('t1') == 'move (t1)'
    assert net.label('t3') == 't3'


@pytest.mark.parametrize(('build', 'message'), [
    (lambda n: n.add_place('p'), 'used twice'),
    (lambda n: n.add_transition('p'), 'used twice'),
    (lambda n: n.add_arc('p', 'q'), 'not two places'),
    (lambda n: n.add_arc('t', 't'), 'not two transitions'),
    (lambda n: n.add_arc('p', 'nope'), 'not a place or transition'),
    (lambda n: n.add_arc('p', 't', 0), 'weight must be an integer >= 1'),
    (lambda n: n.add_arc('p', 't', 1.5), 'weight must be an integer >= 1'),
    (lambda n: (n.add_arc('p', 't'), n.add_arc('p', 't', 2)), 'duplicates arc'),
    (lambda n: n.add_place('r', initial=-1), 'initial marking'),
    (lambda n: n.add_place(''), 'non-empty'),
    (lambda n: n.add_place('r', page='nope'), 'page'),
    (lambda n: n.fire(Marking(), 'p'), 'not a transition'),
])
def test_bad_structure_is_refused(build, message):
    net = PetriNet()
    net.add_place('p')
    net.add_place('q')
    net.add_transition('t')
    with pytest.raises(NetError, match=message):
        build(net)


def sequence_net() -> PetriNet:
    net = PetriNet('seq')
    for p in ('i', 'm', 'o'):
        net.add_place(p)
    net.add_transition('a')
    net.add_transition('b')
    net.add_arc('i', 'a')
    net.add_arc('a', 'm')
    net.add_arc('m', 'b')
    net.add_arc('b', 'o')
    return net


def test_workflow_structure_accepts_a_wf_net():
    s = check_workflow(sequence_net())
    assert s.is_wf_net and s.source == 'i' and s.sink == 'o' and s.problems == []
    assert s.initial_marking() == Marking(i=1) and s.final_marking() == Marking(o=1)


def test_workflow_structure_names_the_problems():
    net = sequence_net()
    net.add_place('i2')  # a second source, also a second sink
    s = check_workflow(net)
    assert not s.is_wf_net
    assert any('source' in p and 'i2' in p for p in s.problems)
    assert any('sink' in p and 'i2' in p for p in s.problems)

    net = sequence_net()
    net.add_place('loop')
    net.add_transition('spin')
    net.add_arc('loop', 'spin')
    net.add_arc('spin', 'loop')  # not reachable from i
    s = check_workflow(net)
    assert not s.is_wf_net
    assert any('loop' in p and 'cannot be reached' in p for p in s.problems)

    net = sequence_net()
    net.add_place('trap')
    net.add_transition('fall')
    net.add_arc('m', 'fall')
    net.add_arc('fall', 'trap')
    net.add_arc('trap', 'fall')  # trap never reaches o; o stays the only sink
    s = check_workflow(net)
    assert not s.is_wf_net
    assert any('trap' in p and 'no path to the sink' in p for p in s.problems)

    s = check_workflow(PetriNet())
    assert not s.is_wf_net and 'no places' in s.problems[0]


def test_short_circuit_adds_t_star():
    closed = short_circuit(sequence_net())
    assert closed.preset('t*') == {'o': 1} and closed.postset('t*') == {'i': 1}
    assert 't*' not in sequence_net().transitions


def test_copy_is_independent():
    net = weighted_net()
    other = net.copy()
    other.add_place('extra')
    other.places['p1'].initial = 0
    assert 'extra' not in net.places and net.places['p1'].initial == 5
    assert other.preset('t') == net.preset('t')
