"""Depth-first searches of the state space, in plain Python, one marking at a time.

Breadth-first search (:mod:`.reachability`) has to exhaust the interleavings
of every concurrent branch before it reaches the depth where a pump closes
or a token arrives where it should not. A depth-first search reaches depth d
after d firings, so along one path it finds

- an **improper completion**: a marking M ≥ [o] with M ≠ [o];
- a **deadlock**: a dead marking other than the final one;
- a **pump**: a new marking M' that strictly covers a marking M on the
  current path (Karp–Miller's criterion: the firings from M to M' can be
  repeated forever). The DFS tree is a spanning tree of the reachable
  markings; in an unbounded net it is infinite and finitely branching, so it
  has an infinite path of distinct markings, and by Dickson's lemma two of
  them are ordered: the check on the current path is complete in the limit,
  whatever the order of the successors;
- a **livelock**: a bottom strongly connected component (Tarjan's algorithm,
  run during the same search) other than {[o]}: from its markings [o] can
  never be reached.

The order of the successors is a parameter: transitions closest to the sink
first (runs to completion: improper completions and deadlocks show after
about as many firings as the longest path through the net), or the support
of an LP pump candidate first (:func:`.structural.pump_candidate`: the
search goes round the loop that may pump). With ``stubborn`` only the enabled
transitions of a stubborn set are fired (see :mod:`.stubborn`): that keeps
every deadlock but not livelocks or dead transitions, so such a search
reports deadlocks, improper completions and pumps only, and a finished
reduced search proves nothing but the absence of deadlocks.

Enabledness is kept incrementally as a bit mask over the transitions
renumbered in priority order: firing t only rechecks the transitions that
consume from a place t changes.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Generator
from dataclasses import dataclass, field

from .reachability import CompiledNet

#: Markings visited between two yields to the scheduler.
YIELD_EVERY = 256

#: Markings a depth-first search may store (each is a Python tuple: ~100-300 bytes).
DFS_MAX_STATES = 400_000


@dataclass
class Found:
    """Outcome of a search. ``sequence`` (transition numbers of the compiled net) leads from the start to ``marking``.

    ``kind``: 'improper', 'deadlock', 'pump' (``repeat`` leads from ``marking`` to
    ``larger``), 'livelock' (``component`` markings, none of them final, none
    with a way out), 'complete' (every reachable marking visited, none of the
    above; ``fired`` the transitions that fired), 'no_deadlock' (a finished
    reduced search), 'cap' (stopped at the state limit).
    """

    kind: str
    marking: tuple[int, ...] = ()
    sequence: list[int] = field(default_factory=list)
    repeat: list[int] = field(default_factory=list)
    larger: tuple[int, ...] = ()
    component: int = 0
    fired: set[int] = field(default_factory=set)
    explored: int = 0
    procedure: str = ''


def sink_distance(cn: CompiledNet, sink: int | None) -> list[int]:
    """Arcs from each transition to the sink place in the net graph (a large number when there is no path)."""
    n_t = len(cn.transitions)
    far = 4 * (n_t + len(cn.places)) + 1
    dist = [far] * n_t
    if sink is None:
        return dist
    producers: list[list[int]] = [[] for _ in cn.places]
    for t in range(n_t):
        for k in cn.post[t].nonzero()[0].tolist():
            producers[k].append(t)
    seen_p = {sink: 0}
    todo = deque([sink])
    while todo:
        p = todo.popleft()
        for t in producers[p]:
            if dist[t] == far:
                dist[t] = seen_p[p] + 1
                for k, _ in cn.py_pre[t]:
                    if k not in seen_p:
                        seen_p[k] = dist[t] + 1
                        todo.append(k)
    return dist


def priority_order(cn: CompiledNet, sink: int | None, candidate: list[int] | None = None) -> list[int]:
    """Transitions in the order a search tries them: the candidate's support first, then nearest the sink."""
    dist = sink_distance(cn, sink)
    cand = candidate or [0] * len(dist)
    return sorted(range(len(dist)), key=lambda t: (0 if cand[t] > 0 else 1, dist[t], t))


