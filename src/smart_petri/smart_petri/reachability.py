"""Reachability graph of a P/T net: breadth-first, vectorised per level.

Markings are rows of an integer numpy array in :attr:`PetriNet.place_ids`
order; a dict from the row's bytes to its index deduplicates them. Each BFS
level is expanded one transition at a time with numpy (enabled rows, then
``rows + Δt``), so the Python work per level is proportional to the number of
distinct successors, not to |states| × |T|.

Unboundedness is detected while exploring (``detect_unbounded``): a new
marking M' that strictly covers a marking M on its own BFS-tree path
(M < M') proves the net unbounded (the sequence M → M' can be repeated).
By König's and Dickson's lemmas every unbounded net has such a pair on some
BFS-tree branch, so exploration of an unbounded net stops (see
:class:`_PumpFinder` for how the search is pruned and bounded).
"""

from __future__ import annotations

from array import array
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .exceptions import NetError
from .net import Marking, PetriNet

#: Default limit on the number of reachable markings explored.
DEFAULT_MAX_STATES = 1_000_000


@dataclass(frozen=True)
class Pump:
    """Proof of unboundedness: ``sequence`` leads from M⁰ to ``smaller``, then ``repeat`` to ``larger`` > smaller."""

    smaller: Marking
    larger: Marking
    sequence: list[str]
    repeat: list[str]
    growing: list[str]  # places with larger(p) > smaller(p)


class CompiledNet:
    """The net as arrays: per-transition input places/weights and the change vector Δt = W(t,·) − W(·,t)."""

    def __init__(self, net: PetriNet) -> None:
        self.net = net
        self.places = net.place_ids
        self.transitions = net.transition_ids
        pos = {p: i for i, p in enumerate(self.places)}
        n_p, n_t = len(self.places), len(self.transitions)
        self.pre = np.zeros((n_t, n_p), dtype=np.int64)
        self.post = np.zeros((n_t, n_p), dtype=np.int64)
        for j, t in enumerate(self.transitions):
            for p, w in net.preset(t).items():
                self.pre[j, pos[p]] = w
            for p, w in net.postset(t).items():
                self.post[j, pos[p]] = w
        #: incidence matrix C (|T| × |P|): row t is Δt.
        self.incidence = self.post - self.pre
        self.pre_idx = [np.nonzero(self.pre[j])[0] for j in range(n_t)]
        self.pre_w = [self.pre[j, self.pre_idx[j]] for j in range(n_t)]
        self.pos = pos

    def vector(self, marking: Mapping[str, int]) -> np.ndarray:
        """A marking as an int64 vector."""
        return np.array(self.net.marking_vector(marking), dtype=np.int64)


