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

import numpy as np

#: Rows Farkas' algorithm may hold before it gives up.
MAX_FARKAS_ROWS = 4000


def _normalise(row: list[int]) -> tuple[int, ...]:
    g = 0
    for v in row:
        g = gcd(g, v)
    return tuple(v // g for v in row) if g > 1 else tuple(row)


def semi_positive_invariants(incidence: np.ndarray, max_rows: int = MAX_FARKAS_ROWS) -> list[tuple[int, ...]] | None:
    """Generators of the semi-positive P-invariants of a |T| × |P| incidence matrix; None if it gave up."""
    n_t, n_p = incidence.shape
    cols = incidence.T.tolist()  # per place: its column of Δ (one entry per transition)
    # each row: (the remaining Δ entries, the combination of places as a vector)
    rows: set[tuple[tuple[int, ...], tuple[int, ...]]] = set()
    for p in range(n_p):
        unit = [0] * n_p
        unit[p] = 1
        rows.add((tuple(cols[p]), tuple(unit)))
    for j in range(n_t):
        keep, pos, neg = [], [], []
        for r in rows:
            v = r[0][j]
            (keep if v == 0 else pos if v > 0 else neg).append(r)
        if len(keep) + len(pos) * len(neg) > max_rows:
            return None
        new = set(keep)
        for dp, yp in pos:
            a = dp[j]
            for dn, yn in neg:
                b = -dn[j]
                combo = _normalise([b * x + a * z for x, z in zip(dp + yp, dn + yn, strict=True)])
                new.add((combo[:n_t], combo[n_t:]))
        rows = new
    invariants = sorted(y for _, y in rows)
    for y in invariants:  # exact check: y·Δt = 0 for every t
        if any(sum(c * w for c, w in zip(col, y, strict=True)) for col in incidence.tolist()):
            return None
    return invariants


def covered_places(incidence: np.ndarray, max_rows: int = MAX_FARKAS_ROWS) -> np.ndarray:
    """Boolean mask of the places in the support of some semi-positive P-invariant (none if Farkas gave up)."""
    n_p = incidence.shape[1]
    mask = np.zeros(n_p, dtype=bool)
    if incidence.shape[0] == 0:
        mask[:] = True  # no transition: every marking is constant
        return mask
    found = semi_positive_invariants(incidence, max_rows)
    for y in found or []:
        mask |= np.array(y, dtype=np.int64) > 0
    return mask
