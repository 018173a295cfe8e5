"""Compiled kernels of the planner: exact distance transform, 8-connected A*, line of sight.

Grids are row-major: cell (x, y) has flat index ``y * width + x``; row y = 0 is
the map's origin row (as in ``nav_msgs/OccupancyGrid``). A travel cost of
``inf`` marks a blocked cell. Every function here is deterministic.

Cost model (shared with the reference Dijkstra in the tests and the bench):
moving from cell a to a neighbour b costs ``step * (c[a] + c[b]) / 2`` with
step 1 (orthogonal) or sqrt(2) (diagonal) — the trapezoid rule for the cell
cost along the segment, the model of scikit-image's ``MCP_Geometric``. A
diagonal move is allowed only when both orthogonal cells beside it are free
(no cutting of blocked corners), unless ``corner_cutting`` is set (used by the
benchmark for peers that cut corners).
"""

from __future__ import annotations

import math

import numpy as np

from ._numba import njit

SQRT2 = math.sqrt(2.0)
_BIG = 1e20  # "infinite" squared distance of the distance transform (finite: no inf - inf)
# A*'s 8 moves in their fixed order (E, W, N, S, NE, SE, NW, SW): dx, dy and half the step length
# (global arrays are constants to numba, as literal arrays in the function are).
_DX = np.array([1, -1, 0, 0, 1, 1, -1, -1])
_DY = np.array([0, 0, 1, -1, 1, -1, 1, -1])
_HALF_STEP = np.array([0.5, 0.5, 0.5, 0.5, 0.5 * SQRT2, 0.5 * SQRT2, 0.5 * SQRT2, 0.5 * SQRT2])


@njit
def _edt_1d(f: np.ndarray, n: int, d: np.ndarray, v: np.ndarray, z: np.ndarray) -> None:
    """Squared distance transform of a sampled function (lower envelope of parabolas)."""
    k = 0
    v[0] = 0
    z[0] = -_BIG
    z[1] = _BIG
    for q in range(1, n):
        s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        while s <= z[k]:
            k -= 1
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = _BIG
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        dq = q - v[k]
        d[q] = dq * dq + f[v[k]]