class ReachabilityGraph:
    """The (possibly partial) reachability graph from M⁰.

    Attributes:
        states: (n × |P|) array, row i = marking i; row 0 = M⁰. Rows are in BFS
            order, so :meth:`path` gives a shortest firing sequence.
        src, trans, dst: edge arrays (marking ``src[k]`` --``transitions[trans[k]]``--> ``dst[k]``).
        expanded: markings ``0 .. expanded-1`` have all their successors in the graph.
        cap_reached: exploration stopped at ``max_states``.
        pump: set when the net was found unbounded (exploration stopped there).
    """

    def __init__(self, compiled: CompiledNet, states: np.ndarray, parent: np.ndarray, parent_t: np.ndarray,
                 src: np.ndarray, trans: np.ndarray, dst: np.ndarray, index: dict[bytes, int], expanded: int,
                 cap_reached: bool, pump_pair: tuple[int, int] | None, max_states: int) -> None:
        self.compiled = compiled
        self.net = compiled.net
        self.places = compiled.places
        self.transitions = compiled.transitions
        self.states = states
        self.parent = parent
        self.parent_t = parent_t
        self.src = src
        self.trans = trans
        self.dst = dst
        self._index = index
        self.expanded = expanded
        self.cap_reached = cap_reached
        self.max_states = max_states
        self._pump_pair = pump_pair
        self.pump = self._make_pump() if pump_pair else None

    @property
    def complete(self) -> bool:
        """True iff the graph holds every reachable marking and every edge."""
        return not self.cap_reached and self.pump is None

    def __len__(self) -> int:
        return len(self.states)

    def marking(self, i: int) -> Marking:
        """Marking number i."""
        row = self.states[i]
        return Marking({p: int(row[k]) for k, p in enumerate(self.places) if row[k]})

    def index(self, marking: Mapping[str, int]) -> int | None:
        """Index of a marking in the graph, or None if it was not reached."""
        vec = np.array(self.net.marking_vector(marking), dtype=self.states.dtype)
        return self._index.get(vec.tobytes())

    def path(self, i: int) -> list[str]:
        """A shortest firing sequence (transition ids) from M⁰ to marking i."""
        seq: list[int] = []
        while i > 0:
            seq.append(int(self.parent_t[i]))
            i = int(self.parent[i])
        return [self.transitions[t] for t in reversed(seq)]

    def dead_markings(self) -> list[int]:
        """Indices of expanded markings with no successor (in BFS order)."""
        out = np.bincount(self.src, minlength=len(self.states))[: self.expanded]
        return [int(i) for i in np.nonzero(out == 0)[0]]

    def fired(self) -> set[str]:
        """Transitions that label some edge."""
        return {self.transitions[int(t)] for t in np.unique(self.trans)}

    def place_bounds(self) -> dict[str, int]:
        """Largest token count of each place over the markings explored."""
        top = self.states.max(axis=0) if len(self.states) else np.zeros(len(self.places), dtype=np.int64)
        return {p: int(top[k]) for k, p in enumerate(self.places)}

    def _make_pump(self) -> Pump:
        lo, hi = self._pump_pair
        hi_path = self.path(hi)
        lo_path = self.path(lo)
        small, large = self.marking(lo), self.marking(hi)
        growing = [p for p in self.places if large[p] > small[p]]
        return Pump(small, large, lo_path, hi_path[len(lo_path):], growing)


def _grow(buf: np.ndarray, need: int) -> np.ndarray:
    if need <= len(buf):
        return buf
    size = max(need, 2 * len(buf))
    new = np.empty((size, *buf.shape[1:]), dtype=buf.dtype)
    new[: len(buf)] = buf
    return new


#: Ancestor steps of the unboundedness check done in full; past them only a window is searched.
PUMP_FULL_STEPS = 20_000
#: Ancestors searched per new marking once PUMP_FULL_STEPS are used up.
PUMP_WINDOW = 32
#: Candidate sets smaller than this are searched in plain Python.
PUMP_SMALL = 16


