"""The soundness portfolio: verdict shape, evidence (witnesses replayed, certificates checked), the procedures."""

from __future__ import annotations

import json
from pathlib import Path

from smart_petri import Marking, PetriNet, analyze, check_soundness, check_workflow, load_pnml
from smart_petri.cli import main
from smart_petri.examples import parallel_sequences, parallel_with_detour, pumped_parallel
from smart_petri.generator import random_wf_net
from smart_petri.reachability import CompiledNet
from smart_petri.search import DepthFirst, priority_order
from smart_petri.structural import (
    clusters,
    collapse_chains,
    exact_rank,
    incidence_matrix,
    is_free_choice,
    largest_siphon,
)

DATA = Path(__file__).resolve().parent / 'data' / 'petri'
PROPERTIES = ('option_to_complete', 'proper_completion', 'no_dead_transitions', 'bounded')


def check_json(path: Path, *args: str) -> dict:
    import io
    out = io.StringIO()
    main(['check', str(path), '--json', *args], out=out)
    return json.loads(out.getvalue())


def replays(net: PetriNet, doc_violation: dict) -> None:
    """A reported witness, fired from [i] with the net's rule, ends in the reported marking."""
    w = doc_violation['witness']
    assert net.fire_sequence(Marking(i=1), w['sequence']) == Marking(w['marking'])


# -- the JSON shape: decided sound, decided unsound, not decided -------------------------------------


def test_json_of_a_decided_sound_net_has_every_property_true_and_its_certificate(tmp_path):
    from smart_petri import save_pnml
    save_pnml(parallel_sequences(16, 9), tmp_path / 'p16.pnml')  # ~10^16 markings
    doc = check_json(tmp_path / 'p16.pnml')
    assert doc['sound'] is True and doc['soundness_decided'] is True and doc['ok'] is True
    assert all(doc[p] is True for p in PROPERTIES)
    assert doc['decided_by'] == 'structure'
    cert = next(c for c in doc['certificates'] if c['proves'] == 'sound')
    assert cert['rank'] == cert['clusters'] - 1 and cert['largest_unmarked_siphon'] == []
    # the certificate checks by hand: y·Δt = 0 and Δ·x = 0 on the short-circuited net, y, x ≥ 1
    from smart_petri.workflow import short_circuit
    closed = short_circuit(parallel_sequences(16, 9))
    y, x = cert['s_invariant'], cert['t_invariant']
    assert min(y.values()) >= 1 and min(x.values()) >= 1
    for t in closed.transitions:
        assert sum(y[p] * w for p, w in closed.postset(t).items()) == sum(y[p] * w for p, w in closed.preset(t).items())
    for p in closed.places:
        assert sum(x[t] * w for t, w in closed.preset(p).items()) == sum(x[t] * w for t, w in closed.postset(p).items())
    assert doc['reachable_markings'] is None  # not explored: not claimed


def test_json_of_a_decided_unsound_net_has_each_failing_property_false():
    net = load_pnml(DATA / 'unsound_improper.pnml')
    doc = check_json(DATA / 'unsound_improper.pnml')
    assert doc['sound'] is False and doc['soundness_decided'] is True and doc['ok'] is False
    failing = {v['property'] for v in doc['violations']}
    assert failing, doc
    for prop in ('option_to_complete', 'proper_completion'):
        if prop in failing:
            assert doc[prop] is False
    assert all(doc[p] in (True, False) for p in PROPERTIES)  # small net: everything decided
    for v in doc['violations']:
        if v['witness']:
            replays(net, v)
    deadlock = check_json(DATA / 'unsound_deadlock.pnml')
    assert deadlock['soundness_decided'] is True and deadlock['option_to_complete'] is False
    assert deadlock['counterexample'] and deadlock['sound'] is False


def test_json_of_an_undecided_net_says_null_never_false(tmp_path):
    from smart_petri import save_pnml
    save_pnml(parallel_sequences(16, 9), tmp_path / 'p16.pnml')
    doc = check_json(tmp_path / 'p16.pnml', '--time-limit', '0.03')  # before the structure even starts
    assert doc['sound'] is None and doc['soundness_decided'] is False and doc['ok'] is False
    assert all(doc[p] is None for p in PROPERTIES)
    assert doc['violations'][-1]['property'] == 'undecided' and 'not decided' in doc['counterexample']
    assert isinstance(doc['explored'], dict) and 'Explored:' in doc['counterexample']  # what, if anything, ran


def test_the_undecided_text_report_says_not_decided(tmp_path, capsys):
    from smart_petri import save_pnml
    save_pnml(parallel_sequences(16, 9), tmp_path / 'p16.pnml')
    assert main(['check', str(tmp_path / 'p16.pnml'), '--time-limit', '0.03']) == 1
    out = capsys.readouterr().out
    assert 'sound: not decided' in out and 'result: FAIL (not decided)' in out


# -- the examples ---------------------------------------------------------------------------


