"""Deadlock search on a stubborn-set reduced state space (partial-order reduction).

Valmari's stubborn sets for P/T nets: in marking M, start from one enabled
transition and close the set under

- D1 (enabled t in the set): every transition that shares an input place
  with t (only those can disable t, or be disabled by it);
- D2 (disabled t in the set): every transition that puts tokens on one place
  p ∈ •t with M(p) < W(p, t) (only those can enable t).

Firing only the enabled transitions of such a set in each marking reaches
every deadlock (dead marking) of the full state space, and every marking it
reaches is reachable. It does **not** preserve the other soundness
conditions (proper completion, option to complete without a deadlock, i.e. a
livelock, dead transitions): a deadlock other than [o] found here is a real
counterexample, but the absence of one proves nothing about soundness. So
:func:`smart_petri.check_soundness` uses it only when the full exploration
stopped at the state cap without any verdict, to still find a deadlock.
"""

from __future__ import annotations

from collections import deque

from .reachability import CompiledNet


def _stubborn(cn: CompiledNet, m: list[int], enabled: list[int], consumers: list[list[int]],
              producers: list[list[int]]) -> list[int]:
    """The enabled transitions of a stubborn set containing enabled[0]."""
    inside = {enabled[0]}
    todo = [enabled[0]]
    while todo:
        t = todo.pop()
        pre = cn.py_pre[t]
        short = next((k for k, w in pre if m[k] < w), None)
        if short is None:  # enabled: everything competing for its input places
            more = [u for k, _ in pre for u in consumers[k]]
        else:  # disabled: everything that can fill one missing place
            more = producers[short]
        for u in more:
            if u not in inside:
                inside.add(u)
                todo.append(u)
    return [t for t in enabled if t in inside]


def reduced_deadlock(cn: CompiledNet, start: list[int], final: list[int] | None,
                     max_states: int) -> tuple[list[int], list[int], int, bool] | None:
    """Breadth-first search of the reduced state space for a dead marking other than ``final``.

    Returns (marking, firing sequence as transition numbers, markings explored, cap reached) for
    the first one found, or None when there is none among the markings explored; the fourth value
    tells whether that search was itself stopped by ``max_states``.
    """
    n_p = len(cn.places)
    consumers: list[list[int]] = [[] for _ in range(n_p)]
    producers: list[list[int]] = [[] for _ in range(n_p)]
    for t, pre in enumerate(cn.py_pre):
        for k, _ in pre:
            consumers[k].append(t)
    for t in range(len(cn.transitions)):
        for k in cn.post[t].nonzero()[0].tolist():
            producers[k].append(t)
    root = tuple(start)
    parent: dict[tuple[int, ...], tuple[tuple[int, ...], int] | None] = {root: None}
    queue = deque([root])
    target = tuple(final) if final is not None else None
    cap = False
    while queue:
        m = queue.popleft()
        row = list(m)
        enabled = [t for t, pre in enumerate(cn.py_pre) if all(row[k] >= w for k, w in pre)]
        if not enabled:
            if m != target:
                seq: list[int] = []
                node = m
                while parent[node] is not None:
                    node, t = parent[node]
                    seq.append(t)
                return row, seq[::-1], len(parent), cap
            continue
        for t in _stubborn(cn, row, enabled, consumers, producers):
            succ = row.copy()
            for k, d in cn.py_delta[t]:
                succ[k] += d
            key = tuple(succ)
            if key in parent:
                continue
            if len(parent) >= max_states:
                cap = True
                continue
            parent[key] = (m, t)
            queue.append(key)
    return None
