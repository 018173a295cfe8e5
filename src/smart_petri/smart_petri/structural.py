"""Structural arguments: invariants by integer programming, the rank theorem for free-choice WF-nets.

Every positive answer is a certificate that is checked exactly (in Python
integers) before it is returned; the LP/MILP solver (``scipy.optimize.milp``,
HiGHS) only *finds* candidates, it is never trusted.

- **Bounded**: an integer vector y ≥ 1 with y·Δt ≤ 0 for every transition t
  (a sub-invariant: y·M never grows) proves every reachable M has
  M(p) ≤ y·M⁰ / y(p). An equality y·Δt = 0 for all t is a positive place
  invariant.
- **Pump candidate**: an integer vector x ≥ 0 with C·x ≥ 0 and C·x ≠ 0 (a
  T-vector whose firing would add tokens). By Farkas' lemma it exists iff no
  sub-invariant y ≥ 1 does; it is not a proof of unboundedness (the marking
  equation may allow it while no firing sequence realises it), only the
  order in which the depth-first search tries transitions.
- **Soundness of free-choice WF-nets** (van der Aalst 1997: a WF-net N is
  sound iff (N̄, [i]) is live and bounded, N̄ = N + t*: o → i), and the rank
  theorem (Desel & Esparza, *Free Choice Petri Nets*, Thm 6.24): a
  free-choice system (N, M⁰), N connected, is live and bounded iff
  (1) N has a positive S-invariant, (2) N has a positive T-invariant,
  (3) rank(C) = |clusters| − 1 and (4) every proper siphon of N is marked at
  M⁰. Free-choice is Desel–Esparza's (extended) notion on an ordinary net:
  •t ∩ •u ≠ ∅ ⇒ •t = •u, every arc weight 1. All four conditions are
  polynomial: two MILPs whose answers are checked exactly, an exact rank by
  fraction-free elimination on sparse integer rows, and the largest siphon
  inside P ∖ {i} by the usual fixpoint.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from fractions import Fraction
from math import gcd

import numpy as np

from .invariants import semi_positive_invariants
from .net import PetriNet
from .workflow import WorkflowStructure, check_workflow, short_circuit

#: Certificates and candidates are dropped when the solver answers with coefficients above this.
MAX_COEFFICIENT = 10**9

#: Random complete runs tried for a T-invariant before Farkas and the MILP.
RUNS = 200

#: Seconds Farkas' algorithm may take for an invariant of the rank theorem before the MILP is asked.
FARKAS_SECONDS = 0.05


@dataclass(frozen=True)
class Certificate:
    """A checked structural argument: what it proves, the theorem, and the data that prove it."""

    proves: str  # 'sound', 'bounded', 'dead_transitions', 'not_sound'
    argument: str
    data: dict[str, object] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {'proves': self.proves, 'argument': self.argument, **self.data}


def _milp():
    """scipy's milp, imported on first use (importing scipy.optimize costs a few tenths of a second)."""
    from scipy.optimize import LinearConstraint, milp
    return milp, LinearConstraint


def _integer_solution(c: np.ndarray, a: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                      low: float, high: float = np.inf) -> list[int] | None:
    """An integer v with lb ≤ A·v ≤ ub, v ≥ low (≤ high), small c·v; None if there is none.

    The LP relaxation first (HiGHS; fast): its rational answer, scaled to integers, solves every
    system asked here (homogeneous constraints and lower bounds ≥ 1 stay satisfied when v is
    multiplied by a positive integer). The MILP only when that answer does not round cleanly.
    The caller checks the answer exactly.
    """
    milp, linear_constraint = _milp()
    from scipy.optimize import Bounds
    n = a.shape[1]
    if n == 0:
        return None
    for integral in (0, 1):
        res = milp(c, constraints=[linear_constraint(a, lb, ub)], integrality=np.full(n, integral),
                   bounds=Bounds(np.full(n, low), np.full(n, np.inf if not integral else high)),
                   options={'time_limit': 1.0})
        if res.status == 2:
            return None  # proven infeasible: there is no such vector
        if res.x is None:
            continue
        v = _scaled([Fraction(float(x)).limit_denominator(10**6) for x in res.x])
        rows = (a @ np.array(v, dtype=float)) if v is not None else None
        if v is not None and np.all(rows >= lb - 1e-9) and np.all(rows <= ub + 1e-9):
            return v
    raise SolverUnsure('the LP and MILP answers do not round to a solution')