class _PumpFinder:
    """Finds M < M' with M on the BFS-tree path of a new marking M'.

    Two exact prunings: (1) M ≤ M' for an ancestor M implies M' ≥ the
    componentwise minimum of its path, so markings failing that are skipped;
    (2) M < M' needs total(M) < total(M'), so the walk up stops at the first
    ancestor whose path-minimum total is already ≥ total(M'). Nets whose
    transitions never add tokens (every row of C sums to ≤ 0) are bounded by
    M⁰'s total and are not searched at all. To stay linear on deep state
    spaces, after :data:`PUMP_FULL_STEPS` steps only the nearest
    :data:`PUMP_WINDOW` ancestors are searched; a pump with a longer loop is
    then stopped by the state cap (reported as "unknown"), not by this check.
    """

    def __init__(self, incidence: np.ndarray, states: np.ndarray) -> None:
        self.needed = bool(incidence.size) and bool((incidence.sum(axis=1) > 0).any())
        self.total = np.zeros(1024, dtype=np.int64)
        self.path_min = np.zeros(1024, dtype=np.int64)
        self.total[0] = self.path_min[0] = int(states[0].sum())
        self.row_min = np.empty_like(states) if self.needed else states[:0]
        if self.needed:
            self.row_min[0] = states[0]
        self.steps = 0
        self.windowed = False

    def find(self, states: np.ndarray, parent: np.ndarray, lo: int, hi: int) -> tuple[int, int] | None:
        self.total = _grow(self.total, hi)
        self.path_min = _grow(self.path_min, hi)
        par = parent[lo:hi]
        tot = states[lo:hi].sum(axis=1, dtype=np.int64)
        self.total[lo:hi] = tot
        self.path_min[lo:hi] = np.minimum(self.path_min[par], tot)
        if not self.needed:
            return None
        self.row_min = _grow(self.row_min, hi)
        rows = states[lo:hi]
        pmin = self.row_min[par]
        self.row_min[lo:hi] = np.minimum(pmin, rows)
        cand = np.nonzero((tot > self.path_min[par]) & np.all(rows >= pmin, axis=1))[0] + lo
        if cand.size < PUMP_SMALL:
            return self._walk_python(states, parent, cand.tolist())
        return self._walk_numpy(states, parent, cand)

    def _limit(self, depth: int) -> bool:
        self.steps += 1
        if self.steps >= PUMP_FULL_STEPS:
            self.windowed = True
        return self.windowed and depth >= PUMP_WINDOW

    def _walk_python(self, states: np.ndarray, parent: np.ndarray, cand: list[int]) -> tuple[int, int] | None:
        total, path_min = self.total, self.path_min
        for c in cand:
            t_c = int(total[c])
            row = states[c]
            a = int(parent[c])
            depth = 0
            while a >= 0 and path_min[a] < t_c:
                if total[a] < t_c and bool(np.all(row >= states[a])):
                    return a, c
                a = int(parent[a])
                depth += 1
                if self._limit(depth):
                    break
        return None

    def _walk_numpy(self, states: np.ndarray, parent: np.ndarray, cand: np.ndarray) -> tuple[int, int] | None:
        anc = parent[cand]
        depth = 0
        while cand.size:
            keep = (anc >= 0) & (self.path_min[np.maximum(anc, 0)] < self.total[cand])
            if not keep.all():
                cand, anc = cand[keep], anc[keep]
                if not cand.size:
                    break
            rows, arows = states[cand], states[anc]
            hit = np.all(rows >= arows, axis=1) & np.any(rows > arows, axis=1)
            if hit.any():
                k = int(np.argmax(hit))
                return int(anc[k]), int(cand[k])
            anc = parent[anc]
            depth += 1
            if self._limit(depth):
                break
        return None


#: BFS levels with fewer markings than this are expanded in plain Python (numpy's per-call cost
#: would dominate on deep, narrow state spaces such as long sequences).
NARROW_LEVEL = 48


