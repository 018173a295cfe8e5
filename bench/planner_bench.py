#!/usr/bin/env python3
"""Benchmark of the planner's A* against optimal and non-optimal peers on the same maps and queries.

    python bench/planner_bench.py            # all maps (200, 500, 1000; random 20 %, 35 %, maze)
    python bench/planner_bench.py --sizes 200 --queries 30
    python bench/planner_bench.py --no-install --peers ours --baseline-src DIR   # A/B against another tree

``--baseline-src DIR`` (a ``src`` folder, e.g. ``git archive main src/smart_planner | tar -x -C
OUT`` then ``OUT/src``) times that version's A* against ours
on the same maps and queries: per query each runs three times, interleaved in
random order, the fastest of each counts, and the median over the queries of
baseline / ours is printed per map (1.00 = the same speed; robust to a loaded
machine, where a single timing is not).

Last, whole requests through the planner core (costmap with the other robots,
A*, simplification, timing around reserved paths) on the 2 m x 1.5 m arena
with nine robots: median ms per request, and with ``--baseline-src`` the other
tree's core on the same requests, alternately.

Installs the peers from bench/requirements-planner.txt into the running
interpreter's environment first (pip; skip with --no-install). Prints, per map
and peer: queries run, median and p95 ms per query, the path cost relative to
the optimum (our cost model: 8-connected, step 1 or sqrt 2, no cutting of
blocked corners; peers that cut corners are compared with the corner-cutting
optimum and flagged), and the speed ratio peer / ours measured in the same run.
Per-map preparation (graphs, grids, cost arrays) and turning each answer into a
cell list are not timed for anyone; each library's own path extraction is.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import itertools
import math
from pathlib import Path
import statistics
import subprocess
import sys
import time

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / 'src' / 'smart_planner'))

from smart_planner import kernels  # noqa: E402

#: The other tree's kernels module (``--baseline-src``), loaded under its own package name.
BASELINE: dict[str, object] = {}

SQRT2 = math.sqrt(2.0)


def install_peers() -> None:
    req = HERE / 'requirements-planner.txt'
    subprocess.run([sys.executable, '-m', 'pip', 'install', '-q', '-r', str(req)], check=True)


# ---------------------------------------------------------------------- maps
def random_map(n: int, fraction: float, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((n, n)) < fraction


def maze_map(n: int, seed: int) -> np.ndarray:
    """Perfect maze: 1-cell corridors and walls (iterative depth-first carving)."""
    rng = np.random.default_rng(seed)
    wall = np.ones((n, n), dtype=bool)
    m = (n - 1) // 2
    seen = np.zeros((m, m), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    wall[1, 1] = False
    dirs = ((1, 0), (-1, 0), (0, 1), (0, -1))
    while stack:
        x, y = stack[-1]
        options = [(x + dx, y + dy) for dx, dy in dirs
                   if 0 <= x + dx < m and 0 <= y + dy < m and not seen[y + dy, x + dx]]
        if not options:
            stack.pop()
            continue
        nx, ny = options[rng.integers(len(options))]
        seen[ny, nx] = True
        wall[2 * ny + 1, 2 * nx + 1] = False
        wall[y + ny + 1, x + nx + 1] = False
        stack.append((nx, ny))
    return wall


def queries(obstacle: np.ndarray, count: int, seed: int) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Random (start, goal) cell pairs (x, y) in the largest 4-connected free region (= reachable without
    corner cutting)."""
    from scipy import ndimage

    labels, _ = ndimage.label(~obstacle)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    ys, xs = np.nonzero(labels == int(np.argmax(sizes)))
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        i, j = rng.choice(len(xs), 2, replace=False)
        out.append(((int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j]))))
    return out


# ---------------------------------------------------------------------- path checks
def path_cost(obstacle: np.ndarray, cells: list[tuple[int, int]]) -> tuple[float, bool, bool]:
    """(geometric cost on the binary map, valid 8-connected free path, cuts a blocked corner)."""
    total, valid, cuts = 0.0, True, False
    for (x0, y0), (x1, y1) in itertools.pairwise(cells):
        dx, dy = x1 - x0, y1 - y0
        if max(abs(dx), abs(dy)) != 1 or obstacle[y1, x1]:
            valid = False
        if dx and dy and (obstacle[y0, x1] or obstacle[y1, x0]):
            cuts = True
        total += SQRT2 if dx and dy else 1.0
    return total, valid, cuts