@njit
def distance_transform(obstacle: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance (in cells) from each cell centre to the nearest obstacle cell centre.

    ``obstacle`` is a 2-D boolean array. Cells of an all-free grid get a huge
    distance (about 1e10). Felzenszwalb & Huttenlocher's separable algorithm.
    """
    h, w = obstacle.shape
    m = max(h, w)
    f = np.empty(m)
    d = np.empty(m)
    v = np.empty(m, np.int64)
    z = np.empty(m + 1)
    tmp = np.empty((h, w))
    for x in range(w):
        for y in range(h):
            f[y] = 0.0 if obstacle[y, x] else _BIG
        _edt_1d(f, h, d, v, z)
        for y in range(h):
            tmp[y, x] = d[y]
    out = np.empty((h, w))
    for y in range(h):
        for x in range(w):
            f[x] = tmp[y, x]
        _edt_1d(f, w, d, v, z)
        for x in range(w):
            out[y, x] = math.sqrt(d[x])
    return out


@njit
def _sift_down(hk: np.ndarray, hn: np.ndarray, size: int) -> None:
    """Pop of the binary min-heap (keys ``hk``, cells ``hn``): its entry ``size`` moves down from the root."""
    lk = hk[size]
    ln = hn[size]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and hk[c + 1] < hk[c]:
            c += 1
        if hk[c] < lk:
            hk[i] = hk[c]
            hn[i] = hn[c]
            i = c
        else:
            break
    hk[i] = lk
    hn[i] = ln


@njit
def _heap_push(hk: np.ndarray, hn: np.ndarray, size: int, key: float, cell: int) -> None:
    """Add ``cell`` with ``key`` as entry ``size`` of the heap (the arrays have room) and move it up."""
    i = size
    while i > 0:
        p = (i - 1) // 2
        if key < hk[p]:
            hk[i] = hk[p]
            hn[i] = hn[p]
            i = p
        else:
            break
    hk[i] = key
    hn[i] = cell


@njit
def _trace_back(parent: np.ndarray, start: int, goal: int) -> np.ndarray:
    """The cells from ``start`` to ``goal`` along the parent links."""
    length = 1
    c = goal
    while c != start:
        c = parent[c]
        length += 1
    path = np.empty(length, np.int64)
    c = goal
    for i in range(length - 1, -1, -1):
        path[i] = c
        c = parent[c]
    return path


# The open list is a binary heap keyed by f = g + h with lazy deletion; neighbours are pushed in a
# fixed order, so ties between equal f are always broken the same way and the same query gives the
# same path. Measured (bench/planner_bench.py --baseline-src, and A/B runs of variants in random
# order): the heap's pop and push and the trace back as functions of their own cost nothing, but the
# growth of the heap through a helper, the loop in a function of its own, or numba's
# inline='always' on the heap functions each cost 3-10 %: they stay written out here.
@njit
def astar(cost: np.ndarray, width: int, height: int, start: int, goal: int, hscale: float,
          corner_cutting: bool) -> tuple[np.ndarray, float, int]:
    """A* from flat cell ``start`` to ``goal`` on the 8-connected grid of travel costs ``cost``.

    ``hscale`` multiplies the octile distance; at most the smallest finite cell cost, it keeps the
    heuristic admissible and consistent, so the path is optimal. Returns (flat cells start..goal,
    path cost, nodes expanded); an empty path and cost inf when the goal is unreachable.
    """
    n = width * height
    empty = np.empty(0, np.int64)
    if start < 0 or goal < 0 or start >= n or goal >= n or cost[start] == np.inf or cost[goal] == np.inf:
        return empty, np.inf, 0
    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    closed = np.zeros(n, np.uint8)
    cap = 4096
    hk = np.empty(cap)
    hn = np.empty(cap, np.int64)
    gx = goal % width
    gy = goal // width
    dxs, dys, half_step = _DX, _DY, _HALF_STEP
    offs = dys * width + dxs
    octile = SQRT2 - 1.0
    g[start] = 0.0
    hk[0] = 0.0
    hn[0] = start
    size = 1
    expanded = 0
    found = False
    while size > 0:
        cur = hn[0]
        size -= 1
        if size > 0:
            _sift_down(hk, hn, size)
        if closed[cur]:
            continue
        closed[cur] = 1
        expanded += 1
        if cur == goal:
            found = True
            break
        x = cur % width
        y = cur // width
        cc = cost[cur]
        gc = g[cur]
        for k in range(8):
            nx = x + dxs[k]
            ny = y + dys[k]
            if nx < 0 or ny < 0 or nx >= width or ny >= height:
                continue
            m = cur + offs[k]
            if closed[m]:
                continue
            cm = cost[m]
            if cm == np.inf:
                continue
            if k >= 4 and not corner_cutting and (cost[y * width + nx] == np.inf or cost[ny * width + x] == np.inf):
                continue
            ng = gc + half_step[k] * (cc + cm)
            if ng < g[m]:
                g[m] = ng
                parent[m] = cur
                ax = abs(nx - gx)
                ay = abs(ny - gy)
                nf = ng + hscale * (max(ax, ay) + octile * min(ax, ay))
                if size == cap:
                    cap *= 2
                    hk2 = np.empty(cap)
                    hn2 = np.empty(cap, np.int64)
                    hk2[:size] = hk[:size]
                    hn2[:size] = hn[:size]
                    hk = hk2
                    hn = hn2
                _heap_push(hk, hn, size, nf, m)
                size += 1
    if not found:
        return empty, np.inf, expanded
    return _trace_back(parent, start, goal), g[goal], expanded


@njit
def segment_cost(cost: np.ndarray, width: int, a: int, b: int) -> float:
    """Travel cost of the straight segment between the centres of cells a and b (inf when blocked).

    Walks every cell the segment touches (supercover traversal in integer
    arithmetic) and adds the cell's cost times the length of the segment
    inside it. Where the segment passes exactly through a cell corner, both
    cells beside the corner must be passable (A*'s corner rule).
    """
    x0 = a % width
    y0 = a // width
    x1 = b % width
    y1 = b // width
    adx = abs(x1 - x0)
    ady = abs(y1 - y0)
    sx = 1 if x1 > x0 else -1
    sy = 1 if y1 > y0 else -1
    length = math.sqrt(adx * adx + ady * ady)
    x = x0
    y = y0
    ix = 0
    iy = 0
    t_prev = 0.0
    total = 0.0
    c = cost[a]
    while ix < adx or iy < ady:
        # next vertical cell boundary at t = (2 ix + 1) / (2 adx), horizontal at (2 iy + 1) / (2 ady)
        if iy >= ady:
            cmp = -1
        elif ix >= adx:
            cmp = 1
        else:
            lhs = (2 * ix + 1) * ady
            rhs = (2 * iy + 1) * adx
            cmp = -1 if lhs < rhs else (1 if lhs > rhs else 0)
        if cmp < 0:
            t = (2 * ix + 1) / (2.0 * adx)
            x += sx
            ix += 1
        elif cmp > 0:
            t = (2 * iy + 1) / (2.0 * ady)
            y += sy
            iy += 1
        else:
            t = (2 * ix + 1) / (2.0 * adx)
            if cost[y * width + x + sx] == np.inf or cost[(y + sy) * width + x] == np.inf:
                return np.inf
            x += sx
            y += sy
            ix += 1
            iy += 1
        total += c * (t - t_prev) * length
        t_prev = t
        c = cost[y * width + x]
        if c == np.inf:
            return np.inf
    total += c * (1.0 - t_prev) * length
    return total


@njit
def simplify(cost: np.ndarray, width: int, path: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight simplification of an A* cell path; returns the kept cells (first and last kept).

    From each kept cell the path jumps to the farthest later cell reachable in
    a straight line through passable cells whose travel cost along the line
    is no more than the A* path's cost over the stretch it replaces: on a
    free floor any line of sight qualifies, near obstacles a shortcut is taken
    only where it does not trade clearance for length.
    """
    n = path.shape[0]
    if n <= 2:
        return path.copy()
    acc = np.empty(n)  # A* cost from the first cell, same edge model as astar()
    acc[0] = 0.0
    for i in range(1, n):
        d = abs(path[i] - path[i - 1])
        step = 1.0 if (d == 1 or d == width) else SQRT2
        acc[i] = acc[i - 1] + 0.5 * step * (cost[path[i - 1]] + cost[path[i]])
    out = np.empty(n, np.int64)
    out[0] = path[0]
    m = 1
    i = 0
    while i < n - 1:
        best = i + 1
        for j in range(i + 2, n):
            if segment_cost(cost, width, path[i], path[j]) <= acc[j] - acc[i] + 1e-9:
                best = j
            else:
                break
        out[m] = path[best]
        m += 1
        i = best
    return out[:m]


def warm_up() -> None:
    """Compile (or load from the cache) every kernel on a tiny grid."""
    obstacle = np.zeros((4, 5), dtype=np.bool_)
    obstacle[1, 2] = True
    distance_transform(obstacle)
    cost = np.ones(20)
    cost[7] = np.inf
    path, _, _ = astar(cost, 5, 4, 0, 19, 1.0, False)
    simplify(cost, 5, path)
