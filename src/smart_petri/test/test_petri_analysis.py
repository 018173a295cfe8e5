"""Analyses on hand-built nets with known answers: soundness, boundedness, safeness, deadlocks, liveness;
the exploration engine: hash table (also under forced collisions), storage widening, P-invariants,
Karp–Miller pumps on interleaved nets, the coverability graph against a one-node-at-a-time reference."""

from __future__ import annotations

from collections import deque
from pathlib import Path
import random

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from smart_petri import (
    OMEGA,
    Marking,
    NetError,
    PetriNet,
    analyze,
    check_soundness,
    check_workflow,
    coverability_graph,
    load_pnml,
    reachability_graph,
    strongly_connected_components,
)
from smart_petri.examples import parallel_sequences, parallel_with_detour, pumped_parallel
from smart_petri.invariants import covered_places, semi_positive_invariants
import smart_petri.reachability as reach
from smart_petri.reachability import CompiledNet

DATA = Path(__file__).parent / 'data' / 'petri'


def build(places: str, arcs: str, net_id: str = 'n') -> PetriNet:
    """Places 'i=1 a b', arcs 'i>t1 t1>a:2 ...' (transitions are created from the arcs)."""
    net = PetriNet(net_id)
    for item in places.split():
        pid, _, m = item.partition('=')
        net.add_place(pid, initial=int(m or 0))
    for item in arcs.split():
        ends, _, w = item.partition(':')
        s, t = ends.split('>')
        for node in (s, t):
            if node not in net.places and node not in net.transitions:
                net.add_transition(node)
        net.add_arc(s, t, int(w or 1))
    return net


def replay(net: PetriNet, sequence: list[str], start: Marking) -> Marking:
    return net.fire_sequence(start, sequence)


# -- soundness ---------------------------------------------------------------------------------


def test_sound_parallel_net():
    net = parallel_sequences(3, 4)
    r = check_soundness(net)
    assert r.sound and r.decided and bool(r)
    assert r.option_to_complete and r.proper_completion and r.no_dead_transitions and r.bounded
    assert r.reachable_markings == 5 ** 3 + 2
    assert r.counterexample == '' and r.violations == []


def test_unsound_by_deadlock():
    net = load_pnml(DATA / 'unsound_deadlock.pnml')
    r = check_soundness(net)
    assert not r.sound and r.decided
    assert r.option_to_complete is False
    assert r.proper_completion is True and r.no_dead_transitions is True
    assert [v.property for v in r.violations] == ['option_to_complete']
    w = r.violations[0].witness
    assert w.marking == Marking(d=1, e=1)
    assert replay(net, w.sequence, Marking(i=1)) == w.marking
    assert net.is_dead(w.marking)
    assert 'deadlock' in r.counterexample and '[d, e]' in r.counterexample


def test_unsound_by_improper_completion():
    net = load_pnml(DATA / 'unsound_improper.pnml')
    r = check_soundness(net)
    assert not r.sound
    assert r.proper_completion is False
    v = next(v for v in r.violations if v.property == 'proper_completion')
    assert v.witness.marking['o'] == 1 and v.witness.marking.total() == 2
    assert replay(net, v.witness.sequence, Marking(i=1)) == v.witness.marking
    assert 'proper completion fails' in r.counterexample


def test_unsound_by_dead_transition():
    net = load_pnml(DATA / 'unsound_dead_transition.pnml')
    r = check_soundness(net)
    assert not r.sound
    assert r.option_to_complete is True and r.proper_completion is True
    assert r.no_dead_transitions is False
    assert [(v.property, v.transition) for v in r.violations] == [('dead_transition', 't3')]
    assert 't3 is dead' in r.counterexample


def test_unsound_by_livelock_without_deadlock():
    # choose "a": the token cycles q <-> q2 forever and can never leave (exit needs r too)
    net = build('i=1 q q2 r o', 'i>a a>q i>b b>q b>r q>spin spin>q2 q2>back back>q q>exit r>exit exit>o')
    r = check_soundness(net)
    assert not r.sound
    assert r.option_to_complete is False and r.proper_completion is True and r.no_dead_transitions is True
    v = r.violations[0]
    assert v.property == 'option_to_complete' and 'can never be reached' in v.message
    assert v.witness.sequence == ['a'] and v.witness.marking == Marking(q=1)


