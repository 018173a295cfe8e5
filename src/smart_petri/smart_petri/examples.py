"""Generated nets with known behaviour, for tests and benchmarks."""

from __future__ import annotations

from .net import PetriNet


def parallel_sequences(branches: int, length: int, net_id: str | None = None) -> PetriNet:
    """A sound, safe WF-net: i → split → ``branches`` parallel sequences of ``length`` steps → join → o.

    It has (length + 1) ** branches + 2 reachable markings from [i].
    """
    if branches < 1 or length < 1:
        raise ValueError('branches and length must be >= 1')
    net = PetriNet(net_id or f'parallel_{branches}x{length}')
    net.add_place('i', 'start', 1)
    net.add_place('o', 'end')
    net.add_transition('split', 'split')
    net.add_transition('join', 'join')
    net.add_arc('i', 'split')
    for b in range(branches):
        prev = f'b{b}_p0'
        net.add_place(prev)
        net.add_arc('split', prev)
        for s in range(1, length + 1):
            t = f'b{b}_t{s}'
            nxt = f'b{b}_p{s}'
            net.add_transition(t, f'step {s} of branch {b}')
            net.add_place(nxt)
            net.add_arc(prev, t)
            net.add_arc(t, nxt)
            prev = nxt
        net.add_arc(prev, 'join')
    net.add_arc('join', 'o')
    return net