class DepthFirst:
    """One depth-first search (see the module docstring); :meth:`run` is a generator that yields now and then."""

    def __init__(self, cn: CompiledNet, start: list[int], final: list[int] | None, order: list[int], *,
                 sink: int | None, pumps: bool, stubborn: bool = False, max_states: int = DFS_MAX_STATES,
                 name: str = 'dfs') -> None:
        self.cn = cn
        self.order = order  # position j in the masks is transition order[j]
        self.pre = [cn.py_pre[t] for t in order]
        self.delta = [cn.py_delta[t] for t in order]
        self.t_sum = [int(cn.t_sum[t]) for t in order]
        self.t_key = [int(cn.t_key[t]) for t in order]
        self.key_weights = [int(w) for w in cn.key_weights]
        self.start = tuple(start)
        self.final = tuple(final) if final is not None else None
        self.sink = sink
        self.pumps = pumps
        self.stubborn = stubborn
        self.max_states = max_states
        self.name = name
        self.affected = self._affected()
        self.explored = 0
        self._fired = 0
        #: set to False once the net is known bounded (the path bookkeeping goes on, the comparisons stop)
        self.check_pumps = pumps
        if stubborn:
            self._consumers, self._producers = self._neighbours()

    def _affected(self) -> list[int]:
        """For each position j, the mask of positions whose enabledness firing j may change."""
        by_place: dict[int, int] = {}
        for j, pre in enumerate(self.pre):
            for k, _ in pre:
                by_place[k] = by_place.get(k, 0) | (1 << j)
        return [sum_masks(by_place.get(k, 0) for k, _ in delta) for delta in self.delta]

    def _neighbours(self) -> tuple[list[list[int]], list[list[int]]]:
        n_p = len(self.cn.places)
        consumers: list[list[int]] = [[] for _ in range(n_p)]
        producers: list[list[int]] = [[] for _ in range(n_p)]
        for j, pre in enumerate(self.pre):
            for k, _ in pre:
                consumers[k].append(j)
        for j, delta in enumerate(self.delta):
            for k, d in delta:
                if d > 0:
                    producers[k].append(j)
        return consumers, producers

    def _enabled(self, row: tuple[int, ...], mask: int, candidates: int) -> int:
        """``mask`` with the positions of ``candidates`` rechecked in ``row``."""
        mask &= ~candidates
        pre = self.pre
        while candidates:
            low = candidates & -candidates
            j = low.bit_length() - 1
            candidates ^= low
            for k, w in pre[j]:
                if row[k] < w:
                    break
            else:
                mask |= low
        return mask

    def _stubborn_mask(self, row: tuple[int, ...], enabled: int) -> int:
        """The enabled members of a stubborn set grown from the first enabled position (D1, D2 closure)."""
        first = (enabled & -enabled).bit_length() - 1
        inside = 1 << first
        todo = [first]
        pre = self.pre
        while todo:
            j = todo.pop()
            short = next((k for k, w in pre[j] if row[k] < w), None)
            more = [u for k, _ in pre[j] for u in self._consumers[k]] if short is None else self._producers[short]
            for u in more:
                bit = 1 << u
                if not inside & bit:
                    inside |= bit
                    todo.append(u)
        return enabled & inside

    def _pump(self, succ: tuple[int, ...], key: int, total: int) -> int:
        """Depth of a marking on the current path strictly covered by ``succ``, or -1."""
        for d in self._by_key.get(key, ()):
            if self._ftotal[d] < total and all(succ[k] >= v for k, v in self._fsparse[d]):
                return d  # M ≤ M' on M's marked places, and a smaller total: M < M'
        return -1

    def _path(self) -> list[int]:
        return [self.order[j] for j in self._path_t]

    def _push(self, row: tuple[int, ...], mask: int, key: int, total: int) -> Found | None:
        """Visit a new marking: number it, check it, and put it on the path."""
        v = len(self._rows)
        self._rows.append(row)
        self._index[row] = v
        self._low.append(v)
        self._exits.append(0)
        self._on.append(1)
        self._tarjan.append(v)
        self.explored = v + 1
        sink = self.sink
        if sink is not None and row[sink] >= 1 and sum(row) > 1:
            return Found('improper', row, self._path())
        if not mask and row != self.final:
            return Found('deadlock', row, self._path())
        todo = self._stubborn_mask(row, mask) if self.stubborn and mask else mask
        depth = len(self._frames)
        self._frames.append([v, todo])
        self._ftotal.append(total)
        self._fkey.append(key)
        self._fmask.append(mask)
        if self.pumps:
            self._by_key.setdefault(key, []).append(depth)
            self._fsparse.append([(k, v) for k, v in enumerate(row) if v])
        return None

    def _pop_frame(self) -> Found | None:
        """Leave the top marking of the path; close its strongly connected component if it is a root."""
        v = self._frames[-1][0]
        found = None
        if not self.stubborn and self._low[v] == v:
            found = self._close(v)
        self._frames.pop()
        self._ftotal.pop()
        key = self._fkey.pop()
        self._fmask.pop()
        if self.pumps:
            self._by_key[key].pop()
            self._fsparse.pop()
        if self._path_t:
            self._path_t.pop()
        if self._frames and not self.stubborn:
            u = self._frames[-1][0]
            if self._on[v]:
                self._low[u] = min(self._low[u], self._low[v])
            else:
                self._exits[u] = 1
        return found

    def _close(self, v: int) -> Found | None:
        """Pop the component rooted at v from Tarjan's stack; a bottom one other than {[o]} is a livelock."""
        members = []
        while True:
            w = self._tarjan.pop()
            self._on[w] = 0
            members.append(w)
            if w == v:
                break
        if any(self._exits[w] for w in members):
            return None
        if len(members) == 1 and self._rows[v] == self.final:
            return None
        if len(members) == 1 and not self._fmask[-1]:
            return None  # a deadlock: reported when it was visited
        return Found('livelock', self._rows[v], self._path(), component=len(members))

    def _fire(self, v: int, j: int) -> tuple[int, ...]:
        succ = list(self._rows[v])
        for k, d in self.delta[j]:
            succ[k] += d
        return tuple(succ)

    def _initial(self) -> Found | None:
        self._rows: list[tuple[int, ...]] = []
        self._index: dict[tuple[int, ...], int] = {}
        self._low: list[int] = []
        self._exits = bytearray()
        self._on = bytearray()
        self._tarjan: list[int] = []
        self._frames: list[list[int]] = []
        self._ftotal: list[int] = []
        self._fkey: list[int] = []
        self._fmask: list[int] = []
        self._by_key: dict[int, list[int]] = {}
        self._fsparse: list[list[tuple[int, int]]] = []  # marked places of each marking on the path
        self._path_t: list[int] = []
        self._fired = 0
        everything = (1 << len(self.order)) - 1
        mask = self._enabled(self.start, 0, everything)
        key = sum(a * b for a, b in zip(self.start, self.key_weights, strict=True)) & ((1 << 64) - 1)
        return self._push(self.start, mask, key, sum(self.start))

    def _step(self) -> Found | None:
        """One edge of the search, or leaving the top marking when its successors are done."""
        frame = self._frames[-1]
        todo = frame[1]
        if not todo:
            return self._pop_frame()
        low = todo & -todo
        frame[1] = todo ^ low
        j = low.bit_length() - 1
        self._fired |= low
        v = frame[0]
        succ = self._fire(v, j)
        w = self._index.get(succ)
        if w is not None:
            if self._on[w]:
                if w < self._low[v]:
                    self._low[v] = w
            else:
                self._exits[v] = 1
            return None
        key = (self._fkey[-1] + self.t_key[j]) & ((1 << 64) - 1)
        total = self._ftotal[-1] + self.t_sum[j]
        self._path_t.append(j)
        if self.pumps and self.check_pumps:
            d = self._pump(succ, key, total)
            if d >= 0:
                path = self._path()
                return Found('pump', self._rows[self._frames[d][0]], path[:d], path[d:], succ)
        if len(self._rows) >= self.max_states:
            return Found('cap')
        mask = self._enabled(succ, self._fmask[-1], self.affected[j])
        return self._push(succ, mask, key, total)

    def fired_transitions(self) -> set[int]:
        """Transitions (numbers of the compiled net) fired so far."""
        return {self.order[j] for j in range(len(self.order)) if self._fired >> j & 1}

    def run(self) -> Generator[None, None, Found]:
        """The search; yields every :data:`YIELD_EVERY` markings, returns what it found."""
        found = self._initial()
        budget = YIELD_EVERY
        while found is None and self._frames:
            found = self._step()
            budget -= 1
            if budget <= 0:
                budget = YIELD_EVERY
                yield
        if found is None:
            found = Found('no_deadlock' if self.stubborn else 'complete', fired=self.fired_transitions())
        found.explored = len(self._rows)
        found.procedure = self.name
        return found


def sum_masks(masks) -> int:
    """Bitwise or of the masks."""
    out = 0
    for m in masks:
        out |= m
    return out