def test_unbounded_wf_net_is_unsound():
    net = build('i o p x', 'i>t1 t1>p p>gen gen>p gen>x p>t2 x>t2 t2>o')
    r = check_soundness(net)
    assert not r.sound and r.bounded is False
    v = next(v for v in r.violations if v.property == 'unbounded')
    assert 'x' in v.message and 'gen' in v.message
    assert replay(net, v.witness.sequence, Marking(i=1)) == v.witness.marking


def test_not_a_wf_net_is_unsound_with_the_reason():
    net = build('i=1 o extra', 'i>t t>o t>extra')
    r = check_soundness(net)
    assert not r.sound and not r.is_wf_net
    assert r.violations[0].property == 'wf_structure'
    assert 'sink' in r.counterexample and 'extra' in r.counterexample


def test_soundness_uses_i_not_the_file_marking():
    net = parallel_sequences(2, 2)
    net.set_initial({'i': 3})  # three cases at once would not properly complete, but soundness is from [i]
    assert check_soundness(net).sound
    report = analyze(net)
    assert report.sound and any('not used' in n for n in report.notes)


def test_state_cap_gives_an_undecided_verdict():
    net = parallel_sequences(4, 9)
    r = check_soundness(net, max_states=500, explore=True)
    assert r.sound is None and not r.decided and r.cap_reached and not bool(r)
    assert r.reachable_markings == 500
    assert r.violations[-1].property == 'undecided' and 'cap' in r.counterexample
    assert r.option_to_complete is None and r.no_dead_transitions is None and r.proper_completion is None


def test_violation_found_before_the_cap_decides():
    # two token copies race: improper completion shows at depth 3, the rest of the state space is big
    big = parallel_sequences(4, 9)
    big.add_transition('leak')
    big.add_arc('b0_p1', 'leak')
    big.add_arc('leak', 'o')
    for explore in (True, False):
        r = check_soundness(big, max_states=200, explore=explore)
        assert r.decided and r.sound is False
        assert r.proper_completion is False


def test_the_portfolio_finds_the_deadlock_behind_six_branches():
    net = parallel_with_detour(6)  # more than 10^6 markings
    r = check_soundness(net, max_states=300)  # the breadth-first search stops after 5 firings
    assert r.decided and r.sound is False and r.decided_by != 'breadth-first search'
    v = next(v for v in r.violations if v.property in ('option_to_complete', 'proper_completion'))
    end = net.fire_sequence(Marking(i=1), v.witness.sequence)
    assert end == v.witness.marking and end['o'] == 1


def test_capped_exploration_of_a_sound_net_says_what_was_explored():
    r = check_soundness(parallel_sequences(6, 9), max_states=300, explore=True)
    assert not r.decided and r.violations[-1].property == 'undecided'
    # levels of 1, 1, 6, 21, 56, 126 markings fit in 300; the next one (252) does not
    assert 'within 5 firings' in r.counterexample and 'no pump' in r.counterexample


def test_reduced_state_space_is_small_on_concurrent_branches():
    from smart_petri.stubborn import reduced_deadlock

    cn = CompiledNet(parallel_with_detour(6))
    start = list(cn.net.marking_vector(Marking(i=1)))
    row, seq, explored, capped = reduced_deadlock(cn, start, None, 10 ** 6)
    assert not capped and explored < 200  # the full state space has more than 10^6 markings
    assert cn.net.fire_sequence(Marking(i=1), [cn.transitions[t] for t in seq]) == cn.net.marking_from_vector(row)


def test_max_states_must_be_positive():
    with pytest.raises(NetError):
        reachability_graph(parallel_sequences(1, 1), max_states=0)


def test_hundred_thousand_states():
    net = parallel_sequences(5, 9)
    r = check_soundness(net, explore=True, time_limit=None)
    assert r.sound and r.reachable_markings == 10 ** 5 + 2 and r.state_space_complete


# -- boundedness, safeness, deadlocks, liveness on ordinary nets --------------------------------


def test_bounded_with_bound_and_not_safe():
    net = load_pnml(DATA / 'iso_pages_weighted.pnml')
    report = analyze(net)
    assert report.bounded and report.bound == 3 and report.safe is False
    assert report.place_bounds['parts'] == 3
    assert report.sound and report.ok


