"""Differential fuzz tests of the engine against plain references written here.

1. Thousands of random small P/T nets (≤ 12 places, weights ≤ 3) against a
   naive Karp–Miller coverability tree: boundedness, the reachable markings
   and the dead markings of the breadth-first engine, the depth-first
   search's findings, the reduced search's deadlocks, and the structural
   bound certificates.
2. Random block-structured WF-nets of 40–200 transitions with one mutation
   each (:mod:`smart_petri.generator`) against the exact breadth-first
   search where it finishes: the portfolio decides every one, agrees with
   the exact verdict, and every witness replays.

Seeds are fixed; ``SMART_PETRI_FUZZ_SEED`` (an offset) and
``SMART_PETRI_FUZZ_SCALE`` (a multiplier of the counts) run other or more of
them, e.g. ``SMART_PETRI_FUZZ_SEED=1000 SMART_PETRI_FUZZ_SCALE=10``.
"""

from __future__ import annotations

import os
import random

import pytest

from smart_petri import Marking, PetriNet, check_soundness, check_workflow, reachability_graph
from smart_petri.generator import MUTATIONS, random_wf_net
from smart_petri.reachability import CompiledNet
from smart_petri.search import DepthFirst
from smart_petri.structural import place_bounds, positive_invariant

OFFSET = int(os.environ.get('SMART_PETRI_FUZZ_SEED', '0'))
SCALE = int(os.environ.get('SMART_PETRI_FUZZ_SCALE', '1'))
OMEGA = float('inf')

#: Karp–Miller trees larger than this are skipped (counted: most nets must fit).
KM_CAP = 3000


def random_net(rng: random.Random) -> tuple[list[tuple[tuple[int, int], ...]], list[tuple[tuple[int, int], ...]],
                                            tuple[int, ...]]:
    """(pre, post, m0): per transition the (place, weight) pairs; ≤ 12 places, ≤ 7 transitions, weights ≤ 3."""
    n_p, n_t = rng.randint(2, 12), rng.randint(1, 7)
    pre, post = [], []
    for _ in range(n_t):
        ins = rng.sample(range(n_p), rng.randint(0 if rng.random() < 0.05 else 1, min(3, n_p)))
        outs = rng.sample(range(n_p), rng.randint(0, min(3, n_p)))
        pre.append(tuple((p, rng.choice((1, 1, 1, 2, 3))) for p in sorted(ins)))
        post.append(tuple((p, rng.choice((1, 1, 1, 2, 3))) for p in sorted(outs)))
    m0 = [0] * n_p
    for p in rng.sample(range(n_p), rng.randint(1, min(3, n_p))):
        m0[p] = rng.randint(1, 3)
    return pre, post, tuple(m0)


def karp_miller(pre, post, m0) -> tuple[bool, set[tuple], set[tuple]] | None:
    """Naive Karp–Miller tree: (unbounded, markings, dead markings); None past :data:`KM_CAP` nodes.

    A node is not expanded again when its marking already appears on its path;
    a new marking that strictly covers an ancestor gets ω where it grew.
    """
    markings, dead = set(), set()
    unbounded = False
    stack = [(m0, (m0,))]
    nodes = 0
    while stack:
        m, path = stack.pop()
        nodes += 1
        if nodes > KM_CAP:
            return None
        markings.add(m)
        enabled = [t for t in range(len(pre)) if all(m[p] >= w for p, w in pre[t])]
        if not enabled:
            dead.add(m)
        for t in enabled:
            new = list(m)
            for p, w in pre[t]:
                new[p] -= w
            for p, w in post[t]:
                new[p] += w
            for anc in path:
                if all(a <= b for a, b in zip(anc, new, strict=True)) and tuple(new) != anc:
                    for p in range(len(new)):
                        if new[p] > anc[p]:
                            new[p] = OMEGA
            new = tuple(new)
            unbounded = unbounded or OMEGA in new
            if new not in path:
                stack.append((new, (*path, new)))
    return unbounded, markings, dead


def to_net(pre, post, m0) -> PetriNet:
    net = PetriNet('fuzz')
    for p, k in enumerate(m0):
        net.add_place(f'p{p}', initial=k)
    for t in range(len(pre)):
        net.add_transition(f't{t}')
        for p, w in pre[t]:
            net.add_arc(f'p{p}', f't{t}', w)
        for p, w in post[t]:
            net.add_arc(f't{t}', f'p{p}', w)
    return net


def run_search(dfs: DepthFirst):
    gen = dfs.run()
    try:
        while True:
            next(gen)
    except StopIteration as stop:
        return stop.value