def _scaled(values: list[Fraction]) -> list[int] | None:
    """The fractions times the lcm of their denominators (None if that gets huge)."""
    scale = 1
    for v in values:
        scale = scale * v.denominator // gcd(scale, v.denominator)
        if scale > MAX_COEFFICIENT:
            return None
    out = [int(v * scale) for v in values]
    return None if any(abs(x) > MAX_COEFFICIENT for x in out) else out


class SolverUnsure(Exception):
    """The MILP neither found a vector that checks nor proved there is none (time limit, numerics)."""


def _checked(v: list[int] | None, ok: bool) -> list[int] | None:
    """A solver answer that passes the exact check, None when there is none; SolverUnsure if it fails the check."""
    if v is None:
        return None
    if not ok:
        raise SolverUnsure('the MILP answer fails the exact check')
    return v


def _dot(row: list[int], v: list[int]) -> int:
    return sum(a * b for a, b in zip(row, v, strict=True) if a)


def positive_invariant(incidence: np.ndarray, *, equal: bool) -> list[int] | None:
    """An exactly checked y ≥ 1 with y·Δt = 0 (``equal``) or ≤ 0 for every row Δt of ``incidence``; or None."""
    n_t, n_p = incidence.shape
    if n_p == 0:
        return None
    lb = np.zeros(n_t) if equal else np.full(n_t, -np.inf)
    y = _integer_solution(np.ones(n_p), incidence.astype(float), lb, np.zeros(n_t), 1.0)
    if y is None:
        return None
    sums = [_dot(row, y) for row in incidence.tolist()]
    return _checked(y, min(y) >= 1 and all(v <= 0 and (v == 0 or not equal) for v in sums))


def positive_t_invariant(incidence: np.ndarray) -> list[int] | None:
    """An exactly checked x ≥ 1 with C·x = 0 (Σ_t x(t)·Δt = 0); or None."""
    n_t, n_p = incidence.shape
    if n_t == 0:
        return None
    ct = incidence.T.astype(float)
    x = _integer_solution(np.ones(n_t), ct, np.zeros(n_p), np.zeros(n_p), 1.0)
    if x is None:
        return None
    return _checked(x, min(x) >= 1 and all(_dot(col, x) == 0 for col in incidence.T.tolist()))


def pump_candidate(incidence: np.ndarray) -> list[int] | None:
    """An exactly checked integer x ≥ 0 with C·x ≥ 0 and C·x ≠ 0 (smallest Σx the solver finds); or None."""
    n_t, n_p = incidence.shape
    if n_t == 0 or n_p == 0:
        return None
    ct = incidence.T.astype(float)
    a = np.vstack([ct, ct.sum(axis=0, keepdims=True)])
    lb = np.concatenate([np.zeros(n_p), [1.0]])
    ub = np.full(n_p + 1, np.inf)
    x = _integer_solution(np.ones(n_t), a, lb, ub, 0.0, 1000.0)
    if x is None:
        return None
    gain = [_dot(col, x) for col in incidence.T.tolist()]
    return _checked(x, min(x) >= 0 and min(gain) >= 0 and max(gain) > 0)