class _Explorer:
    """State of one breadth-first exploration (see :func:`reachability_graph`)."""

    def __init__(self, cn: CompiledNet, m0: np.ndarray, max_states: int, detect_unbounded: bool) -> None:
        self.cn = cn
        self.max_states = max_states
        self.detect = detect_unbounded
        n_p = len(cn.places)
        top_weight = int(cn.post.max()) if cn.post.size else 0
        small = int(m0.max(initial=0)) + top_weight * max_states < 2**31 - 1
        self.dtype = np.int32 if small else np.int64
        self.code = 'i' if small else 'q'  # array.array type code giving the same key bytes
        self.narrow_ok = array(self.code).itemsize == np.dtype(self.dtype).itemsize
        self.states = np.empty((1024, n_p), dtype=self.dtype)
        self.states[0] = m0
        self.parent = np.full(1024, -1, dtype=np.int64)
        self.parent_t = np.full(1024, -1, dtype=np.int64)
        self.index: dict[bytes, int] = {self.states[0].tobytes(): 0}
        self.deltas = cn.incidence.astype(self.dtype)
        self.void = np.dtype((np.void, max(1, n_p) * np.dtype(self.dtype).itemsize))
        # plain-Python form of the net for narrow levels
        self.py_pre = [list(zip(cn.pre_idx[j].tolist(), cn.pre_w[j].tolist(), strict=True))
                       for j in range(len(cn.transitions))]
        self.py_delta = [[(k, int(d)) for k, d in enumerate(cn.incidence[j].tolist()) if d]
                         for j in range(len(cn.transitions))]
        self.pumps = _PumpFinder(cn.incidence, self.states)
        self.srcs: list[np.ndarray] = []
        self.trans: list[np.ndarray] = []
        self.dsts: list[np.ndarray] = []
        self.count = 1
        self.cap_reached = False
        self.pump: tuple[int, int] | None = None
        self.expanded = 0

    def _store(self, rows: np.ndarray, src: np.ndarray, tr: np.ndarray) -> None:
        """Append new markings (already numbered count_before..count-1)."""
        hi = self.count
        first = hi - len(rows)
        self.states = _grow(self.states, hi)
        self.parent = _grow(self.parent, hi)
        self.parent_t = _grow(self.parent_t, hi)
        self.states[first:hi] = rows
        self.parent[first:hi] = src
        self.parent_t[first:hi] = tr
        if self.detect:
            self.pump = self.pumps.find(self.states, self.parent, first, hi)

    def wide_level(self, lo: int, hi: int) -> None:
        """Expand states[lo:hi] with numpy."""
        cn = self.cn
        frontier = self.states[lo:hi]
        parts, part_src, part_t = [], [], []
        for j in range(len(cn.transitions)):
            idx = cn.pre_idx[j]
            if idx.size:
                ok = np.nonzero(np.all(frontier[:, idx] >= cn.pre_w[j], axis=1))[0]
            else:
                ok = np.arange(hi - lo)
            if ok.size:
                parts.append(frontier[ok] + self.deltas[j])
                part_src.append(ok + lo)
                part_t.append(np.full(ok.size, j, dtype=np.int64))
        self.expanded = hi
        if not parts:
            return
        esrc = np.concatenate(part_src)
        # successors in (source, transition) order, as the narrow path produces them
        perm = np.argsort(esrc, kind='stable')
        esrc = esrc[perm]
        etr = np.concatenate(part_t)[perm]
        succ = np.ascontiguousarray(np.concatenate(parts)[perm])
        uniq, first, inverse = np.unique(succ.view(self.void).ravel(), return_index=True, return_inverse=True)
        # keep first-appearance order so the BFS numbering is deterministic
        order = np.argsort(first, kind='stable')
        ufirst = first[order]
        new_u: list[int] = []
        ids: list[int] = []
        get = self.index.get
        for u, key in enumerate(uniq[order].tolist()):
            j = get(key)
            if j is None:
                if self.count >= self.max_states:
                    self.cap_reached = True
                    j = -1
                else:
                    j = self.count
                    self.index[key] = j
                    self.count += 1
                    new_u.append(u)
            ids.append(j)
        rank = np.empty(len(uniq), dtype=np.int64)
        rank[order] = np.arange(len(uniq))
        edst = np.array(ids, dtype=np.int64)[rank[inverse.ravel()]]
        keep = edst >= 0
        if not keep.all():
            esrc, etr, edst = esrc[keep], etr[keep], edst[keep]
            self.expanded = lo  # this level lost successors: only earlier levels are fully expanded
        self.srcs.append(esrc)
        self.trans.append(etr)
        self.dsts.append(edst)
        if new_u:
            pick = ufirst[np.array(new_u, dtype=np.int64)]
            self._store(succ[pick], esrc[pick], etr[pick])

    def narrow_level(self, lo: int, hi: int) -> None:
        """Expand states[lo:hi] in plain Python (same numbering and keys as the wide path)."""
        code = self.code
        get = self.index.get
        src_l: list[int] = []
        tr_l: list[int] = []
        dst_l: list[int] = []
        new_rows: list[list[int]] = []
        new_src: list[int] = []
        new_tr: list[int] = []
        lost = False
        for i, row in enumerate(self.states[lo:hi].tolist(), start=lo):
            for j, pre in enumerate(self.py_pre):
                if any(row[k] < w for k, w in pre):
                    continue
                succ = row.copy()
                for k, d in self.py_delta[j]:
                    succ[k] += d
                key = array(code, succ).tobytes()
                target = get(key)
                if target is None:
                    if self.count >= self.max_states:
                        self.cap_reached = True
                        lost = True
                        continue
                    target = self.count
                    self.index[key] = target
                    self.count += 1
                    new_rows.append(succ)
                    new_src.append(i)
                    new_tr.append(j)
                src_l.append(i)
                tr_l.append(j)
                dst_l.append(target)
        self.expanded = lo if lost else hi
        if src_l:
            self.srcs.append(np.array(src_l, dtype=np.int64))
            self.trans.append(np.array(tr_l, dtype=np.int64))
            self.dsts.append(np.array(dst_l, dtype=np.int64))
        if new_rows:
            self._store(np.array(new_rows, dtype=self.dtype), np.array(new_src, dtype=np.int64),
                        np.array(new_tr, dtype=np.int64))

    def run(self) -> None:
        lo, hi = 0, 1  # the current BFS level is states[lo:hi]
        while lo < hi:
            if self.narrow_ok and hi - lo < NARROW_LEVEL:
                self.narrow_level(lo, hi)
            else:
                self.wide_level(lo, hi)
            lo, hi = hi, self.count
            if self.cap_reached or self.pump is not None:
                break