def test_safe_live_cyclic_net():
    report = analyze(load_pnml(DATA / 'camera_processing.pnml'))
    assert not report.structure.is_wf_net
    assert report.bounded and report.bound == 1 and report.safe
    assert report.live is True and report.deadlocks == [] and report.dead_transitions == []
    assert report.ok and report.counterexample == ''


def test_unbounded_net_with_omega():
    net = load_pnml(DATA / 'producer_unbounded.pnml')
    report = analyze(net)
    assert report.bounded is False and report.safe is False and report.bound is None
    assert report.unbounded_places == ['buffer']
    assert report.dead_transitions == []
    assert not report.ok
    assert any(v.property == 'unbounded' for v in report.violations)
    cg = coverability_graph(net)
    assert not cg.cap_reached and cg.bounded is False
    assert cg.unbounded_places == ['buffer']
    assert any(cg.marking(i)['buffer'] == OMEGA and cg.marking(i)['idle'] == 1 for i in range(len(cg.nodes)))
    assert str(cg.marking(len(cg.nodes) - 1)).count('ω') == 1


def test_coverability_graph_of_a_bounded_net_is_its_reachability_graph():
    net = parallel_sequences(2, 3)
    cg = coverability_graph(net)
    rg = reachability_graph(net)
    assert cg.bounded is True
    assert {net.marking_from_vector(n) for n in cg.nodes} == {rg.marking(i) for i in range(len(rg))}
    assert len(cg.edges) == len(rg.src)


def test_coverability_dead_transition_in_unbounded_net():
    net = build('a=1 buf never', 'a>gen gen>a gen>buf buf>use never>use use>buf')
    report = analyze(net)
    assert report.bounded is False
    assert report.dead_transitions == ['use']
    assert report.live is False


def test_deadlock_with_firing_sequence():
    net = build('a=1 b c', 'a>t1 t1>b b>t2 t2>a a>t3 t3>c')
    report = analyze(net)
    assert report.live is False and report.bounded
    assert len(report.deadlocks) == 1
    w = report.deadlocks[0]
    assert w.marking == Marking(c=1) and w.sequence == ['t3']
    assert report.violations[0].property == 'not_live'


def test_not_live_without_deadlock():
    # start fires once, then the net cycles between p and q forever: deadlock-free, start is not live
    net = build('s=1 p q', 's>start start>p p>go go>q q>back back>p')
    report = analyze(net)
    assert report.deadlocks == [] and report.bounded
    assert report.live is False
    v = next(v for v in report.violations if v.property == 'not_live')
    assert v.transition == 'start' and 'can never fire again' in v.message


def test_live_wf_net_means_short_circuit_live():
    assert analyze(parallel_sequences(2, 2)).live is True
    assert analyze(load_pnml(DATA / 'unsound_dead_transition.pnml')).live is False


def test_reachability_state_cap_report():
    report = analyze(parallel_sequences(3, 9), max_states=100, explore=True)
    assert report.cap_reached and report.reachable_markings is None and report.explored_markings == 100
    assert report.bounded is None and report.live is None and report.dead_transitions is None
    assert not report.ok


def test_report_json_has_the_issue_fields():
    doc = analyze(load_pnml(DATA / 'unsound_deadlock.pnml')).to_dict()
    for key in ('places', 'transitions', 'arcs', 'is_wf_net', 'sound', 'bounded', 'bound', 'safe', 'live',
                'reachable_markings', 'cap_reached', 'deadlocks', 'dead_transitions', 'counterexample'):
        assert key in doc
    assert doc['sound'] is False and doc['deadlocks'][0]['marking'] == {'d': 1, 'e': 1}


# -- the engine against a plain reference -----------------------------------------------------


def reference_reachability(net: PetriNet, start: Marking, limit: int = 3000):
    seen = {start: 0}
    edges = []
    todo = deque([start])
    while todo:
        m = todo.popleft()
        for t in net.enabled_transitions(m):
            m2 = net.fire(m, t)
            if m2 not in seen:
                if len(seen) >= limit:
                    return None
                seen[m2] = len(seen)
                todo.append(m2)
            edges.append((seen[m], t, seen[m2]))
    return seen, edges