def dead_transition_certificate(incidence: np.ndarray, pre: list[int], start: list[int]) -> list[int] | None:
    """An exactly checked integer y ≥ 0 with y·Δu ≤ 0 for every u and y·•t > y·M⁰; or None.

    Then y·M ≤ y·M⁰ < y·•t in every reachable M, while t enabled in M needs
    M ≥ •t, so y·M ≥ y·•t: t is dead.
    """
    n_t, n_p = incidence.shape
    if n_p == 0:
        return None
    gap = np.array(pre, dtype=float) - np.array(start, dtype=float)
    a = np.vstack([incidence.astype(float), gap[None, :]])
    lb = np.concatenate([np.full(n_t, -np.inf), [1.0]])
    ub = np.concatenate([np.zeros(n_t), [np.inf]])
    try:
        y = _integer_solution(np.ones(n_p), a, lb, ub, 0.0, 1000.0)
    except SolverUnsure:
        return None
    if y is None or min(y) < 0:
        return None
    if any(_dot(row, y) > 0 for row in incidence.tolist()) or _dot(pre, y) <= _dot(start, y):
        return None
    return y


def dead_certificate_by_flow(net: PetriNet, source: str, t: str) -> list[int] | None:
    """A place vector y ≥ 0 with y·Δu ≤ 0 for every u and y·[i] < y·•t, guessed without a solver; or None.

    One unit of weight flows from i; a transition one of whose inputs carries weight passes the
    weight of its inputs on to one output place only (one that leads to •t, if any; divided by
    the arc's weight); a place that already carries weight is not given more. Where this covers
    two places of •t that no marking can hold together (two exclusive branches), it proves t
    dead. The answer is checked exactly; anything else is left to the MILP.
    """
    targets = set(net.preset(t))
    leads = _leading_to(net, targets)
    weight: dict[str, Fraction] = {source: Fraction(1)}
    todo = deque([source])
    while todo:
        p = todo.popleft()
        for u in net.postset(p):
            post = net.postset(u)
            if u == t or any(q in weight for q in post):
                continue
            outs = sorted(post, key=lambda q: (q not in leads, q))
            if outs:  # u's input weight so far to one output, divided by the arc's weight
                weight[outs[0]] = sum(weight.get(q, 0) * w for q, w in net.preset(u).items()) / post[outs[0]]
                todo.append(outs[0])
    scale = 1
    for v in weight.values():
        scale = scale * v.denominator // gcd(scale, v.denominator)
    y = [int(weight.get(p, 0) * scale) for p in net.place_ids]
    inc = incidence_matrix(net)
    pre = [net.preset(t).get(p, 0) for p in net.place_ids]
    start = [1 if p == source else 0 for p in net.place_ids]
    if y and min(y) >= 0 and all(_dot(row, y) <= 0 for row in inc.tolist()) and _dot(pre, y) > _dot(start, y):
        return y
    return None


def _leading_to(net: PetriNet, targets: set[str]) -> set[str]:
    """Places with a path to one of ``targets`` (backwards search over the arcs)."""
    seen = set(targets)
    todo = deque(targets)
    while todo:
        node = todo.popleft()
        for prev in net.preset(node):
            if prev not in seen:
                seen.add(prev)
                todo.append(prev)
    return {n for n in seen if n in net.places}