def reachability_graph(net: PetriNet, marking: Mapping[str, int] | None = None, *,
                       max_states: int = DEFAULT_MAX_STATES, detect_unbounded: bool = True,
                       compiled: CompiledNet | None = None) -> ReachabilityGraph:
    """Explore the markings reachable from ``marking`` (default M⁰), breadth first.

    Stops when every reachable marking is found, when ``max_states`` markings
    are stored (``cap_reached``), or, with ``detect_unbounded``, when a pump
    proves the net unbounded (``pump``).
    """
    if max_states < 1:
        raise NetError(f'max_states must be >= 1, got {max_states}')
    cn = compiled or CompiledNet(net)
    m0 = cn.vector(net.initial_marking() if marking is None else marking)
    ex = _Explorer(cn, m0, max_states, detect_unbounded)
    ex.run()
    n = ex.count
    empty = np.zeros(0, dtype=np.int64)
    return ReachabilityGraph(
        cn, ex.states[:n], ex.parent[:n], ex.parent_t[:n],
        np.concatenate(ex.srcs) if ex.srcs else empty, np.concatenate(ex.trans) if ex.trans else empty,
        np.concatenate(ex.dsts) if ex.dsts else empty, ex.index, ex.expanded, ex.cap_reached, ex.pump, max_states)


def strongly_connected_components(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Component number of each of n nodes (iterative Tarjan; components numbered sinks first)."""
    order = np.argsort(src, kind='stable')
    adj = dst[order].tolist()
    start = np.searchsorted(src[order], np.arange(n + 1)).tolist()
    index = [-1] * n
    low = [0] * n
    on_stack = [False] * n
    comp = [-1] * n
    stack: list[int] = []
    counter = 0
    n_comp = 0
    for root in range(n):
        if index[root] != -1:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack[root] = True
        work = [(root, start[root])]
        while work:
            v, i = work[-1]
            end = start[v + 1]
            descended = False
            while i < end:
                w = adj[i]
                i += 1
                if index[w] == -1:
                    work[-1] = (v, i)
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack[w] = True
                    work.append((w, start[w]))
                    descended = True
                    break
                if on_stack[w] and index[w] < low[v]:
                    low[v] = index[w]
            if descended:
                continue
            work.pop()
            if low[v] == index[v]:
                while True:
                    w = stack.pop()
                    on_stack[w] = False
                    comp[w] = n_comp
                    if w == v:
                        break
                n_comp += 1
            if work:
                u = work[-1][0]
                if low[v] < low[u]:
                    low[u] = low[v]
    return np.array(comp, dtype=np.int64)


def co_reachable(n: int, src: np.ndarray, dst: np.ndarray, targets: list[int]) -> np.ndarray:
    """Boolean mask of the nodes from which some target node can be reached."""
    seen = np.zeros(n, dtype=bool)
    if not targets:
        return seen
    order = np.argsort(dst, kind='stable')
    preds = src[order]
    start = np.searchsorted(dst[order], np.arange(n + 1))
    frontier = np.unique(np.array(targets, dtype=np.int64))
    seen[frontier] = True
    while frontier.size:
        lens = start[frontier + 1] - start[frontier]
        total = int(lens.sum())
        if not total:
            break
        # gather all predecessor ranges at once
        offsets = np.repeat(start[frontier] - np.cumsum(lens) + lens, lens) + np.arange(total)
        cand = np.unique(preds[offsets])
        cand = cand[~seen[cand]]
        seen[cand] = True
        frontier = cand
    return seen