@st.composite
def random_nets(draw):
    n_p = draw(st.integers(1, 5))
    n_t = draw(st.integers(1, 5))
    net = PetriNet('r')
    for p in range(n_p):
        net.add_place(f'p{p}', initial=draw(st.integers(0, 2)))
    for t in range(n_t):
        net.add_transition(f't{t}')
    for t in range(n_t):
        for p in range(n_p):
            kind = draw(st.sampled_from(['none', 'none', 'in', 'out', 'both']))
            if kind in ('in', 'both'):
                net.add_arc(f'p{p}', f't{t}', draw(st.integers(1, 2)))
            if kind in ('out', 'both'):
                net.add_arc(f't{t}', f'p{p}', draw(st.integers(1, 2)))
    return net


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_nets())
def test_reachability_matches_reference(net):
    rg = reachability_graph(net, max_states=3000)
    ref = reference_reachability(net, net.initial_marking())
    if rg.pump is not None:
        # proof of unboundedness: replaying it gives a strictly larger marking
        pump = rg.pump
        start = net.initial_marking()
        assert net.fire_sequence(start, pump.sequence) == pump.smaller
        assert net.fire_sequence(pump.smaller, pump.repeat) == pump.larger
        assert pump.larger.covers(pump.smaller) and pump.larger != pump.smaller
        assert coverability_graph(net, max_nodes=20000).bounded is not True
        return
    assert ref is not None, 'bounded per the engine, but the reference explodes'
    seen, edges = ref
    assert {rg.marking(i) for i in range(len(rg))} == set(seen)
    got = {(rg.marking(int(s)), rg.transitions[int(t)], rg.marking(int(d)))
           for s, t, d in zip(rg.src, rg.trans, rg.dst, strict=True)}
    inv = {i: m for m, i in seen.items()}
    assert got == {(inv[s], t, inv[d]) for s, t, d in edges}
    for i in range(len(rg)):
        assert net.fire_sequence(net.initial_marking(), rg.path(i)) == rg.marking(i)
    assert coverability_graph(net).bounded is True


def test_scc_matches_transitive_closure():
    rng = random.Random(7)
    for _ in range(30):
        n = rng.randint(1, 25)
        k = rng.randint(0, 3 * n)
        src = np.array([rng.randrange(n) for _ in range(k)], dtype=np.int64)
        dst = np.array([rng.randrange(n) for _ in range(k)], dtype=np.int64)
        comp = strongly_connected_components(n, src, dst)
        reach = np.eye(n, dtype=bool)
        for s, d in zip(src, dst, strict=True):
            reach[s, d] = True
        for m in range(n):  # Floyd–Warshall closure
            reach |= reach[:, [m]] & reach[[m], :]
        same = reach & reach.T
        assert ((comp[:, None] == comp[None, :]) == same).all()


def test_scc_deep_chain_does_not_recurse():
    n = 200_000
    src = np.arange(n - 1, dtype=np.int64)
    dst = src + 1
    comp = strongly_connected_components(n, np.append(src, n - 1), np.append(dst, 0))
    assert (comp == comp[0]).all()


@pytest.mark.parametrize('net_factory', [
    lambda: parallel_sequences(3, 4),
    lambda: build('a=3 b c=1', 'a>t1 t1>b:2 b>t2 c>t2 t2>c t2>a b>t3 t3>c'),
    lambda: load_pnml(DATA / 'unsound_deadlock.pnml'),
    lambda: load_pnml(DATA / 'producer_unbounded.pnml'),
])
def test_wide_and_narrow_level_paths_agree(net_factory, monkeypatch):
    import smart_petri.reachability as reach

    graphs = []
    # 0: every level through numpy (also in chunks of 3 sources); huge: every level in plain Python
    for width, chunk in ((0, 1 << 14), (0, 3), (10 ** 9, 1 << 14)):
        monkeypatch.setattr(reach, 'NARROW_LEVEL', width)
        monkeypatch.setattr(reach, 'WIDE_CHUNK', chunk)
        net = net_factory()
        rg = reachability_graph(net, max_states=5000)
        graphs.append((len(rg), rg.states.tolist(), rg.parent.tolist(), sorted(zip(
            rg.src.tolist(), rg.trans.tolist(), rg.dst.tolist(), strict=True)), rg.pump))
    assert graphs[0] == graphs[1] == graphs[2]


