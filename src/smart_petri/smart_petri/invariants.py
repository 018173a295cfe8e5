"""Semi-positive place invariants (Farkas' algorithm), used to prune the search for pumps.

A P-invariant is a vector y ≥ 0, y ≠ 0 with y·Δt = 0 for every transition t:
y·M is the same in every reachable marking. If M' is reached from M and
M ≤ M', then M' − M = Σ Δt over the firings, so y·(M' − M) = 0 and, y and
M' − M being ≥ 0, M' − M is 0 on the support of y. A place in the support of
some invariant is *covered*: no pump can grow it, and a pump M < M' needs M
and M' to agree on every covered place. A net whose places are all covered
is structurally bounded.

Farkas' algorithm can produce exponentially many rows; it gives up past
``max_rows`` and then reports no covered place (always a safe answer: the
pump search is then just not pruned). Every invariant returned is checked
exactly against the incidence matrix.
"""

from __future__ import annotations

from math import gcd
import time

import numpy as np

#: Rows Farkas' algorithm may hold before it gives up.
MAX_FARKAS_ROWS = 4000


def _combine(a: int, r: dict[int, int], b: int, q: dict[int, int]) -> dict[int, int]:
    out = {k: a * v for k, v in r.items()}
    for k, v in q.items():
        w = out.get(k, 0) + b * v
        if w:
            out[k] = w
        else:
            out.pop(k, None)
    return out


def semi_positive_invariants(incidence: np.ndarray, max_rows: int = MAX_FARKAS_ROWS,
                             seconds: float | None = None) -> list[tuple[int, ...]] | None:
    """Generators of the semi-positive P-invariants of a |T| × |P| incidence matrix; None if it gave up.

    Rows are sparse (dicts), and an index from each transition to the rows that still have a
    non-zero entry for it keeps every step proportional to the rows it combines. It gives up
    past ``max_rows`` rows, or after ``seconds`` (checked once per transition eliminated).
    """
    deadline = None if seconds is None else time.monotonic() + seconds
    n_t, n_p = incidence.shape
    delta: dict[int, dict[int, int]] = {}  # row id -> its remaining Δ entries {transition: value}
    comb: dict[int, dict[int, int]] = {}  # row id -> the combination of places {place: coefficient}
    by_t: list[set[int]] = [set() for _ in range(n_t)]
    cols = incidence.T.tolist()
    for p in range(n_p):
        delta[p] = {j: v for j, v in enumerate(cols[p]) if v}
        comb[p] = {p: 1}
        for j in delta[p]:
            by_t[j].add(p)
    next_id = n_p
    for j in range(n_t):
        if deadline is not None and time.monotonic() > deadline:
            return None
        hit = by_t[j]
        pos = [r for r in hit if delta[r][j] > 0]
        neg = [r for r in hit if delta[r][j] < 0]
        if len(delta) - len(hit) + len(pos) * len(neg) > max_rows:
            return None
        for r in list(hit):  # these rows leave; their combinations replace them
            for k in delta[r]:
                if k != j:
                    by_t[k].discard(r)
        for rp in pos:
            a = delta[rp][j]
            for rn in neg:
                b = -delta[rn][j]
                d = _combine(b, delta[rp], a, delta[rn])
                y = _combine(b, comb[rp], a, comb[rn])
                g = 0
                for v in (*d.values(), *y.values()):
                    g = gcd(g, v)
                if g > 1:
                    d = {k: v // g for k, v in d.items()}
                    y = {k: v // g for k, v in y.items()}
                delta[next_id], comb[next_id] = d, y
                for k in d:
                    by_t[k].add(next_id)
                next_id += 1
        for r in hit:
            del delta[r], comb[r]
        by_t[j] = set()
    invariants = sorted({tuple(y.get(p, 0) for p in range(n_p)) for y in comb.values()})
    if invariants:  # exact check: y·Δt = 0 for every t (object arithmetic when int64 could overflow)
        big = max(abs(v) for y in invariants for v in y) >= 2**31
        ys = np.array(invariants, dtype=object if big else np.int64)
        if (incidence.astype(object if big else np.int64) @ ys.T != 0).any():
            return None
    return invariants


def covered_places(incidence: np.ndarray, max_rows: int = MAX_FARKAS_ROWS, seconds: float | None = None
                   ) -> np.ndarray:
    """Boolean mask of the places in the support of some semi-positive P-invariant (none if Farkas gave up)."""
    n_p = incidence.shape[1]
    mask = np.zeros(n_p, dtype=bool)
    if incidence.shape[0] == 0:
        mask[:] = True  # no transition: every marking is constant
        return mask
    found = semi_positive_invariants(incidence, max_rows, seconds)
    for y in found or []:
        mask |= np.array(y, dtype=np.int64) > 0
    return mask