def exact_rank(rows: list[list[int]]) -> int:
    """Rank over ℚ of an integer matrix, by fraction-free elimination on sparse rows (exact)."""
    work = [{j: v for j, v in enumerate(r) if v} for r in rows]
    work = [r for r in work if r]
    rank = 0
    while work:
        work.sort(key=len)
        pivot = work.pop(0)
        col = min(pivot)
        a = pivot[col]
        rest = []
        for r in work:
            b = r.get(col)
            if b:
                new: dict[int, int] = {}
                for j in r.keys() | pivot.keys():
                    v = a * r.get(j, 0) - b * pivot.get(j, 0)
                    if v:
                        new[j] = v
                g = 0
                for v in new.values():
                    g = gcd(g, v)
                r = {j: v // g for j, v in new.items()} if g > 1 else new
            if r:
                rest.append(r)
        work = rest
        rank += 1
    return rank


def is_free_choice(net: PetriNet) -> bool:
    """Ordinary (every weight 1) and •t ∩ •u ≠ ∅ ⇒ •t = •u (Desel–Esparza's free-choice)."""
    if any(a.weight != 1 for a in net.arcs.values()):
        return False
    pre = {t: frozenset(net.preset(t)) for t in net.transitions}
    for p in net.places:
        sets = {pre[t] for t in net.postset(p)}
        if len(sets) > 1:
            return False
    return True


def clusters(net: PetriNet) -> int:
    """Number of clusters: classes of nodes joined by place → transition arcs (the arcs that share choices)."""
    parent = {n: n for n in (*net.places, *net.transitions)}

    def find(n: str) -> str:
        while parent[n] != n:
            parent[n] = parent[parent[n]]
            n = parent[n]
        return n

    for arc in net.arcs.values():
        if arc.source in net.places:
            ra, rb = find(arc.source), find(arc.target)
            if ra != rb:
                parent[ra] = rb
    return len({find(n) for n in parent})


def largest_siphon(net: PetriNet, allowed: set[str]) -> set[str]:
    """The largest siphon (•S ⊆ S•) inside ``allowed``: drop places with a producer that takes nothing from S."""
    s = set(allowed)
    changed = True
    while changed:
        changed = False
        for p in list(s):
            if any(not (set(net.preset(t)) & s) for t in net.preset(p)):
                s.discard(p)
                changed = True
    return s


@dataclass
class StructuralVerdict:
    """What the structure says: certificates (checked), and the free-choice verdict if the theorem applies."""

    free_choice: bool = False
    sound: bool | None = None  # by the rank theorem (free-choice nets only)
    failed_condition: str = ''  # the rank-theorem condition that fails, when sound is False
    certificates: list[Certificate] = field(default_factory=list)
    bounded_by: list[int] | None = None  # a sub-invariant of N (bounds every place)
    candidate: list[int] | None = None  # a pump candidate of N (guides the search)


def incidence_matrix(net: PetriNet) -> np.ndarray:
    """C as a |T| × |P| integer array (row t is Δt), in the net's transition and place order."""
    pos = {p: k for k, p in enumerate(net.place_ids)}
    inc = np.zeros((len(net.transitions), len(net.places)), dtype=np.int64)
    for j, t in enumerate(net.transition_ids):
        for p, w in net.preset(t).items():
            inc[j, pos[p]] -= w
        for p, w in net.postset(t).items():
            inc[j, pos[p]] += w
    return inc


def place_bounds(net: PetriNet, y: list[int], start: list[int]) -> dict[str, int]:
    """M(p) ≤ ⌊y·M⁰ / y(p)⌋ for every reachable M, from a sub-invariant y."""
    total = _dot(start, y)
    return {p: total // w for p, w in zip(net.place_ids, y, strict=True)}


def _bounded(net: PetriNet, incidence: np.ndarray, start: list[int], out: StructuralVerdict) -> None:
    try:
        y = positive_invariant(incidence, equal=False)
        if y is None:
            out.candidate = pump_candidate(incidence)
            return
    except SolverUnsure:
        return  # no certificate, no candidate: the searches go on unguided
    _bound_certificate(net, y, start, out, 'a place sub-invariant y ≥ 1 with y·Δt ≤ 0 for every transition t')


def _bound_certificate(net: PetriNet, y: list[int], start: list[int], out: StructuralVerdict, what: str) -> None:
    out.bounded_by = y
    out.certificates.append(Certificate(
        'bounded', f'{what}: y·M ≤ y·M⁰ in every reachable marking M, so M(p) ≤ ⌊y·M⁰ / y(p)⌋',
        {'y': dict(zip(net.place_ids, y, strict=True)), 'place_bounds': place_bounds(net, y, start)}))


def positive_by_farkas(matrix: np.ndarray, seconds: float = FARKAS_SECONDS) -> list[int] | None:
    """The sum of the minimal semi-positive invariants y (y·row = 0 for every row), if it is positive.

    Exact and without a solver; None when Farkas' algorithm gives up (rows or time) or some
    column is in no invariant (then the MILP decides).
    """
    gens = semi_positive_invariants(matrix, seconds=seconds)
    if not gens:
        return None
    total = [sum(col) for col in zip(*gens, strict=True)]
    return total if min(total) > 0 else None


def s_invariant_by_flow(closed: PetriNet, source: str) -> list[int] | None:
    """A positive S-invariant guessed by letting a unit of weight flow from i (split evenly), checked exactly.

    Each transition passes the weight of its inputs on to its outputs in equal shares; a place
    reached twice must get the same weight. This is the invariant of every block-structured
    net (an AND split divides, its join adds up); anything else is left to the MILP (None).
    """
    weight: dict[str, Fraction] = {source: Fraction(1)}
    todo = deque([source])
    while todo:
        p = todo.popleft()
        for t in closed.postset(p):
            ins = closed.preset(t)
            if any(q not in weight for q in ins):
                continue
            total = sum(weight[q] * w for q, w in ins.items())
            outs = closed.postset(t)
            share = total / sum(outs.values())
            for q in outs:
                if q not in weight:
                    weight[q] = share
                    todo.append(q)
                elif weight[q] != share:
                    return None
    if len(weight) != len(closed.places):
        return None
    scale = 1
    for v in weight.values():
        scale = scale * v.denominator // gcd(scale, v.denominator)
    y = [int(weight[p] * scale) for p in closed.place_ids]
    return y if _is_invariant(incidence_matrix(closed), y) else None


def _is_invariant(incidence: np.ndarray, y: list[int]) -> bool:
    return min(y) >= 1 and all(_dot(row, y) == 0 for row in incidence.tolist())


def t_invariant_by_runs(closed: PetriNet, source: str, sink: str, runs: int = RUNS, seed: int = 0) -> list[int] | None:
    """A positive T-invariant of N̄ from complete runs of N, checked exactly; None if the runs miss a transition.

    A firing sequence σ from [i] to [o] has C·σ = [o] − [i]; with one firing of t* it is a
    T-invariant of N̄. Each run prefers the enabled transitions fired least so far (ties broken
    by a seeded draw: the same net gets the same answer), so a few runs take every branch; their
    sum is positive once every transition occurred in one of them.
    """
    import random
    rng = random.Random(seed)
    inc = incidence_matrix(closed)
    places, trans = closed.place_ids, closed.transition_ids
    pos = {p: k for k, p in enumerate(places)}
    star = trans.index(next(iter(closed.preset(source))))
    pre = [[(pos[p], w) for p, w in closed.preset(t).items()] for t in trans]
    delta = [[(k, int(v)) for k, v in enumerate(row) if v] for row in inc.tolist()]
    start, final = [0] * len(places), [0] * len(places)
    start[pos[source]], final[pos[sink]] = 1, 1
    consumers = [[t for t in range(len(trans)) if t != star and any(k == q for q, _ in pre[t])]
                 for k in range(len(places))]
    count = [0] * len(trans)
    count[star] = 1  # t* itself is not fired in a run; one firing closes each run (added below)
    for _ in range(runs):
        m, used = list(start), []
        for _step in range(8 * len(trans)):
            near = {t for k, v in enumerate(m) if v for t in consumers[k]}
            enabled = sorted(t for t in near if all(m[k] >= w for k, w in pre[t]))
            if not enabled:
                break
            least = min(count[t] for t in enabled)
            t = rng.choice([u for u in enabled if count[u] == least])
            used.append(t)
            count[t] += 1  # provisional: undone if the run does not end in [o]
            for k, d in delta[t]:
                m[k] += d
        if m != final:
            for t in used:
                count[t] -= 1
            continue
        count[star] += 1
        if min(count) > 0:
            break
    count[star] -= 1  # the provisional one
    if min(count) < 1:
        return None
    return count if all(_dot(col, count) == 0 for col in inc.T.tolist()) else None


def free_choice_soundness(net: PetriNet, closed: PetriNet, source: str, out: StructuralVerdict) -> None:
    """The rank theorem on (N̄, [i]); fills ``out.sound`` and the certificate or the failed condition.

    The invariants come from an even flow of weight and from complete runs, then Farkas'
    algorithm, then the MILP (docs/petri.md); a condition is said to fail only when the MILP
    proved it infeasible (``SolverUnsure`` otherwise, and the theorem concludes nothing).
    """
    inc = incidence_matrix(closed)
    s_inv = s_invariant_by_flow(closed, source) or positive_by_farkas(inc) or positive_invariant(inc, equal=True)
    if s_inv is None:
        out.sound, out.failed_condition = False, 'N̄ has no positive S-invariant (condition 1)'
        return
    sink = next(p for p in closed.preset(next(iter(closed.preset(source)))))
    t_inv = t_invariant_by_runs(closed, source, sink) or positive_by_farkas(inc.T) or positive_t_invariant(inc)
    if t_inv is None:
        out.sound, out.failed_condition = False, 'N̄ has no positive T-invariant (condition 2)'
        return
    rank, n_clusters = exact_rank(inc.tolist()), clusters(closed)
    if rank != n_clusters - 1:
        out.sound = False
        out.failed_condition = f'rank(C̄) = {rank} but N̄ has {n_clusters} clusters (condition 3)'
        return
    siphon = largest_siphon(closed, set(closed.places) - {source})
    if siphon:
        out.sound = False
        out.failed_condition = f'the siphon {{{", ".join(sorted(siphon))}}} is unmarked at [{source}] (condition 4)'
        dead = sorted({t for p in siphon for t in closed.postset(p)} & set(net.transitions))
        out.certificates.append(Certificate(
            'dead_transitions', 'an unmarked siphon S (•S ⊆ S•) stays unmarked, so every transition in S• is '
            'dead', {'siphon': sorted(siphon), 'dead_transitions': dead}))
        return
    out.sound = True
    out.certificates.append(Certificate(
        'sound', 'free-choice WF-net: N is sound iff (N̄, [i]) is live and bounded (van der Aalst); by the rank '
        'theorem (Desel & Esparza, Thm 6.24) it is, as N̄ has a positive S-invariant y, a positive T-invariant x, '
        'rank(C̄) = |clusters| − 1, and no proper siphon unmarked at [i]',
        {'s_invariant': dict(zip(closed.place_ids, s_inv, strict=True)),
         't_invariant': dict(zip(closed.transition_ids, t_inv, strict=True)),
         'rank': rank, 'clusters': n_clusters, 'largest_unmarked_siphon': []}))


def _chain_from(net: PetriNet, spawn: str, c0: str, k: int) -> tuple[list[str], list[str], str] | None:
    """The chain c0 -t1-> c1 ... -tm-> cm -k-> collect of a multiple-instance block, or None."""
    places, trans = [c0], []
    p = c0
    while True:
        if net.preset(p) != ({spawn: k} if p == c0 else {trans[-1]: 1}):
            return None
        out = net.postset(p)
        if len(out) != 1:
            return None
        (t, w), = out.items()
        if w == k and trans and net.preset(t) .get(p) == k and t not in trans:
            return places, trans, t  # t collects the k results
        if w != 1 or net.preset(t) != {p: 1} or len(net.postset(t)) != 1 or t == spawn:
            return None
        (q, wq), = net.postset(t).items()
        if wq != 1 or q in places:
            return None
        trans.append(t)
        places.append(q)
        p = q


def collapse_chains(net: PetriNet) -> tuple[PetriNet, list[dict[str, object]]]:
    """Replace every multiple-instance chain by one place; soundness is the same (docs/petri.md, lemma).

    A chain: spawn -k-> c0 -t1-> c1 ... -tm-> cm -k-> collect, m ≥ 1, k ≥ 2, where
    the chain's places and transitions touch nothing else and every other
    weight is 1. The reduced net has spawn -1-> c0 -1-> collect instead.
    """
    chains = []
    for arc in list(net.arcs.values()):
        if arc.source in net.transitions and arc.weight >= 2:
            found = _chain_from(net, arc.source, arc.target, arc.weight)
            if found is not None:
                chains.append((arc.source, arc.weight, *found))
    if not chains:
        return net, []
    reduced = PetriNet(net.id + '_reduced', net.name)
    drop_p = {p for _, _, places, _, _ in chains for p in places[1:]}
    drop_t = {t for _, _, _, trans, _ in chains for t in trans}
    for p in net.places:
        if p not in drop_p:
            reduced.add_place(p, net.places[p].name)
    for t in net.transitions:
        if t not in drop_t:
            reduced.add_transition(t, net.transitions[t].name)
    ends = {(places[-1], collect): places[0] for _, _, places, _, collect in chains}
    starts = {(spawn, places[0]) for spawn, _, places, _, _ in chains}
    for a in net.arcs.values():
        if a.source in drop_p or a.target in drop_p or a.source in drop_t or a.target in drop_t:
            if (a.source, a.target) in ends:
                reduced.add_arc(ends[(a.source, a.target)], a.target)
            continue
        reduced.add_arc(a.source, a.target, 1 if (a.source, a.target) in starts else a.weight)
    info = [{'spawn': spawn, 'instances': k, 'places': places, 'transitions': trans, 'collect': collect}
            for spawn, k, places, trans, collect in chains]
    return reduced, info


def structural_verdict(net: PetriNet, structure: WorkflowStructure, incidence: np.ndarray,
                       start: list[int], bound: bool = True) -> StructuralVerdict:
    """Boundedness certificate or pump candidate of N; for a free-choice WF-net, the rank theorem's verdict.

    Multiple-instance chains are collapsed first (:func:`collapse_chains`), so
    the theorem also applies to nets that are free-choice but for them.
    ``bound`` False leaves out :func:`bound_or_candidate` (the MILPs of a net
    the theorem did not prove sound).
    """
    out = StructuralVerdict()
    chains: list[dict[str, object]] = []
    if structure.is_wf_net:
        reduced, chains = collapse_chains(net)
        rs = check_workflow(reduced) if chains else structure
        closed = short_circuit(reduced, rs)
        out.free_choice = rs.is_wf_net and is_free_choice(closed)
        if out.free_choice:
            try:
                free_choice_soundness(reduced, closed, rs.source, out)
            except SolverUnsure:
                out.sound, out.failed_condition = None, ''  # the solver could not tell: no conclusion
            if chains:
                for c in out.certificates:
                    c.data['collapsed_multiple_instances'] = chains
    if out.sound:
        if not chains:  # the S-invariant of N̄ is one of N: y·M = y·[i], so it bounds every place
            y = list(out.certificates[-1].data['s_invariant'].values())
            _bound_certificate(net, y, start, out, 'the positive S-invariant y of the soundness certificate')
        return out  # sound, so bounded: no other search for a bound or a pump candidate
    if bound:
        bound_or_candidate(net, incidence, start, out)
    return out


def bound_or_candidate(net: PetriNet, incidence: np.ndarray, start: list[int], out: StructuralVerdict) -> None:
    """Add a bound certificate (sub-invariant) or a pump candidate of N to ``out`` (MILP: imports scipy)."""
    _bounded(net, incidence, start, out)