def test_deep_narrow_state_space():
    net = build('p=100000 q', 'p>t t>q')
    rg = reachability_graph(net)
    assert len(rg) == 100001 and rg.complete
    assert [rg.marking(i) for i in rg.dead_markings()] == [Marking(q=100000)]
    grow = build('p=30000 q', 'p>t t>q:2')  # adds a token per step: checked for pumps, none exists
    rg = reachability_graph(grow)
    assert len(rg) == 30001 and rg.pump is None


def graph_of(rg):
    return (len(rg), rg.states.tolist(), rg.parent.tolist(), rg.parent_t.tolist(), rg.offsets.tolist(),
            rg.trans.tolist(), rg.dst.tolist(), rg.pump)


# -- hash table and storage --------------------------------------------------------------------


def test_every_hash_equal_still_gives_the_exact_graph(monkeypatch):
    """With all hash weights 0 every marking collides: rows decide, the graph is the same."""
    nets = [parallel_sequences(3, 3), build('a=3 b c=1', 'a>t1 t1>b:2 b>t2 c>t2 t2>c t2>a b>t3 t3>c'),
            pumped_parallel(2, 3, pump_at=1, loop=2)]
    for net in nets:
        normal = graph_of(reachability_graph(net, max_states=5000))
        original = CompiledNet.__init__

        def zero_weights(self, n, original=original):
            original(self, n)
            self.hash_weights = [0] * len(self.places)
            self.t_hash_py = [0] * len(self.transitions)
            self.t_hash = np.zeros(len(self.transitions), dtype=np.uint64)

        monkeypatch.setattr(CompiledNet, '__init__', zero_weights)
        for width in (0, 10 ** 9):  # every level through numpy (falls back: collisions), every level in Python
            monkeypatch.setattr(reach, 'NARROW_LEVEL', width)
            assert graph_of(reachability_graph(net, max_states=5000)) == normal
        monkeypatch.undo()


def test_storage_is_one_byte_per_place_for_a_safe_net():
    rg = reachability_graph(parallel_sequences(4, 9))
    assert rg.states.dtype == np.uint8 and len(rg) == 10 ** 4 + 2
    assert rg.bytes_per_marking() < 300


@pytest.mark.parametrize('width', [0, 10 ** 9])
def test_storage_widens_when_a_count_passes_a_byte_and_two(width, monkeypatch):
    monkeypatch.setattr(reach, 'NARROW_LEVEL', width)
    net = build('a=1 b', 'a>t t>a t>b:300 b>u u>b')  # b grows by 300 per firing of t: unbounded
    rg = reachability_graph(net, detect_unbounded=False, max_states=400)
    assert rg.states.dtype == np.uint32 and int(rg.states.max()) >= 70_000
    assert rg.marking(len(rg) - 1)['b'] == int(rg.states[-1, 1])
    for i in (1, 100, len(rg) - 1):
        assert net.fire_sequence(Marking(a=1), rg.path(i)) == rg.marking(i)
        assert rg.index(rg.marking(i)) == i


def test_index_of_an_unreached_marking_is_none():
    rg = reachability_graph(parallel_sequences(2, 2))
    assert rg.index(Marking(o=2)) is None and rg.index(Marking(i=1)) == 0


# -- P-invariants ------------------------------------------------------------------------------


def test_invariants_of_parallel_branches_cover_every_place():
    net = parallel_sequences(3, 2)
    cn = CompiledNet(net)
    invs = semi_positive_invariants(cn.incidence)
    assert len(invs) == 3
    for y in invs:
        assert not (cn.incidence @ np.array(y)).any()
    assert covered_places(cn.incidence).all() and not cn.pump_possible


def test_a_producer_place_is_not_covered():
    cn = CompiledNet(build('a=1 buf', 'a>gen gen>a gen>buf buf>use'))
    assert covered_places(cn.incidence).tolist() == [True, False] and cn.pump_possible


def test_farkas_gives_up_with_no_covered_place():
    cn = CompiledNet(parallel_sequences(3, 2))
    assert semi_positive_invariants(cn.incidence, max_rows=2) is None
    assert not covered_places(cn.incidence, max_rows=2).any()