def _check_dfs(net: PetriNet, cn: CompiledNet, m0: tuple, km: tuple[bool, set, set]) -> None:
    unbounded, markings, dead = km
    order = list(range(len(cn.transitions)))
    found = run_search(DepthFirst(cn, list(m0), None, order, sink=None, pumps=True, max_states=KM_CAP * 4))
    seq = [cn.transitions[t] for t in found.sequence]
    if found.kind == 'pump':
        assert unbounded
        smaller = net.fire_sequence(net.initial_marking(), seq)
        larger = net.fire_sequence(smaller, [cn.transitions[t] for t in found.repeat])
        assert larger.covers(smaller) and larger != smaller
    elif found.kind == 'deadlock':
        assert found.marking in dead and net.fire_sequence(net.initial_marking(), seq) == net.marking_from_vector(
            found.marking)
    elif found.kind == 'livelock':  # no final marking here: any bottom component
        rg = reachability_graph(net, net.marking_from_vector(found.marking), max_states=10 * KM_CAP)
        assert rg.complete and len(rg) == found.component and not rg.dead_markings()
    elif found.kind == 'complete':
        assert not unbounded and not dead and found.explored == len(markings)
    reduced = run_search(DepthFirst(cn, list(m0), None, order, sink=None, pumps=True, stubborn=True,
                                    max_states=KM_CAP * 4))
    if reduced.kind == 'deadlock':
        assert reduced.marking in dead
    if not unbounded and dead:
        assert reduced.kind == 'deadlock'  # stubborn sets keep every deadlock


def test_engine_against_karp_miller_on_random_small_nets():
    rng = random.Random(20_261_225 + OFFSET)
    compared = unbounded_seen = dead_seen = certified = 0
    total = 2500 * SCALE
    for k in range(total):
        pre, post, m0 = random_net(rng)
        km = karp_miller(pre, post, m0)
        if km is None:
            continue
        compared += 1
        unbounded, markings, dead = km
        unbounded_seen += unbounded
        dead_seen += bool(dead)
        net = to_net(pre, post, m0)
        cn = CompiledNet(net)
        rg = reachability_graph(net, max_states=10 * KM_CAP, compiled=cn)
        if unbounded:
            assert not rg.complete and (rg.pump is not None or rg.cap_reached)
        else:
            assert rg.complete
            assert {tuple(r) for r in rg.states.tolist()} == markings
            assert {tuple(rg.states[i].tolist()) for i in rg.dead_markings()} == dead
        _check_dfs(net, cn, m0, km)
        if k % 10 == 0:  # the MILP costs a few ms: every tenth net
            y = positive_invariant(cn.incidence, equal=False)
            if y is not None:
                certified += 1
                assert not unbounded
                bounds = place_bounds(net, y, list(m0))
                assert all(m[p] <= bounds[f'p{p}'] for m in markings for p in range(len(m0)))
    assert compared >= 0.8 * total, compared
    assert unbounded_seen > 0.1 * compared and dead_seen > 0.1 * compared and certified > 10


# -- block-structured WF-nets with one mutation, 40 to 200 transitions ----------------------------------------


def _replay_all(net: PetriNet, result) -> None:
    start = check_workflow(net).initial_marking()
    sink = check_workflow(net).sink
    for v in result.violations:
        if v.witness is None:
            continue
        end = net.fire_sequence(start, v.witness.sequence)
        assert end == v.witness.marking, v.message
        if v.property == 'proper_completion':
            assert end[sink] >= 1 and end.total() > 1
        elif v.property == 'unbounded':
            smaller = net.fire_sequence(start, v.witness.sequence[:len(v.witness.sequence) - len(v.repeat)])
            assert end.covers(smaller) and end != smaller
        elif v.property == 'option_to_complete' and net.is_dead(end):
            assert end != Marking({sink: 1})


def _certificate_checks(net: PetriNet, result) -> None:
    """A structural 'sound' certificate checks by hand on the (reduced) short-circuited net."""
    for c in result.certificates:
        if c.proves == 'sound':
            assert c.data['rank'] == c.data['clusters'] - 1
            y, x = c.data['s_invariant'], c.data['t_invariant']
            assert min(y.values()) >= 1 and min(x.values()) >= 1


SIZES = ((40, 120, 180), (70, 160, 50), (100, 200, 140))
CASES = [(mutation, size, seed) for k, mutation in enumerate((None, *MUTATIONS))
         for seed, size in enumerate(SIZES[k % 3] * SCALE)]


@pytest.mark.parametrize(('mutation', 'size', 'seed'), CASES)
def test_block_nets_are_decided_and_agree_with_the_exact_search(mutation, size, seed):
    net = random_wf_net(seed + OFFSET, size, mutation)
    assert len(net.transitions) >= size
    fast = check_soundness(net, time_limit=10)
    assert fast.decided, fast.counterexample  # every net gets its verdict
    _replay_all(net, fast)
    _certificate_checks(net, fast)
    if not check_workflow(net).is_wf_net:
        assert fast.sound is False
        return
    exact = check_soundness(net, explore=True, max_states=40_000, time_limit=10)
    if exact.decided:
        assert exact.sound == fast.sound, (exact.counterexample, fast.counterexample)
        for prop in ('option_to_complete', 'proper_completion', 'no_dead_transitions', 'bounded'):
            mine = getattr(fast, prop)
            assert mine is None or mine == getattr(exact, prop) or getattr(exact, prop) is None, prop