# ---------------------------------------------------------------------- peers
class Peer:
    """name, whether it claims optimality, whether it cuts corners, a per-map setup returning a query function."""

    def __init__(self, name: str, setup: Callable, optimal: bool, corner_cutting: bool, max_n: int = 10**9,
                 budget: float = 20.0) -> None:
        self.name, self.setup, self.optimal, self.corner_cutting = name, setup, optimal, corner_cutting
        self.max_n, self.budget = max_n, budget


def setup_ours(obstacle: np.ndarray, corner_cutting: bool = False):
    h, w = obstacle.shape
    cost = np.where(obstacle, np.inf, 1.0).ravel()

    def run(s, g):
        return kernels.astar(cost, w, h, s[1] * w + s[0], g[1] * w + g[0], 1.0, corner_cutting)

    def convert(raw):
        path, c, _ = raw
        return [(int(p % w), int(p // w)) for p in path], c

    return run, convert


def load_baseline(src: Path) -> object:
    """``smart_planner.kernels`` of another source tree, as the package ``baseline_smart_planner``."""
    import importlib.util

    package = src / 'smart_planner' / 'smart_planner'
    spec = importlib.util.spec_from_file_location('baseline_smart_planner', package / '__init__.py',
                                                  submodule_search_locations=[str(package)])
    module = importlib.util.module_from_spec(spec)
    sys.modules['baseline_smart_planner'] = module
    spec.loader.exec_module(module)
    import importlib

    other = importlib.import_module('baseline_smart_planner.kernels')
    other.warm_up()
    return other


def ab_astar(obstacle: np.ndarray, qs, reps: int = 3) -> tuple[float, list[bool]]:
    """Median over the queries of baseline / ours (fastest of ``reps`` each, interleaved in random order)."""
    h, w = obstacle.shape
    cost = np.where(obstacle, np.inf, 1.0).ravel()
    rng = np.random.default_rng(0)
    trees = [('ours', kernels), ('baseline', BASELINE['kernels'])]
    ratios, same = [], []
    for s, g in qs:
        best = {name: math.inf for name, _ in trees}
        found = {}
        for _ in range(reps):
            for i in rng.permutation(2):
                name, module = trees[i]
                t0 = time.perf_counter()
                found[name] = module.astar(cost, w, h, s[1] * w + s[0], g[1] * w + g[0], 1.0, False)
                best[name] = min(best[name], time.perf_counter() - t0)
        ratios.append(best['baseline'] / best['ours'])
        same.append(np.array_equal(found['ours'][0], found['baseline'][0]) and found['ours'][1] == found['baseline'][1])
    return statistics.median(ratios), same


def core_requests(count: int = 40) -> list[tuple[int, tuple[float, float], tuple[float, float], dict]]:
    """Requests of nine robots on the arena (robot, start, goal, the others' positions), many around the box.

    Goals keep 0.45 m from every other robot's position and from the goals given before (where a
    reserved path ends), so the requests are answered with paths (and waits), not refused.
    """
    rng = np.random.default_rng(7)
    starts = {i: (0.25 + 0.37 * ((i - 1) % 5), 0.25 if i <= 5 else 1.25) for i in range(1, 10)}
    goals: dict[int, tuple[float, float]] = {}
    out = []
    k = 0
    while len(out) < count:
        rid = 1 + k % 9
        k += 1
        goal = (float(rng.uniform(0.2, 1.8)), float(rng.uniform(0.2, 1.3)))
        taken = [p for r, p in starts.items() if r != rid] + [p for r, p in goals.items() if r != rid]
        if (0.8 < goal[0] < 1.2 and 0.3 < goal[1] < 1.2) or any(math.dist(goal, p) < 0.45 for p in taken):
            continue
        goals[rid] = goal
        out.append((rid, starts[rid], goal, {r: p for r, p in starts.items() if r != rid}))
    return out


def time_core(modules: dict[str, object], rounds: int = 5) -> tuple[dict[str, list[float]], dict[str, int]]:
    """Times (s) of every request through each tree's Planner, round after round (each round on new planners,
    so the rounds are identical; the trees alternate per request), and the paths found."""
    grid_obstacle = np.zeros((150, 200), dtype=bool)
    grid_obstacle[40:110, 95:105] = True
    times: dict[str, list[float]] = {name: [] for name in modules}
    answered = dict.fromkeys(modules, 0)
    requests = core_requests()
    for _ in range(rounds):
        planners = {}
        for name, (planner_mod, grid_mod) in modules.items():
            planner = planner_mod.Planner(planner_mod.PlannerConfig(), {i: 0.14 for i in range(1, 10)})
            planner.set_map(grid_mod.GridMap(grid_obstacle, 0.01))
            planners[name] = planner
        for k, (rid, start, goal, others) in enumerate(requests):
            order = list(planners.items())
            for name, planner in (order if k % 2 == 0 else order[::-1]):
                request = getattr(planner, 'plan_path', None) or planner.plan  # main's core: plan(robot, ...)
                t0 = time.perf_counter()
                result = request(rid, start, goal, others, now=2.0 * k)
                times[name].append(time.perf_counter() - t0)
                answered[name] += bool(result.success)
    return times, answered


def setup_pyastar2d(obstacle: np.ndarray):
    import pyastar2d

    weights = np.where(obstacle, np.inf, 1.0).astype(np.float32)

    def run(s, g):
        return pyastar2d.astar_path(weights, (s[1], s[0]), (g[1], g[0]), allow_diagonal=True)

    def convert(path):
        return ([(int(j), int(i)) for i, j in path] if path is not None else []), None

    return run, convert


def setup_mcp(obstacle: np.ndarray):
    from skimage.graph import MCP_Geometric

    mcp = MCP_Geometric(np.where(obstacle, np.inf, 1.0), fully_connected=True)

    def run(s, g):
        cum, _ = mcp.find_costs([(s[1], s[0])], [(g[1], g[0])])
        return mcp.traceback((g[1], g[0])), float(cum[g[1], g[0]])

    def convert(raw):
        path, c = raw
        return [(int(j), int(i)) for i, j in path], c

    return run, convert


def _edges(obstacle: np.ndarray):
    """Undirected edges (u, v, w) of our grid graph (no corner cutting)."""
    h, w = obstacle.shape
    free = ~obstacle
    idx = np.arange(h * w).reshape(h, w)
    us, vs, ws = [], [], []
    for dx, dy, step in ((1, 0, 1.0), (0, 1, 1.0), (1, 1, SQRT2), (-1, 1, SQRT2)):
        xs = slice(max(0, -dx), w - max(0, dx))
        xd = slice(max(0, dx), w - max(0, -dx) if dx < 0 else w)
        a = free[0 : h - dy, xs]
        b = free[dy:h, xd]
        ok = a & b
        if dx and dy:
            ok &= free[0 : h - dy, xd] & free[dy:h, xs]
        us.append(idx[0 : h - dy, xs][ok])
        vs.append(idx[dy:h, xd][ok])
        ws.append(np.full(int(ok.sum()), step))
    return np.concatenate(us), np.concatenate(vs), np.concatenate(ws)


def setup_scipy(obstacle: np.ndarray):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    h, w = obstacle.shape
    u, v, wt = _edges(obstacle)
    graph = coo_matrix((wt, (u, v)), shape=(h * w, h * w)).tocsr()

    def run(s, g):
        return dijkstra(graph, directed=False, indices=s[1] * w + s[0], return_predecessors=True), g

    def convert(raw):
        (dist, pred), g = raw
        t = g[1] * w + g[0]
        cells = []
        while t >= 0:
            cells.append((int(t % w), int(t // w)))
            t = pred[t]
        return cells[::-1], float(dist[g[1] * w + g[0]])

    return run, convert


def setup_pathfinding(obstacle: np.ndarray):
    from pathfinding.core.diagonal_movement import DiagonalMovement
    from pathfinding.core.grid import Grid
    from pathfinding.finder.a_star import AStarFinder

    grid = Grid(matrix=(~obstacle).astype(int).tolist())
    finder = AStarFinder(diagonal_movement=DiagonalMovement.only_when_no_obstacle)

    def run(s, g):
        grid.cleanup()  # the library needs it between searches on one grid
        return finder.find_path(grid.node(s[0], s[1]), grid.node(g[0], g[1]), grid)[0]

    def convert(path):
        return [(int(n.x), int(n.y)) for n in path], None

    return run, convert


def setup_networkx(obstacle: np.ndarray):
    import networkx as nx

    _h, w = obstacle.shape
    u, v, wt = _edges(obstacle)
    graph = nx.Graph()
    graph.add_weighted_edges_from(zip(u.tolist(), v.tolist(), wt.tolist(), strict=True))

    def octile(a, b):
        ax, ay, bx, by = a % w, a // w, b % w, b // w
        dx, dy = abs(ax - bx), abs(ay - by)
        return max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy)

    def run(s, g):
        return nx.astar_path(graph, s[1] * w + s[0], g[1] * w + g[0], heuristic=octile, weight='weight')

    def convert(path):
        return [(p % w, p // w) for p in path], None

    return run, convert


PEERS = [
    Peer('ours (numba A*)', setup_ours, optimal=True, corner_cutting=False),
    Peer('ours, corner cutting', lambda o: setup_ours(o, True), optimal=True, corner_cutting=True),
    Peer('pyastar2d', setup_pyastar2d, optimal=False, corner_cutting=True),
    Peer('skimage MCP_Geometric', setup_mcp, optimal=True, corner_cutting=True),
    Peer('scipy csgraph.dijkstra', setup_scipy, optimal=True, corner_cutting=False),
    Peer('pathfinding A*', setup_pathfinding, optimal=True, corner_cutting=False, max_n=500, budget=30.0),
    Peer('networkx astar_path', setup_networkx, optimal=True, corner_cutting=False, max_n=200),
]


def run_map(name: str, obstacle: np.ndarray, qs, peers: list[Peer]) -> list[dict]:
    """Every query is run by every peer in turn (round robin, the order reversed every other query), so a change
    of machine load, and whatever the previous search left in the caches, hits all alike."""
    n = obstacle.shape[0]
    ours_run, _ = setup_ours(obstacle)
    ours_cc_run, _ = setup_ours(obstacle, True)
    optimum = [ours_run(s, g)[1] for s, g in qs]
    optimum_cc = [ours_cc_run(s, g)[1] for s, g in qs]
    rows, active = [], []
    for peer in peers:
        if n > peer.max_n:
            rows.append({'map': name, 'peer': peer.name, 'skipped': f'not run above {peer.max_n}x{peer.max_n}'})
        else:
            stats = {'map': name, 'peer': peer.name, 'times': [], 'ratios': [], 'bad': 0, 'cuts': False,
                     'claims_optimal': peer.optimal, 'corner_cutting': peer.corner_cutting, 'spent': 0.0}
            active.append((peer, peer.setup(obstacle), stats))
            rows.append(stats)
    for k, ((s, g), opt, opt_cc) in enumerate(zip(qs, optimum, optimum_cc, strict=True)):
        for peer, (run, convert), st in (active if k % 2 == 0 else active[::-1]):  # no peer always goes first
            if st['spent'] > peer.budget:
                continue
            t0 = time.perf_counter()
            raw = run(s, g)
            dt = time.perf_counter() - t0
            cells, reported = convert(raw)  # not timed: turning the answer into our cell list
            st['times'].append(dt)
            st['spent'] += dt
            cost, valid, cut = path_cost(obstacle, cells)
            st['cuts'] |= cut
            if not valid or not cells or cells[0] != s or cells[-1] != g:
                st['bad'] += 1
                continue
            st['ratios'].append(cost / (opt_cc if peer.corner_cutting else opt))
            if reported is not None and abs(reported - cost) > 1e-6 * cost:
                st['bad'] += 1
    for st in rows:
        if 'skipped' in st:
            continue
        times, ratios = st.pop('times'), st.pop('ratios')
        st.update(n=len(times), median=statistics.median(times) * 1e3, p95=float(np.percentile(times, 95)) * 1e3,
                  ratio_max=max(ratios) if ratios else math.nan,
                  ratio_mean=statistics.fmean(ratios) if ratios else math.nan)
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--sizes', type=int, nargs='+', default=[200, 500, 1000])
    parser.add_argument('--queries', type=int, default=0, help='queries per map (default 30 / 12 / 6 by size)')
    parser.add_argument('--no-install', action='store_true', help='do not pip install the peers')
    parser.add_argument('--peers', nargs='*', default=None, help='substrings of peer names to run')
    parser.add_argument('--baseline-src', type=Path, default=None,
                        help="another tree's src folder: its A* runs beside ours (speed ratio in one run)")
    args = parser.parse_args()
    if not args.no_install:
        install_peers()
    kernels.warm_up()
    peers = [p for p in PEERS if args.peers is None or any(s in p.name for s in args.peers)]
    if args.baseline_src is not None:
        BASELINE['kernels'] = load_baseline(args.baseline_src.resolve())
    print(f'{"map":<14} {"peer":<24} {"q":>3} {"median ms":>10} {"p95 ms":>9} {"x ours":>7} '
          f'{"cost/opt mean":>13} {"max":>9}  notes')
    summary = []
    ab_rows: list[tuple[str, float, bool]] = []
    for n in args.sizes:
        count = args.queries or {200: 30, 500: 12}.get(n, 6)
        for kind in ('random20', 'random35', 'maze'):
            seed = n * 10 + len(kind)
            obstacle = maze_map(n, seed) if kind == 'maze' else random_map(n, 0.2 if kind == 'random20' else 0.35, seed)
            qs = queries(obstacle, count, seed + 1)
            name = f'{kind} {n}'
            rows = run_map(name, obstacle, qs, peers)
            if BASELINE:
                ratio, same = ab_astar(obstacle, qs)
                ab_rows.append((name, ratio, all(same)))
            base = next((r['median'] for r in rows if r['peer'].startswith('ours (') and 'median' in r), math.nan)
            base_cc = next((r['median'] for r in rows if r['peer'] == 'ours, corner cutting' and 'median' in r),
                           math.nan)
            for r in rows:
                if 'skipped' in r:
                    print(f'{name:<14} {r["peer"]:<24} {"-":>3} {"":>10} {"":>9} {"":>7} {"":>13} {"":>9}  '
                          f'{r["skipped"]}')
                    continue
                ref = base_cc if r['corner_cutting'] else base
                notes = []
                if r['cuts']:
                    notes.append('cuts corners (vs corner-cutting optimum)')
                if r['bad']:
                    notes.append(f'{r["bad"]} invalid/inconsistent')
                if r['ratio_max'] > 1 + 1e-9:
                    notes.append('NOT optimal')
                print(f'{name:<14} {r["peer"]:<24} {r["n"]:>3} {r["median"]:>10.3f} {r["p95"]:>9.3f} '
                      f'{r["median"] / ref:>7.2f} {r["ratio_mean"]:>13.6f} {r["ratio_max"]:>9.6f}  {"; ".join(notes)}')
                summary.append((name, r, ref))
            sys.stdout.flush()
    print()
    ok = True
    for name, r, _ in summary:
        if r['peer'].startswith('ours') and (r['ratio_max'] > 1 + 1e-9 or r['bad']):
            ok = False
            print(f'FAIL: {r["peer"]} not optimal on {name}')
    for name, r, _ in summary:
        if r['peer'].startswith('ours') or not r['claims_optimal'] or r['ratio_max'] > 1 + 1e-9:
            continue
        ours_row = next(x for m, x, _ in summary if m == name and x['peer'] == (
            'ours, corner cutting' if r['corner_cutting'] else 'ours (numba A*)'))
        if r['median'] < ours_row['median']:
            ok = False
            print(f'SLOWER: {r["peer"]} ({r["median"]:.3f} ms) beats {ours_row["peer"]} '
                  f'({ours_row["median"]:.3f} ms) on {name}')
    small = [r['median'] for name, r, _ in summary if name.endswith(' 200') and r['peer'] == 'ours (numba A*)']
    if small:
        print(f'ours on 200x200 maps: worst median {max(small):.3f} ms (target <= 2 ms)')
    for name, ratio, same in ab_rows:
        print(f'A/B A* {name:<14} baseline / ours = {ratio:.2f} (median over the queries, fastest of 3 each)'
              f'{"" if same else "; DIFFERENT paths"}')
        ok &= same
    import importlib

    from smart_planner import grid as grid_mod
    from smart_planner import planner as planner_mod

    cores = {'ours': (planner_mod, grid_mod)}
    if args.baseline_src is not None:
        cores['baseline'] = (importlib.import_module('baseline_smart_planner.planner'),
                             importlib.import_module('baseline_smart_planner.grid'))
    rounds = 5
    core, answered = time_core(cores, rounds)
    fastest = {name: np.min(np.array(t).reshape(rounds, -1), axis=0) for name, t in core.items()}
    print(f'planner core, whole requests (9 robots, 2 x 1.5 m, coordination on): ours median '
          f'{statistics.median(fastest["ours"]) * 1e3:.3f} ms per request ({answered["ours"] // rounds} of '
          f'{len(fastest["ours"])} requests answered with a path; fastest of {rounds} identical rounds each)')
    if 'baseline' in core:
        print(f'  baseline (other tree) {statistics.median(fastest["baseline"]) * 1e3:.3f} ms '
              f'({answered["baseline"] // rounds} with a path): baseline / ours = '
              f'{statistics.median(fastest["baseline"] / fastest["ours"]):.2f} (median over the requests)')
    print('all checks passed' if ok else 'some checks failed')
    return 0 if ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