# -- unboundedness: pumps interleaved with concurrent branches ---------------------------------

PUMPS = [
    dict(branches=3, length=9, pump_at=5, loop=4),
    dict(branches=4, length=9, pump_at=3, loop=6),
    dict(branches=5, length=6, pump_at=2, loop=5, weight=2),
    dict(branches=6, length=4, pump_at=2, loop=3),
    dict(branches=6, length=9, pump_at=4, loop=8),
    dict(branches=6, length=9, pump_at=9, loop=3, weight=3, xor=True),
    dict(branches=6, length=4, pump_at=0, loop=9, xor=True),
    dict(branches=3, length=3, pump_at=3, loop=1, weight=5, xor=True),
]


@pytest.mark.parametrize('shape', PUMPS, ids=lambda s: '-'.join(f'{k}{v}' for k, v in s.items()))
def test_interleaved_pump_is_found_early_with_its_sequence(shape):
    net = pumped_parallel(**shape)
    r = check_soundness(net)
    assert not r.sound and r.decided and r.bounded is False and not r.cap_reached
    # found long before the state cap: a few BFS levels past the loop (the old 32-ancestor window
    # after 20 000 steps needed the cap of 10^6 on such nets)
    assert r.reachable_markings < 25_000
    v = next(v for v in r.violations if v.property == 'unbounded')
    rg = reachability_graph(net, Marking(i=1))
    pump = rg.pump
    assert net.fire_sequence(Marking(i=1), pump.sequence) == pump.smaller
    assert net.fire_sequence(pump.smaller, pump.repeat) == pump.larger
    assert pump.larger.covers(pump.smaller) and pump.larger != pump.smaller and 'x' in pump.growing
    assert any(t.startswith('pump') for t in pump.repeat)
    # the portfolio's witness (breadth or depth first, whichever came first) replays and pumps x
    smaller = net.fire_sequence(Marking(i=1), v.witness.sequence[:len(v.witness.sequence) - len(v.repeat)])
    assert net.fire_sequence(smaller, v.repeat) == v.witness.marking
    assert v.witness.marking.covers(smaller) and v.witness.marking['x'] > smaller['x']
    if r.decided_by == 'breadth-first search':
        assert v.witness.sequence == pump.sequence + pump.repeat


def test_small_interleaved_pump_is_reported_by_analyze_with_omega():
    net = pumped_parallel(3, 3, pump_at=1, loop=2)
    report = analyze(net, explore=True)
    assert report.bounded is False and report.unbounded_places == ['x'] and not report.ok
    assert report.dead_transitions == []
    quick = analyze(net)  # without --explore: a small Karp–Miller graph (2 000 nodes) still completes here
    assert quick.bounded is False and quick.unbounded_places == ['x'] and quick.dead_transitions == []
    big = analyze(pumped_parallel(6, 9, pump_at=4, loop=8))  # its graph does not: the pump's places, no more
    assert big.bounded is False and 'x' in big.unbounded_places and big.dead_transitions is None
    assert any(v.property == 'unbounded' for v in report.violations)


def test_pump_with_a_1000_step_loop_is_found_whatever_the_depth():
    # s0 -> s1 -> ... -> s999 -> back -> s0 puts a token on x: the smaller marking [s0] is 1000 levels
    # above [s0, x] on the tree (the old 32-ancestor window missed such a loop)
    places = 'i=1 ' + ' '.join(f's{k}' for k in range(1000)) + ' x'
    arcs = 'i>t0 t0>s0 ' + ' '.join(f's{k}>t{k + 1} t{k + 1}>s{k + 1}' for k in range(999))
    arcs += ' s999>back back>s0 back>x'
    net = build(places, arcs)
    rg = reachability_graph(net)
    assert rg.pump is not None and len(rg) == 1002
    assert rg.pump.smaller == Marking(s0=1) and rg.pump.larger == Marking(s0=1, x=1)
    assert rg.pump.sequence == ['t0'] and len(rg.pump.repeat) == 1000 and rg.pump.repeat[-1] == 'back'


