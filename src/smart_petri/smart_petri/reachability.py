"""Reachability graph of a P/T net: breadth first, vectorised per level.

Markings are rows of one compact integer array (uint8 while every count fits
in a byte, widened to uint16, uint32 or int64 as soon as a count needs it), in
:attr:`PetriNet.place_ids` order, found through an open-addressing hash table
of row numbers (:class:`_StateSet`). The hash of a marking is linear in its
token counts (Σ M(p)·w_p mod 2⁶⁴ with fixed random odd w_p), so a successor's
hash is its source's plus the transition's: no row is hashed twice. Equal
hashes are always confirmed on the rows, so a collision costs time, never a
wrong answer.

Wide BFS levels are expanded with numpy, one transition at a time (enabled
rows, then rows + Δt on the columns t changes); narrow levels (< 48 markings:
long sequences, counters) in plain Python with the same hashes, the same
table and the same numbering, because numpy's per-call cost would dominate
there. Edges are stored per source in BFS order (offsets, target, transition).

Unboundedness is decided while exploring (``detect_unbounded``), by
Karp–Miller's criterion: a new marking M' that strictly covers a marking M on
its own BFS-tree path (M < M') proves the net unbounded (the firings from M to
M' can be repeated forever). By König's and Dickson's lemmas every unbounded
net has such a pair on some branch of its BFS tree, and every new marking is
compared with *all* its ancestors that can be smaller, whatever the depth, so
exploration stops at the first level that shows a pump. See
:class:`_PumpFinder` for the exact prunings that keep this cheap.
"""

from __future__ import annotations

from collections.abc import Generator, Mapping
from dataclasses import dataclass
from functools import cached_property
import random
import time

import numpy as np

from .exceptions import NetError
from .invariants import MAX_FARKAS_ROWS, covered_places
from .limits import DEFAULT_MAX_STATES
from .net import Marking, PetriNet

#: BFS levels with fewer markings than this are expanded in plain Python (numpy's per-call cost
#: would dominate on deep, narrow state spaces such as long sequences).
NARROW_LEVEL = 48

#: Pump candidate sets smaller than this are searched in plain Python.
PUMP_SMALL = 16

_MASK = (1 << 64) - 1
_MIX = 0x9E3779B97F4A7C15  # Fibonacci hashing: the table slot is the top bits of h·_MIX
_HASH_SEED = 0x5EED_C0DE
_STORAGE = (np.uint8, np.uint16, np.uint32, np.int64)


@dataclass(frozen=True)
class Pump:
    """Proof of unboundedness: ``sequence`` leads from M⁰ to ``smaller``, then ``repeat`` to ``larger`` > smaller."""

    smaller: Marking
    larger: Marking
    sequence: list[str]
    repeat: list[str]
    growing: list[str]  # places with larger(p) > smaller(p)


def _storage_dtype(top: int) -> np.dtype:
    """The narrowest storage type holding token counts up to ``top``."""
    for dt in _STORAGE:
        if top <= np.iinfo(dt).max:
            return np.dtype(dt)
    raise NetError(f'a place holds {top} tokens, more than 2**63 - 1')


#: Seconds Farkas' algorithm may take for the pump filter (past them nothing is pruned: only slower, never
#: another answer, as the filter is exact).
FARKAS_SECONDS = 0.25


def _linear_hash(values: list[int], weights: list[int]) -> int:
    return sum(v * w for v, w in zip(values, weights, strict=True)) & _MASK


