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


def pumped_parallel(branches: int, length: int, *, pump_at: int = 1, loop: int = 1, weight: int = 1,
                    xor: bool = False, net_id: str | None = None) -> PetriNet:
    """An unbounded, hence unsound, WF-net: :func:`parallel_sequences` with a pump in branch 0.

    A loop of ``loop`` transitions leaves place ``b0_p<pump_at>`` and comes back to it; its first
    transition also puts ``weight`` tokens on place ``x``, which the join consumes one at a time.
    The loop interleaves with the other branches. With ``xor`` the parallel block is one side of
    an exclusive choice at i; the other side is a single transition ``skip`` from i to o.
    """
    if not 0 <= pump_at <= length or loop < 1 or weight < 1:
        raise ValueError('need 0 <= pump_at <= length, loop >= 1 and weight >= 1')
    net = parallel_sequences(branches, length, net_id or f'pumped_{branches}x{length}_loop{loop}_w{weight}'
                             + ('_xor' if xor else ''))
    net.add_place('x', 'produced')
    at = f'b0_p{pump_at}'
    prev = at
    for k in range(1, loop + 1):
        t = f'pump{k}'
        nxt = at if k == loop else f'loop{k}'
        net.add_transition(t, f'pump step {k}')
        if nxt != at:
            net.add_place(nxt)
        net.add_arc(prev, t)
        net.add_arc(t, nxt)
        if k == 1:
            net.add_arc(t, 'x', weight)
        prev = nxt
    net.add_arc('x', 'join')
    if xor:
        net.add_transition('skip', 'skip')
        net.add_arc('i', 'skip')
        net.add_arc('skip', 'o')
    return net


def parallel_with_detour(branches: int, length: int = 9, at: int = 5, net_id: str | None = None) -> PetriNet:
    """An unsound, bounded WF-net: :func:`parallel_sequences` where branch 0 may give up half way.

    From ``b0_p<at>``, ``detour`` and ``give_up`` put a token on o while the other branches still
    run (improper completion); they then end in a deadlock (the join never fires).
    """
    if not 0 <= at <= length:
        raise ValueError('need 0 <= at <= length')
    net = parallel_sequences(branches, length, net_id or f'parallel_{branches}x{length}_detour')
    net.add_place('stuck')
    net.add_transition('detour', 'detour')
    net.add_transition('give_up', 'give up')
    net.add_arc(f'b0_p{at}', 'detour')
    net.add_arc('detour', 'stuck')
    net.add_arc('stuck', 'give_up')
    net.add_arc('give_up', 'o')
    return net
