"""Random WF-nets built from blocks, with one mutation each: the differential tests' and the bench's nets.

A net is a tree of blocks between an entry and an exit place, grown from a
single task by replacing a random task with a random block until the net
has at least the transitions asked for:

- ``task``: entry → t → exit;
- ``seq``: two blocks one after the other;
- ``xor``: 2–4 exclusive branches from the entry place to the exit place;
- ``and``: a split transition, 2–4 concurrent branches, a join transition;
- ``loop``: a body from the entry to a middle place, then either an exit
  task or a redo block back to the entry;
- ``mi``: multiple instances: a spawn transition puts k = 2–3 tokens on a
  place (arc weight k), each instance runs a sequence of 1–3 tasks, a
  collect transition takes the k results (weight k).

Every such net is a sound WF-net (each block is a sound, properly nested
sub-workflow); without ``mi`` it is also free-choice. One mutation then
breaks it, usually (whether it really did is for the exact search to say):

- ``and_closed_by_xor``: an AND block's join is replaced by one transition
  per branch (an XOR-join): the tokens of the other branches pile up;
- ``xor_closed_by_and``: an XOR block's branches end in places of their own,
  joined by one AND-join transition: it waits for branches never taken;
- ``extra_input_arc`` / ``extra_output_arc``: an arc from a random place to a
  random transition, or the reverse;
- ``extra_transition``: a new transition between two random places;
- ``raised_weight``: a random arc gets weight 2 or 3;
- ``invisible_sync``: an invisible transition synchronising two places of
  two exclusive branches of an XOR block;
- ``removed_arc``: a random arc removed (among those whose removal keeps the
  WF-net structure).

The same seed always gives the same net; nothing in it depends on the
seeds the test suite happens to use.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import random

from .net import PetriNet
from .workflow import check_workflow

#: Block kinds a task can be replaced by, with their weights in the draw.
BLOCKS = (('seq', 4), ('xor', 2), ('and', 3), ('loop', 1), ('mi', 1))

#: The mutations :func:`random_wf_net` applies (None: the sound net itself).
MUTATIONS = ('and_closed_by_xor', 'xor_closed_by_and', 'extra_input_arc', 'extra_output_arc', 'extra_transition',
             'raised_weight', 'invisible_sync', 'removed_arc')


@dataclass
class _Block:
    kind: str
    parts: list[_Block] = field(default_factory=list)
    k: int = 0  # mi: instances

    def transitions(self) -> int:
        own = {'task': 1, 'and': 2, 'loop': 1, 'mi': 2}.get(self.kind, 0)
        return own + sum(p.transitions() for p in self.parts)

    def tasks(self) -> list[tuple[_Block, int]]:
        """(parent, index) of every task part that may be replaced by a block."""
        out = []
        for j, p in enumerate(self.parts):
            if p.kind == 'task' and self.kind != 'mi':
                out.append((self, j))
            else:
                out.extend(p.tasks())
        return out


def _new_block(kind: str, rng: random.Random) -> _Block:
    task = _Block('task')
    if kind == 'seq':
        return _Block('seq', [_Block('task'), _Block('task')])
    if kind in ('xor', 'and'):
        return _Block(kind, [_Block('task') for _ in range(rng.randint(2, 4))])
    if kind == 'loop':
        return _Block('loop', [_Block('task'), _Block('task')])
    return _Block('mi', [task] * rng.randint(1, 3), k=rng.randint(2, 3))


def _grow(rng: random.Random, transitions: int, need: str | None) -> _Block:
    root = _Block('seq', [_Block('task')])
    kinds = [k for k, _ in BLOCKS]
    weights = [w for _, w in BLOCKS]
    if need is not None:
        root.parts[0] = _new_block(need, rng)
    while root.transitions() < transitions:
        _replace_a_task(root, rng, kinds, weights)
    return root


def _replace_a_task(root: _Block, rng: random.Random, kinds: list[str], weights: list[int]) -> None:
    slots = root.tasks()
    if not slots:  # every task is inside a multi-instance block: add one in sequence
        root.parts.append(_Block('task'))
        slots = root.tasks()
    parent, j = rng.choice(slots)
    parent.parts[j] = _new_block(rng.choices(kinds, weights)[0], rng)


@dataclass
class _Spec:
    """The net being emitted: places, transitions, arcs (source, target) → weight, and the block structure."""

    places: list[str] = field(default_factory=list)
    transitions: list[tuple[str, str | None]] = field(default_factory=list)
    arcs: dict[tuple[str, str], int] = field(default_factory=dict)
    ands: list[tuple[str, list[str], str]] = field(default_factory=list)  # (join, branch end places, exit)
    # (entry, [(places, transitions) of each branch], exit)
    xors: list[tuple[str, list[tuple[list[str], list[str]]], str]] = field(default_factory=list)

    def place(self, pid: str | None = None) -> str:
        p = pid or f'p{len(self.places)}'
        self.places.append(p)
        return p

    def transition(self, name: str | None = None) -> str:
        t = f't{len(self.transitions)}'
        self.transitions.append((t, name))
        return t

    def arc(self, a: str, b: str, w: int = 1) -> None:
        self.arcs[(a, b)] = w


def _emit(b: _Block, entry: str, exit_: str, s: _Spec) -> None:
    if b.kind == 'task':
        t = s.transition()
        s.arc(entry, t)
        s.arc(t, exit_)
    elif b.kind == 'seq':
        at = entry
        for j, part in enumerate(b.parts):
            nxt = exit_ if j == len(b.parts) - 1 else s.place()
            _emit(part, at, nxt, s)
            at = nxt
    elif b.kind == 'xor':
        _emit_xor(b, entry, exit_, s)
    elif b.kind == 'and':
        _emit_and(b, entry, exit_, s)
    elif b.kind == 'loop':
        mid = s.place()
        _emit(b.parts[0], entry, mid, s)
        t = s.transition('exit')
        s.arc(mid, t)
        s.arc(t, exit_)
        _emit(b.parts[1], mid, entry, s)
    else:
        _emit_mi(b, entry, exit_, s)


def _emit_xor(b: _Block, entry: str, exit_: str, s: _Spec) -> None:
    branches = []
    for part in b.parts:
        p0, t0 = len(s.places), len(s.transitions)
        _emit(part, entry, exit_, s)
        branches.append((s.places[p0:], [t for t, _ in s.transitions[t0:]]))
    s.xors.append((entry, branches, exit_))


def _emit_and(b: _Block, entry: str, exit_: str, s: _Spec) -> None:
    split = s.transition('split')
    s.arc(entry, split)
    ends = []
    for part in b.parts:
        a, z = s.place(), s.place()
        s.arc(split, a)
        _emit(part, a, z, s)
        ends.append(z)
    join = s.transition('join')
    for z in ends:
        s.arc(z, join)
    s.arc(join, exit_)
    s.ands.append((join, ends, exit_))


def _emit_mi(b: _Block, entry: str, exit_: str, s: _Spec) -> None:
    spawn = s.transition('spawn')
    s.arc(entry, spawn)
    at = s.place()
    s.arc(spawn, at, b.k)
    for _ in b.parts:
        nxt = s.place()
        t = s.transition()
        s.arc(at, t)
        s.arc(t, nxt)
        at = nxt
    collect = s.transition('collect')
    s.arc(at, collect, b.k)
    s.arc(collect, exit_)


# -- mutations ------------------------------------------------------------------------------------


def _and_closed_by_xor(s: _Spec, rng: random.Random) -> bool:
    if not s.ands:
        return False
    join, ends, exit_ = rng.choice(s.ands)
    for z in ends:
        del s.arcs[(z, join)]
        t = s.transition('xor_join')
        s.arc(z, t)
        s.arc(t, exit_)
    del s.arcs[(join, exit_)]
    s.transitions = [(t, n) for t, n in s.transitions if t != join]
    return True


def _xor_closed_by_and(s: _Spec, rng: random.Random) -> bool:
    if not s.xors:
        return False
    _, branches, exit_ = rng.choice(s.xors)
    join = s.transition('and_join')
    for _places, trans in branches:
        end = s.place()
        for t in trans:
            if (t, exit_) in s.arcs:
                del s.arcs[(t, exit_)]
                s.arc(t, end)
        s.arc(end, join)
    s.arc(join, exit_)
    return True


def _extra_arc(s: _Spec, rng: random.Random, into_transition: bool) -> bool:
    for _ in range(50):
        p, (t, _name) = rng.choice(s.places[1:-1] or s.places), rng.choice(s.transitions)
        pair = (p, t) if into_transition else (t, p)
        if pair not in s.arcs and (t, p) not in s.arcs and (p, t) not in s.arcs:
            s.arc(*pair)
            return True
    return False


def _extra_transition(s: _Spec, rng: random.Random) -> bool:
    a, b = rng.choice(s.places[:-1]), rng.choice(s.places[1:])
    t = s.transition('extra')
    s.arc(a, t)
    s.arc(t, b)
    return True


def _raised_weight(s: _Spec, rng: random.Random) -> bool:
    pair = rng.choice(sorted(s.arcs))
    s.arcs[pair] = s.arcs[pair] + rng.randint(1, 2)
    return True


def _invisible_sync(s: _Spec, rng: random.Random) -> bool:
    cands = [br for _, br, _ in s.xors if sum(1 for places, _ in br if places) >= 2]
    if not cands:
        return False
    a_br, b_br = rng.sample([places for places, _ in rng.choice(cands) if places], 2)
    t = s.transition(None)
    s.arc(rng.choice(a_br), t)
    s.arc(rng.choice(b_br), t)
    s.arc(t, rng.choice(a_br))
    return True


def _removed_arc(s: _Spec, rng: random.Random) -> bool:
    """Remove an arc, one that keeps the WF-net structure if there is one among 40 tried (rarely: in a
    block-structured net nearly every arc is the only way in or out of a node)."""
    pairs = sorted(s.arcs)
    rng.shuffle(pairs)
    for pair in pairs[:40]:
        w = s.arcs.pop(pair)
        if check_workflow(_build(s, 'probe')).is_wf_net:
            return True
        s.arcs[pair] = w
    del s.arcs[pairs[0]]
    return True


_MUTATE = {'and_closed_by_xor': _and_closed_by_xor, 'xor_closed_by_and': _xor_closed_by_and,
           'extra_input_arc': lambda s, r: _extra_arc(s, r, True),
           'extra_output_arc': lambda s, r: _extra_arc(s, r, False), 'extra_transition': _extra_transition,
           'raised_weight': _raised_weight, 'invisible_sync': _invisible_sync, 'removed_arc': _removed_arc}

_NEEDS = {'and_closed_by_xor': 'and', 'xor_closed_by_and': 'xor', 'invisible_sync': 'xor'}


def _build(s: _Spec, net_id: str) -> PetriNet:
    net = PetriNet(net_id)
    for p in s.places:
        net.add_place(p, initial=1 if p == 'i' else 0)  # [i], for tools that read the file's marking (PM4Py)
    for t, name in s.transitions:
        net.add_transition(t, name)
    for (a, b), w in s.arcs.items():
        net.add_arc(a, b, w)
    return net


def random_wf_net(seed: int, transitions: int = 60, mutation: str | None = None, *,
                  blocks: tuple[str, ...] | None = None) -> PetriNet:
    """A random block-structured WF-net of at least ``transitions`` transitions, with ``mutation`` applied.

    ``blocks`` restricts the block kinds drawn (e.g. without ``'mi'`` the
    sound net is free-choice). Raises ValueError for an unknown mutation.
    """
    if mutation is not None and mutation not in _MUTATE:
        raise ValueError(f'unknown mutation {mutation!r} (known: {", ".join(MUTATIONS)})')
    rng = random.Random(f'{seed}/{transitions}/{mutation}/{blocks}')
    for _attempt in range(20):
        tree = _grow_with(rng, transitions, _NEEDS.get(mutation or ''), blocks)
        s = _Spec()
        i, o, a, z = s.place('i'), s.place('o'), s.place(), s.place()
        first, last = s.transition('start'), s.transition('end')
        s.arc(i, first)
        s.arc(first, a)
        s.arc(z, last)
        s.arc(last, o)
        _emit(tree, a, z, s)
        s.places = [i, *[p for p in s.places if p not in (i, o)], o]
        if mutation is None or _MUTATE[mutation](s, rng):
            return _build(s, f'wf_{seed}_{transitions}_{mutation or "sound"}')
    raise ValueError(f'could not apply {mutation} (seed {seed})')


def _grow_with(rng: random.Random, transitions: int, need: str | None, blocks: tuple[str, ...] | None) -> _Block:
    if blocks is None:
        return _grow(rng, transitions, need)
    root = _Block('seq', [_Block('task')])
    if need is not None:
        root.parts[0] = _new_block(need, rng)
    allowed = [(k, w) for k, w in BLOCKS if k in blocks]
    while root.transitions() < transitions:
        _replace_a_task(root, rng, [k for k, _ in allowed], [w for _, w in allowed])
    return root