def test_bounded_deep_net_with_an_uncovered_place_has_no_pump():
    # every firing of gen moves a token from a to x and adds one on b, which eat takes back: bounded
    # (x <= 400), 401·402/2 markings, 800 levels deep, and b is covered by no P-invariant
    net = build('a=400 x b', 'a>gen gen>x gen>b b>eat x>eat eat>x')
    assert CompiledNet(net).covered.tolist() == [True, True, False]
    rg = reachability_graph(net)
    assert rg.complete and rg.pump is None and len(rg) == 401 * 402 // 2 and rg.depth == 801


# -- coverability graph against the one-node-at-a-time construction ----------------------------


def reference_coverability(net: PetriNet, max_nodes: int = 20000):
    """Karp–Miller, one node at a time, with acceleration against every ancestor."""
    places = net.place_ids
    pos = {p: i for i, p in enumerate(places)}
    pre = {t: [(pos[p], w) for p, w in net.preset(t).items()] for t in net.transitions}
    delta = {}
    for t in net.transitions:
        change = {}
        for p, w in net.preset(t).items():
            change[pos[p]] = change.get(pos[p], 0) - w
        for p, w in net.postset(t).items():
            change[pos[p]] = change.get(pos[p], 0) + w
        delta[t] = [(k, d) for k, d in change.items() if d]
    root = tuple(net.marking_vector(net.initial_marking()))
    nodes, parent, index, edges = [root], [-1], {root: 0}, []
    todo = deque([0])
    while todo:
        i = todo.popleft()
        m = nodes[i]
        for t in net.transitions:
            if any(m[k] < w for k, w in pre[t]):
                continue
            new = list(m)
            for k, d in delta[t]:
                if new[k] != OMEGA:
                    new[k] += d
            changed = True
            while changed:
                changed = False
                a = i
                while a >= 0:
                    anc = nodes[a]
                    pairs = list(zip(new, anc, strict=True))
                    if all(x >= y for x, y in pairs) and any(x > y for x, y in pairs):
                        for k, (x, y) in enumerate(pairs):
                            if x > y and x != OMEGA:
                                new[k] = OMEGA
                                changed = True
                    a = parent[a]
            key = tuple(new)
            j = index.get(key)
            if j is None:
                if len(nodes) >= max_nodes:
                    return None
                j = len(nodes)
                nodes.append(key)
                parent.append(i)
                index[key] = j
                todo.append(j)
            edges.append((i, t, j))
    return nodes, edges


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_nets())
def test_coverability_graph_matches_reference(net):
    ref = reference_coverability(net)
    if ref is None:
        return
    cg = coverability_graph(net)
    assert cg.nodes == ref[0] and cg.edges == ref[1] and not cg.cap_reached
    import smart_petri.coverability as cov

    saved = cov.CHUNK
    cov.CHUNK = 2  # levels in chunks of two sources: the same graph
    try:
        chunked = coverability_graph(net)
    finally:
        cov.CHUNK = saved
    assert chunked.nodes == ref[0] and chunked.edges == ref[1]


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_nets(), st.integers(1, 3))
def test_pump_verdict_matches_karp_miller(net, extra):
    net.add_transition('feed')  # sometimes make a producer
    net.add_arc('feed', 'p0', extra)
    net.add_arc('p0', 'feed')
    rg = reachability_graph(net, max_states=3000)
    cg = coverability_graph(net, max_nodes=20000)
    if rg.pump is not None:
        assert cg.bounded is False
    elif rg.complete:
        assert cg.bounded is True
        assert reference_reachability(net, net.initial_marking()) is not None


def test_exploration_stopped_after_the_cap_in_mid_level_claims_no_deadlock():
    # the chunk after the one the cap cut may lose nothing (all its successors known): its markings must not
    # make the cut chunk's markings count as expanded (they would look dead: a false deadlock)
    from smart_petri.reachability import explorer
    from smart_petri.verdict import from_graph

    net = parallel_sequences(6, 9)
    for stop in range(1, 40):  # the cap is reached in the 9th step; the old code claimed a deadlock there
        ex = explorer(net, Marking(i=1), max_states=100)
        ex.chunk = 4
        steps = ex.steps()
        for _ in range(stop):
            if next(steps, 'end') == 'end':
                break
        rg = ex.graph()
        assert from_graph(net, check_workflow(net), rg).violations == [], stop
        assert all(rg.out_degree()[i] > 0 for i in range(rg.expanded))