def test_an_and_split_closed_by_an_xor_join_is_unsound_with_its_witness():
    net = random_wf_net(6, 60, 'and_closed_by_xor', blocks=('seq', 'xor', 'and', 'loop'))  # 63 transitions
    r = check_soundness(net)
    assert r.sound is False and r.decided
    v = r.violations[0]
    assert v.property in ('proper_completion', 'unbounded', 'option_to_complete')
    assert net.fire_sequence(Marking(i=1), v.witness.sequence) == v.witness.marking
    assert getattr(r, v.property if v.property != 'unbounded' else 'bounded') is False


def test_sixteen_branches_sound_and_unsound():
    assert check_soundness(parallel_sequences(16, 9)).sound is True
    for bad in (parallel_with_detour(16), pumped_parallel(16, 9, loop=3)):
        r = check_soundness(bad)
        assert r.sound is False and r.decided
        v = r.violations[0]
        end = bad.fire_sequence(Marking(i=1), v.witness.sequence)
        assert end == v.witness.marking


def test_time_limit_zero_point_something_never_hangs_and_reports_what_it_explored():
    r = check_soundness(parallel_sequences(16, 9), time_limit=0.02)
    assert r.sound is None and not r.decided and r.elapsed < 1.0
    assert 'not decided within the time limit' in r.counterexample


# -- the procedures ------------------------------------------------------------------------------


def _search_to_the_end(dfs: DepthFirst):
    gen = dfs.run()
    try:
        while True:
            next(gen)
    except StopIteration as stop:
        return stop.value


def test_depth_first_search_reports_a_livelock_as_a_bottom_component():
    # i -start-> a, then the token circles a <-> b for ever: the bottom component {[a], [b]} has no [o]
    net = PetriNet('circle')
    for p in ('i', 'a', 'b', 'o'):
        net.add_place(p)
    for t in ('start', 'go', 'back'):
        net.add_transition(t)
    for s, d in (('i', 'start'), ('start', 'a'), ('a', 'go'), ('go', 'b'), ('b', 'back'), ('back', 'a')):
        net.add_arc(s, d)
    cn = CompiledNet(net)
    found = _search_to_the_end(DepthFirst(cn, [1, 0, 0, 0], [0, 0, 0, 1], [0, 1, 2], sink=3, pumps=False))
    assert found.kind == 'livelock' and found.component == 2
    assert net.fire_sequence(Marking(i=1), [cn.transitions[t] for t in found.sequence]) == Marking(a=1)
    # a self-loop alone is a bottom component too; a dead marking is a deadlock, not a livelock
    net.add_place('c')
    net.add_transition('to_c')
    net.add_transition('spin')
    net.add_arc('a', 'to_c')
    net.add_arc('to_c', 'c')
    net.add_arc('c', 'spin')
    net.add_arc('spin', 'c')
    cn = CompiledNet(net)
    order = [cn.transitions.index(t) for t in ('start', 'to_c', 'spin', 'go', 'back')]
    start, final = list(net.marking_vector(Marking(i=1))), list(net.marking_vector(Marking(o=1)))
    found = _search_to_the_end(DepthFirst(cn, start, final, order, sink=cn.pos['o'], pumps=False))
    assert found.kind == 'livelock' and found.component == 1
    assert net.marking_from_vector(found.marking) == Marking(c=1)


def test_depth_first_search_finds_the_pump_on_its_path_and_completes_bounded_nets():
    net = pumped_parallel(4, 6, pump_at=3, loop=4)
    cn = CompiledNet(net)
    start, final = list(net.marking_vector(Marking(i=1))), list(net.marking_vector(Marking(o=1)))
    found = _search_to_the_end(DepthFirst(cn, start, final, priority_order(cn, cn.pos['o']), sink=cn.pos['o'],
                                          pumps=True))
    assert found.kind == 'pump'
    smaller = net.fire_sequence(Marking(i=1), [cn.transitions[t] for t in found.sequence])
    larger = net.fire_sequence(smaller, [cn.transitions[t] for t in found.repeat])
    assert larger == net.marking_from_vector(found.larger) and larger.covers(smaller) and larger != smaller
    ok = parallel_sequences(3, 4)
    cn = CompiledNet(ok)
    start, final = list(ok.marking_vector(Marking(i=1))), list(ok.marking_vector(Marking(o=1)))
    found = _search_to_the_end(DepthFirst(cn, start, final, priority_order(cn, cn.pos['o']), sink=cn.pos['o'],
                                          pumps=True))
    assert found.kind == 'complete' and found.explored == 5 ** 3 + 2 and len(found.fired) == len(cn.transitions)


def test_exact_rank_on_known_matrices():
    assert exact_rank([[1, 2], [2, 4]]) == 1
    assert exact_rank([[1, 0, -1], [0, 1, -1], [1, 1, -2]]) == 2
    assert exact_rank([[2, 3], [4, 5]]) == 2
    assert exact_rank([[0, 0], [0, 0]]) == 0
    import numpy as np
    rng = np.random.default_rng(7)
    for _ in range(30):
        m = rng.integers(-2, 3, size=(6, 7))
        m[3] = m[0] * 2 - m[1]
        assert exact_rank(m.tolist()) == np.linalg.matrix_rank(m)