class CompiledNet:
    """The net as arrays: per-transition input places/weights, the change vector Δt = W(t,·) − W(·,t), hashes."""

    def __init__(self, net: PetriNet, farkas_rows: int = MAX_FARKAS_ROWS,
                 farkas_seconds: float | None = FARKAS_SECONDS) -> None:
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
        self.delta_idx = [np.nonzero(self.incidence[j])[0] for j in range(n_t)]
        self.delta_val = [self.incidence[j, self.delta_idx[j]] for j in range(n_t)]
        self.pos = pos
        # plain-Python form for narrow levels
        self.py_pre = [list(zip(self.pre_idx[j].tolist(), self.pre_w[j].tolist(), strict=True)) for j in range(n_t)]
        self.py_delta = [list(zip(self.delta_idx[j].tolist(), self.delta_val[j].tolist(), strict=True))
                         for j in range(n_t)]
        rng = random.Random(_HASH_SEED)
        self.hash_weights = [rng.getrandbits(64) | 1 for _ in range(n_p)]
        inc = self.incidence.tolist()
        self.t_hash_py = [_linear_hash(row, self.hash_weights) for row in inc]
        self.t_hash = np.array(self.t_hash_py, dtype=np.uint64)
        self.t_sum = self.incidence.sum(axis=1) if n_p else np.zeros(n_t, dtype=np.int64)
        #: places in the support of a semi-positive P-invariant: no pump can change them.
        self.covered = covered_places(self.incidence, farkas_rows, farkas_seconds)
        self.key_weights = [w if c else 0 for w, c in zip(self.hash_weights, self.covered.tolist(), strict=True)]
        self.t_key = np.array([_linear_hash(row, self.key_weights) for row in inc], dtype=np.uint64)
        #: a pump needs a transition that adds tokens and a place no invariant covers.
        self.pump_possible = bool(n_t) and bool((self.t_sum > 0).any()) and not bool(self.covered.all())

    def vector(self, marking: Mapping[str, int]) -> np.ndarray:
        """A marking as an int64 vector."""
        return np.array(self.net.marking_vector(marking), dtype=np.int64)

    def hash_of(self, values: list[int]) -> int:
        """The table hash of a marking given as a list of counts in place order."""
        return _linear_hash(values, self.hash_weights)


def _grow(buf: np.ndarray, need: int, fill: int | None = None) -> np.ndarray:
    if need <= len(buf):
        return buf
    size = max(need, 2 * len(buf))
    new = np.empty((size, *buf.shape[1:]), dtype=buf.dtype)
    new[: len(buf)] = buf
    if fill is not None:
        new[len(buf):] = fill
    return new


class _StateSet:
    """Markings as rows of one integer array, indexed by an open-addressing (linear probing) hash table.

    ``table[slot]`` is a row number or -1; the table is kept at most half full.
    Rows are only appended, so a row number is a marking's state number.
    """

    def __init__(self, n_places: int, dtype: np.dtype) -> None:
        self.states = np.empty((1024, n_places), dtype=dtype)
        self.hashes = np.empty(1024, dtype=np.uint64)
        self.count = 0
        self._bits = 11
        self._table = np.full(1 << self._bits, -1, dtype=np.int64)

    @property
    def maxval(self) -> int:
        """Largest token count the storage type holds."""
        return int(np.iinfo(self.states.dtype).max)

    def widen(self, top: int) -> None:
        """Switch to a storage type that holds ``top``."""
        self.states = self.states.astype(_storage_dtype(top))

    def nbytes(self) -> int:
        """Bytes held by the rows, hashes and table."""
        return self.states.nbytes + self.hashes.nbytes + self._table.nbytes

    def _slots(self, h: np.ndarray) -> np.ndarray:
        return ((h * np.uint64(_MIX)) >> np.uint64(64 - self._bits)).astype(np.int64)

    def lookup(self, h: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Row number of each of the given markings, -1 where absent."""
        out = np.full(len(h), -1, dtype=np.int64)
        todo = np.arange(len(h))
        slot = self._slots(h)
        mask = (1 << self._bits) - 1
        while todo.size:
            occ = self._table[slot]
            filled = occ >= 0
            if not filled.all():
                todo, slot, occ = todo[filled], slot[filled], occ[filled]
            if not todo.size:
                break
            found = self.hashes[occ] == h[todo]
            cand = np.nonzero(found)[0]
            if cand.size:
                equal = np.all(self.states[occ[cand]] == rows[todo[cand]], axis=1)
                found[cand[~equal]] = False  # same hash, other marking: keep probing
                out[todo[found]] = occ[found]
            rest = ~found
            todo, slot = todo[rest], (slot[rest] + 1) & mask
        return out

    def add(self, h: np.ndarray, rows: np.ndarray) -> None:
        """Append markings known to be absent and distinct."""
        first = self.count
        self.count += len(h)
        self.states = _grow(self.states, self.count)
        self.hashes = _grow(self.hashes, self.count)
        self.states[first:self.count] = rows
        self.hashes[first:self.count] = h
        if 2 * self.count > len(self._table):
            self._rebuild()
        else:
            self._insert(np.arange(first, self.count))

    def _rebuild(self) -> None:
        while 2 * self.count > (1 << self._bits):
            self._bits += 1
        self._table = np.full(1 << self._bits, -1, dtype=np.int64)
        self._insert(np.arange(self.count))

    def _insert(self, idx: np.ndarray) -> None:
        slot = self._slots(self.hashes[idx])
        mask = (1 << self._bits) - 1
        while idx.size:
            free = np.nonzero(self._table[slot] < 0)[0]
            placed = np.zeros(idx.size, dtype=bool)
            if free.size:
                _, win = np.unique(slot[free], return_index=True)  # one row per free slot
                won = free[win]
                self._table[slot[won]] = idx[won]
                placed[won] = True
            idx, slot = idx[~placed], (slot[~placed] + 1) & mask

    def find_one(self, h: int, row: list[int]) -> int:
        """Row number of one marking (a list of counts), -1 if absent (plain Python)."""
        mask = (1 << self._bits) - 1
        s = ((h * _MIX) & _MASK) >> (64 - self._bits)
        table, hashes = self._table, self.hashes
        while True:
            j = table.item(s)
            if j < 0:
                return -1
            if hashes.item(j) == h and self.states[j].tolist() == row:
                return j
            s = (s + 1) & mask

    def add_one(self, h: int, row: list[int]) -> int:
        """Append one marking known to be absent; its row number."""
        i = self.count
        self.count += 1
        self.states = _grow(self.states, self.count)
        self.hashes = _grow(self.hashes, self.count)
        self.states[i] = row
        self.hashes[i] = h
        if 2 * self.count > len(self._table):
            self._rebuild()
            return i
        mask = (1 << self._bits) - 1
        s = ((h * _MIX) & _MASK) >> (64 - self._bits)
        while self._table.item(s) >= 0:
            s = (s + 1) & mask
        self._table[s] = i
        return i


class ReachabilityGraph:
    """The (possibly partial) reachability graph from M⁰.

    Attributes:
        states: (n × |P|) array, row i = marking i; row 0 = M⁰. Rows are in BFS
            order, so :meth:`path` gives a shortest firing sequence. The dtype is
            the narrowest unsigned type that holds every count seen (uint8 for a
            safe net), int64 past 2³²−1.
        src, trans, dst: edge arrays (marking ``src[k]`` --``transitions[trans[k]]``--> ``dst[k]``),
            sorted by source; ``offsets[i]:offsets[i+1]`` are the edges leaving marking i.
        expanded: markings ``0 .. expanded-1`` have all their successors in the graph.
        depth: BFS levels expanded (every marking within ``depth`` firings of M⁰ is in the
            graph unless ``cap_reached``).
        cap_reached: exploration stopped at ``max_states``.
        pump: set when the net was found unbounded (exploration stopped there).
    """

    def __init__(self, compiled: CompiledNet, store: _StateSet, parent: np.ndarray, parent_t: np.ndarray,
                 offsets: np.ndarray, trans: np.ndarray, dst: np.ndarray, expanded: int, depth: int,
                 cap_reached: bool, pump_pair: tuple[int, int] | None, max_states: int) -> None:
        self.compiled = compiled
        self.net = compiled.net
        self.places = compiled.places
        self.transitions = compiled.transitions
        self._store = store
        self.states = store.states[: store.count]
        self.parent = parent
        self.parent_t = parent_t
        self.offsets = offsets
        self.trans = trans
        self.dst = dst
        self.expanded = expanded
        self.depth = depth
        self.cap_reached = cap_reached
        self.max_states = max_states
        self._pump_pair = pump_pair
        self.pump = self._make_pump() if pump_pair else None
        #: exploration was stopped by a time limit before it ended (``complete`` is then False).
        self.timed_out = False

    @cached_property
    def src(self) -> np.ndarray:
        """Source marking of each edge (computed from :attr:`offsets` on first use)."""
        dtype = np.int32 if len(self.states) < 2**31 else np.int64
        return np.repeat(np.arange(len(self.states), dtype=dtype), np.diff(self.offsets))

    @property
    def complete(self) -> bool:
        """True iff the graph holds every reachable marking and every edge."""
        return not self.cap_reached and self.pump is None and not self.timed_out

    def __len__(self) -> int:
        return len(self.states)

    def marking(self, i: int) -> Marking:
        """Marking number i."""
        row = self.states[i].tolist()
        return Marking({p: v for p, v in zip(self.places, row, strict=True) if v})

    def index(self, marking: Mapping[str, int]) -> int | None:
        """Index of a marking in the graph, or None if it was not reached."""
        vec = list(self.net.marking_vector(marking))
        i = self._store.find_one(self.compiled.hash_of(vec), vec)
        return None if i < 0 or i >= len(self.states) else i

    def path(self, i: int) -> list[str]:
        """A shortest firing sequence (transition ids) from M⁰ to marking i."""
        seq: list[int] = []
        while i > 0:
            seq.append(int(self.parent_t[i]))
            i = int(self.parent[i])
        return [self.transitions[t] for t in reversed(seq)]

    def out_degree(self) -> np.ndarray:
        """Number of edges leaving each marking."""
        return np.diff(self.offsets)

    def dead_markings(self) -> list[int]:
        """Indices of expanded markings with no successor (in BFS order)."""
        return [int(i) for i in np.nonzero(self.out_degree()[: self.expanded] == 0)[0]]

    def fired(self) -> set[str]:
        """Transitions that label some edge."""
        return {self.transitions[int(t)] for t in np.unique(self.trans)}

    def place_bounds(self) -> dict[str, int]:
        """Largest token count of each place over the markings explored."""
        top = self.states.max(axis=0) if len(self.states) else np.zeros(len(self.places), dtype=np.int64)
        return {p: int(top[k]) for k, p in enumerate(self.places)}

    def bytes_per_marking(self) -> float:
        """Bytes held by the graph's arrays (markings, hashes, table, tree, edges) per marking."""
        held = (self._store.nbytes() + self.parent.nbytes + self.parent_t.nbytes + self.offsets.nbytes
                + self.trans.nbytes + self.dst.nbytes)
        return held / max(1, len(self.states))

    def _make_pump(self) -> Pump:
        lo, hi = self._pump_pair
        hi_path = self.path(hi)
        lo_path = self.path(lo)
        small, large = self.marking(lo), self.marking(hi)
        growing = [p for p in self.places if large[p] > small[p]]
        return Pump(small, large, lo_path, hi_path[len(lo_path):], growing)


class _PumpFinder:
    """Finds, for new markings M', an ancestor M on the BFS-tree path with M < M' (Karp–Miller's criterion).

    Every ancestor is searched, whatever the depth; exact filters make that cheap:

    - nothing is searched when no transition adds tokens (every row of C sums
      to ≤ 0) or when every place is covered by a semi-positive P-invariant
      (structurally bounded, :mod:`.invariants`);
    - M ≤ M' with M' reachable from M needs M = M' on every covered place, so
      only ancestors with the same *key* (a hash of the covered part; 0 when no
      place is covered) can be smaller, and M < M' needs total(M) < total(M').
      So the ancestors sought are those whose pair (key, total), ordered
      lexicographically, lies in [(key', 0), (key', total')). Each marking keeps
      pointers to its nearest ancestor with a smaller pair and to its nearest
      ancestor with a larger pair. Walking up, an ancestor above the range is
      left by its smaller-pair pointer (everything skipped is at least as large,
      so above the range too), one below the range by its larger-pair pointer;
      only ancestors in the range are compared row by row.
    """

    def __init__(self, cn: CompiledNet, m0: list[int]) -> None:
        self.cn = cn
        self.total = np.zeros(1024, dtype=np.int64)
        self.key = np.zeros(1024, dtype=np.uint64)
        self.down = np.full(1024, -1, dtype=np.int64)  # nearest ancestor with a smaller (key, total)
        self.up = np.full(1024, -1, dtype=np.int64)  # nearest ancestor with a larger (key, total)
        self.total[0] = sum(m0)
        self.key[0] = _linear_hash(m0, cn.key_weights)

    def add(self, states: np.ndarray, parent: np.ndarray, parent_t: np.ndarray, lo: int,
            hi: int) -> tuple[int, int] | None:
        """Record markings lo..hi-1 (their tree edges already set); a pump (ancestor, marking) if one shows."""
        self.total = _grow(self.total, hi)
        self.key = _grow(self.key, hi)
        self.down = _grow(self.down, hi, -1)
        self.up = _grow(self.up, hi, -1)
        par = parent[lo:hi].astype(np.int64)
        tr = parent_t[lo:hi]
        tc = self.total[par] + self.cn.t_sum[tr]
        kc = self.key[par] + self.cn.t_key[tr]
        self.total[lo:hi] = tc
        self.key[lo:hi] = kc
        self.down[lo:hi] = self._pointer(par, kc, tc, self.down, smaller=True)
        self.up[lo:hi] = self._pointer(par, kc, tc, self.up, smaller=False)
        cand = np.arange(lo, hi)
        if cand.size < PUMP_SMALL:
            return self._walk_python(states, parent, cand.tolist())
        return self._walk_numpy(states, parent, cand)

    def _pointer(self, a: np.ndarray, kc: np.ndarray, tc: np.ndarray, jump: np.ndarray,
                 smaller: bool) -> np.ndarray:
        """From ancestors a, the nearest ancestor-or-self with (key, total) < (kc, tc) (> if not smaller)."""
        a = a.copy()
        while True:
            live = np.nonzero(a >= 0)[0]
            ka, ta, k, t = self.key[a[live]], self.total[a[live]], kc[live], tc[live]
            if smaller:
                bad = (ka > k) | ((ka == k) & (ta >= t))
            else:
                bad = (ka < k) | ((ka == k) & (ta <= t))
            bad = live[bad]
            if not bad.size:
                return a
            a[bad] = jump[a[bad]]

    def _settle(self, a: np.ndarray, kc: np.ndarray, tc: np.ndarray) -> np.ndarray:
        """Move each a up to the nearest ancestor-or-self in its range [(kc, 0), (kc, tc))."""
        a = a.copy()
        while True:
            live = np.nonzero(a >= 0)[0]
            ka, ta, k = self.key[a[live]], self.total[a[live]], kc[live]
            high = live[(ka > k) | ((ka == k) & (ta >= tc[live]))]
            low = live[ka < k]
            if not high.size and not low.size:
                return a
            a[high] = self.down[a[high]]
            a[low] = self.up[a[low]]

    def _walk_numpy(self, states: np.ndarray, parent: np.ndarray, cand: np.ndarray) -> tuple[int, int] | None:
        kc, tc = self.key[cand], self.total[cand]
        a = self._settle(parent[cand].astype(np.int64), kc, tc)
        best: tuple[int, int] | None = None
        while cand.size:
            live = a >= 0
            if best is not None:
                live &= cand < best[1]
            if not live.all():
                cand, a, kc, tc = cand[live], a[live], kc[live], tc[live]
                if not cand.size:
                    break
            le = np.all(states[a] <= states[cand], axis=1)  # a is in range: same key, smaller total
            if le.any():
                k = int(np.argmax(le))  # the first hit in this round has the smallest marking number
                if best is None or cand[k] < best[1]:
                    best = (int(a[k]), int(cand[k]))
            a = self._settle(parent[a].astype(np.int64), kc, tc)
        return best

    def _walk_python(self, states: np.ndarray, parent: np.ndarray, cand: list[int]) -> tuple[int, int] | None:
        total, key, down, up = self.total, self.key, self.down, self.up
        for c in cand:
            t_c, k_c = total.item(c), key.item(c)
            row = None
            a = parent.item(c)
            while a >= 0:
                k_a = key.item(a)
                if k_a > k_c or (k_a == k_c and total.item(a) >= t_c):
                    a = down.item(a)
                elif k_a < k_c:
                    a = up.item(a)
                else:
                    if row is None:
                        row = states[c]
                    if bool(np.all(states[a] <= row)):
                        return a, c
                    a = parent.item(a)
        return None


#: Sources expanded at once in a wide level (bounds the temporary memory).
WIDE_CHUNK = 1 << 14

#: Rows compared at once when checking hash groups (bounds the temporary memory).
_CHUNK = 1 << 16


def _rows_equal(rows: np.ndarray, other: np.ndarray) -> bool:
    """True iff rows[k] == rows[other[k]] for every k (compared chunk by chunk)."""
    for a in range(0, len(rows), _CHUNK):
        b = a + _CHUNK
        if not np.array_equal(rows[a:b], rows[other[a:b]]):
            return False
    return True


class _Explorer:
    """State of one breadth-first exploration (see :func:`reachability_graph`)."""

    def __init__(self, cn: CompiledNet, m0: list[int], max_states: int, detect_unbounded: bool) -> None:
        self.cn = cn
        self.max_states = max_states
        self.store = _StateSet(len(cn.places), _storage_dtype(max(m0, default=0)))
        self.store.add_one(cn.hash_of(m0), m0)
        self._t_dtype = np.int16 if len(cn.transitions) < 2**15 else np.int32
        self._s_dtype = np.int32 if max_states < 2**31 else np.int64
        self.parent = np.full(1024, -1, dtype=self._s_dtype)
        self.parent_t = np.full(1024, -1, dtype=self._t_dtype)
        self.pumps = _PumpFinder(cn, m0) if detect_unbounded and cn.pump_possible else None
        self.counts: list[np.ndarray] = []  # out-degree of each expanded marking, level by level
        self.trans: list[np.ndarray] = []
        self.dsts: list[np.ndarray] = []
        self.cap_reached = False
        self.pump: tuple[int, int] | None = None
        self.expanded = 0
        self.depth = 0
        self.chunk = WIDE_CHUNK
        self.lost_from: int | None = None  # first marking whose successors the cap cut off
        self.finished = False  # steps() ran to its end (complete, cap or pump)

    def _record(self, lo: int, hi: int, counts: np.ndarray, tr: np.ndarray, dst: np.ndarray, lost: bool) -> None:
        # markings from the first chunk that lost successors (the cap) on are not fully expanded, whatever
        # chunks follow (a later chunk may lose none: its successors were all known already)
        if lost and self.lost_from is None:
            self.lost_from = lo
        self.expanded = hi if self.lost_from is None else self.lost_from
        self.counts.append(counts.astype(np.int64, copy=False))
        self.trans.append(tr.astype(self._t_dtype))
        self.dsts.append(dst.astype(self._s_dtype))

    def _tree(self, first: int, src: np.ndarray, tr: np.ndarray) -> None:
        """Tree edges of the markings first..count-1, and the pump check on them."""
        hi = self.store.count
        self.parent = _grow(self.parent, hi, -1)
        self.parent_t = _grow(self.parent_t, hi, -1)
        self.parent[first:hi] = src
        self.parent_t[first:hi] = tr
        if self.pumps is not None and hi > first and self.pump is None:
            self.pump = self.pumps.add(self.store.states, self.parent, self.parent_t, first, hi)

    def wide_level(self, lo: int, hi: int) -> None:
        """Expand markings lo..hi-1 with numpy, :data:`WIDE_CHUNK` sources at a time (bounds the temporaries).

        Chunks go in source order, so the numbering is the one of the whole level at once.
        """
        for _ in self.wide_steps(lo, hi):
            pass

    def wide_steps(self, lo: int, hi: int) -> Generator[None, None, None]:
        """:meth:`wide_level`, yielding after each chunk of ``self.chunk`` sources."""
        for a in range(lo, hi, self.chunk):
            self._wide_chunk(a, min(hi, a + self.chunk))
            if a + self.chunk < hi:
                yield

    def _wide_chunk(self, lo: int, hi: int) -> None:
        cn, store = self.cn, self.store
        frontier = store.states[lo:hi]
        fh = store.hashes[lo:hi]
        parts, part_src, part_t, part_h = [], [], [], []
        for j in range(len(cn.transitions)):
            idx = cn.pre_idx[j]
            if idx.size:
                ok = np.nonzero(np.all(frontier[:, idx] >= cn.pre_w[j], axis=1))[0]
            else:
                ok = np.arange(hi - lo)
            if not ok.size:
                continue
            rows = frontier[ok]
            cols = cn.delta_idx[j]
            if cols.size:
                vals = rows[:, cols].astype(np.int64) + cn.delta_val[j]
                top = int(vals.max())
                if top > store.maxval:
                    store.widen(top)
                if rows.dtype != store.states.dtype:
                    rows = rows.astype(store.states.dtype)
                rows[:, cols] = vals
            parts.append(rows)
            part_src.append(ok)
            part_t.append(np.full(ok.size, j, dtype=np.int64))
            part_h.append(fh[ok] + cn.t_hash[j])
        if not parts:
            self._record(lo, hi, np.zeros(hi - lo, dtype=np.int64), np.zeros(0), np.zeros(0), False)
            return
        src = np.concatenate(part_src)
        # successors in (source, transition) order, as the narrow path produces them; the rows are not
        # moved, only their positions (perm) are sorted
        perm = np.argsort(src, kind='stable')
        src = src[perm]
        tr = np.concatenate(part_t)[perm]
        succ = np.concatenate(parts).astype(store.states.dtype, copy=False)
        h = np.concatenate(part_h)[perm]
        del parts, part_src, part_t, part_h
        _, first, inverse = np.unique(h, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        rep_of = np.empty(len(perm), dtype=np.int64)
        rep_of[perm] = perm[first[inverse]]  # row of the first successor with the same hash
        if not _rows_equal(succ, rep_of):
            # two different successors with the same 64-bit hash: this level goes the exact slow way
            self.narrow_level(lo, hi)
            return
        order = np.argsort(first, kind='stable')  # first-appearance order: deterministic numbering
        reps = first[order]
        ids = store.lookup(h[reps], succ[perm[reps]])
        new = np.nonzero(ids < 0)[0]
        lost = False
        room = self.max_states - store.count
        if new.size > room:
            self.cap_reached = lost = True
            new = new[:room]
        start = store.count
        if new.size:
            store.add(h[reps[new]], succ[perm[reps[new]]])
            ids[new] = np.arange(start, store.count)
        tree_src, tree_t = src[reps[new]] + lo, tr[reps[new]]
        rank = np.empty(len(order), dtype=np.int64)
        rank[order] = np.arange(len(order))
        dst = ids[rank[inverse]]
        if lost:
            keep = dst >= 0
            src, tr, dst = src[keep], tr[keep], dst[keep]
        self._record(lo, hi, np.bincount(src, minlength=hi - lo), tr, dst, lost)
        if new.size:
            self._tree(start, tree_src, tree_t)

    def narrow_level(self, lo: int, hi: int) -> None:
        """Expand markings lo..hi-1 in plain Python (same hashes, table and numbering as the wide path)."""
        cn, store = self.cn, self.store
        find, add = store.find_one, store.add_one
        t_hash = cn.t_hash_py
        maxval = store.maxval
        counts = [0] * (hi - lo)
        tr_l: list[int] = []
        dst_l: list[int] = []
        new_src: list[int] = []
        new_tr: list[int] = []
        start = store.count
        lost = False
        rows = store.states[lo:hi].tolist()
        hashes = store.hashes[lo:hi].tolist()
        for i, (row, h) in enumerate(zip(rows, hashes, strict=True)):
            for j, pre in enumerate(cn.py_pre):
                if any(row[k] < w for k, w in pre):
                    continue
                succ = row.copy()
                for k, d in cn.py_delta[j]:
                    succ[k] += d
                hs = (h + t_hash[j]) & _MASK
                target = find(hs, succ)
                if target < 0:
                    if store.count >= self.max_states:
                        self.cap_reached = lost = True
                        continue
                    top = max(succ)
                    if top > maxval:
                        store.widen(top)
                        maxval = store.maxval
                    target = add(hs, succ)
                    new_src.append(lo + i)
                    new_tr.append(j)
                counts[i] += 1
                tr_l.append(j)
                dst_l.append(target)
        self._record(lo, hi, np.array(counts, dtype=np.int64), np.array(tr_l, dtype=np.int64),
                     np.array(dst_l, dtype=np.int64), lost)
        if new_src:
            self._tree(start, np.array(new_src, dtype=np.int64), np.array(new_tr, dtype=np.int64))

    def run(self) -> None:
        """Explore to the end (every reachable marking, the cap, or a pump)."""
        for _ in self.steps():
            pass

    def steps(self) -> Generator[None, None, None]:
        """The exploration, yielding after every level and every chunk of a wide level (for time-slicing)."""
        lo, hi = 0, 1  # the current BFS level is markings lo..hi-1
        while lo < hi:
            if hi - lo < NARROW_LEVEL:
                self.narrow_level(lo, hi)
            else:
                yield from self.wide_steps(lo, hi)
            self.depth += 1
            lo, hi = hi, self.store.count
            if self.cap_reached or self.pump is not None:
                break
            yield
        self.finished = True

    def graph(self) -> ReachabilityGraph:
        n = self.store.count
        counts = np.zeros(n, dtype=np.int64)
        if self.counts:
            done = np.concatenate(self.counts)
            counts[: len(done)] = done
        offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        trans = np.concatenate(self.trans) if self.trans else np.zeros(0, dtype=self._t_dtype)
        dst = np.concatenate(self.dsts) if self.dsts else np.zeros(0, dtype=self._s_dtype)
        self.counts, self.trans, self.dsts = [], [], []
        rg = ReachabilityGraph(self.cn, self.store, self.parent[:n], self.parent_t[:n], offsets, trans, dst,
                               self.expanded, self.depth, self.cap_reached, self.pump, self.max_states)
        rg.timed_out = not self.finished
        return rg


def reachability_graph(net: PetriNet, marking: Mapping[str, int] | None = None, *,
                       max_states: int = DEFAULT_MAX_STATES, detect_unbounded: bool = True,
                       compiled: CompiledNet | None = None, deadline: float | None = None) -> ReachabilityGraph:
    """Explore the markings reachable from ``marking`` (default M⁰), breadth first.

    Stops when every reachable marking is found, when ``max_states`` markings
    are stored (``cap_reached``), with ``detect_unbounded`` when a pump
    proves the net unbounded (``pump``), or when ``time.monotonic()`` passes
    ``deadline`` (``timed_out``; checked after every level and chunk).
    """
    ex = explorer(net, marking, max_states=max_states, detect_unbounded=detect_unbounded, compiled=compiled)
    if deadline is None:
        ex.run()
    else:
        for _ in ex.steps():
            if time.monotonic() > deadline:
                break
    return ex.graph()


def explorer(net: PetriNet, marking: Mapping[str, int] | None = None, *, max_states: int = DEFAULT_MAX_STATES,
             detect_unbounded: bool = True, compiled: CompiledNet | None = None) -> _Explorer:
    """A breadth-first exploration not started yet: ``steps()`` runs it piecewise, ``graph()`` gives the result."""
    if max_states < 1:
        raise NetError(f'max_states must be >= 1, got {max_states}')
    cn = compiled or CompiledNet(net)
    m0 = [int(v) for v in cn.vector(net.initial_marking() if marking is None else marking)]
    return _Explorer(cn, m0, max_states, detect_unbounded)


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
    preds = src[np.argsort(dst, kind='stable')]  # sources grouped by target
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(dst, minlength=n), out=start[1:])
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