def test_free_choice_clusters_and_siphons():
    net = parallel_sequences(2, 2)
    assert is_free_choice(net)
    # clusters: {i, split}, {b0_p0, b0_t1}, ..., {b0_p2, b1_p2, join}, {o}
    assert clusters(net) == 1 + 2 * 2 + 1 + 1
    weighted = parallel_sequences(2, 2)
    weighted.add_place('extra')
    weighted.add_arc('extra', 'b0_t1')  # b0_t1 and nothing else consume b0_p0: still free choice? no: new cluster
    assert is_free_choice(weighted)
    weighted.add_arc('extra', 'b1_t1')  # b0_t1, b1_t1 share 'extra' but not their other inputs
    assert not is_free_choice(weighted)
    assert largest_siphon(net, set(net.places) - {'i'}) == set()
    loop = PetriNet('loop')
    for p in ('i', 'p', 'q', 'o'):
        loop.add_place(p)
    for t in ('a', 'b', 'c'):
        loop.add_transition(t)
    for s, d in (('i', 'a'), ('a', 'o'), ('p', 'b'), ('b', 'q'), ('q', 'c'), ('c', 'p')):
        loop.add_arc(s, d)
    assert largest_siphon(loop, {'p', 'q', 'o'}) == {'p', 'q'}


def test_an_unmarked_siphon_proves_dead_transitions():
    # a join waits for a place only its own output loop can fill: p1 and p2 form an empty siphon
    net = parallel_sequences(1, 2)
    net.add_place('p1')
    net.add_place('p2')
    net.add_transition('w')
    net.add_arc('b0_p1', 'w')
    net.add_arc('p1', 'w')
    net.add_arc('w', 'p2')
    net.add_transition('v')
    net.add_arc('p2', 'v')
    net.add_arc('v', 'p1')
    net.add_arc('v', 'b0_p1')
    r = check_soundness(net)
    assert r.sound is False and r.no_dead_transitions is False
    assert {'w', 'v'} <= {v.transition for v in r.violations if v.property == 'dead_transition'}


def test_multiple_instance_chains_collapse_to_the_same_verdict():
    for seed in range(12):
        net = random_wf_net(seed, 40, None, blocks=('seq', 'xor', 'and', 'mi'))
        reduced, chains = collapse_chains(net)
        if not chains:
            continue
        assert is_free_choice(reduced) and not is_free_choice(net)
        a = check_soundness(net, explore=True, time_limit=20, max_states=300_000)
        b = check_soundness(reduced, explore=True, time_limit=20, max_states=300_000)
        if a.decided and b.decided:
            assert a.sound == b.sound
    # and a broken chain (unequal weights) is not collapsed
    net = random_wf_net(3, 40, None, blocks=('seq', 'mi'))
    _, chains = collapse_chains(net)
    assert chains
    c = chains[0]
    arc = net.arc(c['places'][-1], c['collect'])
    net.arcs[arc.id] = type(arc)(arc.id, arc.source, arc.target, arc.weight + 1, arc.page)
    net._pre[arc.target][arc.source] = arc.weight + 1
    net._post[arc.source][arc.target] = arc.weight + 1
    assert len(collapse_chains(net)[1]) == len(chains) - 1


def test_incidence_matrix_matches_the_compiled_net():
    net = random_wf_net(1, 50, 'raised_weight')
    assert (incidence_matrix(net) == CompiledNet(net).incidence).all()


def test_explore_gives_the_full_report_and_the_portfolio_a_quick_one():
    net = pumped_parallel(3, 3, pump_at=1, loop=2)
    full = analyze(net, explore=True)
    assert full.dead_transitions == [] and full.reachable_markings is None and full.bounded is False
    net2 = parallel_sequences(3, 3)
    quick = analyze(net2)
    assert quick.sound is True and quick.reachable_markings == 4 ** 3 + 2  # small: the BFS finished anyway


def test_the_structure_helper_process_answers_and_is_stopped():
    import time

    import pytest

    from smart_petri.helper import StructureHelper
    from smart_petri.structural import structural_verdict

    helper = StructureHelper.start()
    if helper is None:
        pytest.skip('this process runs threads: the helper is not forked here (the command line forks it)')
    try:
        net = parallel_sequences(16, 9)
        structure = check_workflow(net)
        cn = CompiledNet(net)
        start = list(net.marking_vector(structure.initial_marking()))
        assert helper.submit(net, structure, cn.incidence, start)
        deadline = time.monotonic() + 60
        while not helper.ready() and time.monotonic() < deadline:
            time.sleep(0.01)
        sv = helper.result()
        assert sv is not None and sv.sound is True
        assert sv.certificates[0].data == structural_verdict(net, structure, cn.incidence, start).certificates[0].data
    finally:
        helper.close()
    assert not helper._proc.is_alive()
