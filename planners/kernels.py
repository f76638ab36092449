"""Numba kernels on the flat move graph, shared by the planners, observers, learners and the game.

The kernels do no bounds checks: validate inputs before calling them (:mod:`planners.fields` does so for
the cost fields; an out-of-range index reads or writes arbitrary memory).

Graph encoding shared by every kernel
-------------------------------------
* ``nbr[i, a]``: flat index reached from cell ``i`` by action ``a``, -1 if illegal (int64, (N, 8)).
* ``pred[j, a]``: the cell ``i`` with ``nbr[i, a] == j``, -1 if none (int64, (N, 8)).
* ``costs[a]``: cost of action ``a`` (float64, (8,)) in the grid's Dijkstra and Q-difference kernels;
  the walk kernels (``q_values``, ``greedy_path``, ``am_walk``, ``sample_path``) take ``costs[i, a]``,
  the cost of action ``a`` at node ``i`` (float64, (N, D)), so that one implementation serves the grid
  (``D = 8``, every row the same: :attr:`planners.fields.CostFields.edge_costs`) and a road graph
  (``D`` its largest out-degree, ``nbr`` padded with -1: :attr:`dpp.graphs.RoadGraph.padded`).
* ``indptr, heads, weights``: a graph in CSR form for :func:`csr_dijkstra` (any out-degree).
* ``dist[g, i]``: cost-to-go from cell ``i`` to goal ``g`` (float64, (G, N)); ``inf`` if unreachable.

Q-differences ``c(s, a) + d_g(s') - d_g(s)`` are snapped to multiples of 1e-6 (``snap``) so that
optimal moves give exactly 0: the AM rule branches on "sum of scores > 0", where float noise of
1e-15 instead of 0 would change the path (see :mod:`planners.am`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dpp.errors import MapFormatError

__all__ = ["EPS", "SNAP", "snap", "predecessor_table", "dijkstra_to_targets", "q_values", "q_differences_along",
           "greedy_path", "am_walk", "sample_path", "csr_dijkstra", "CSR_RENUMBER_MIN_NODES"]

#: Tolerance for comparing costs-to-go (V_g(s') >= V_g(s)) and entropies.
EPS = 1e-9
#: Grid of the snapped Q-differences.
SNAP = 1e6


@njit(cache=True, inline="always")
def snap(x: float) -> float:
    return np.rint(x * SNAP) / SNAP


@njit(cache=True)
def predecessor_table(nbr):
    n = nbr.shape[0]
    pred = np.full((n, 8), -1, dtype=np.int64)
    for i in range(n):
        for a in range(8):
            j = nbr[i, a]
            if j >= 0:
                pred[j, a] = i
    return pred


@njit(cache=True)
def _heap_push(keys, nodes, size, key, node):
    i = size
    keys[i] = key
    nodes[i] = node
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= key:
            break
        keys[i] = keys[parent]
        nodes[i] = nodes[parent]
        i = parent
    keys[i] = key
    nodes[i] = node
    return size + 1


@njit(cache=True)
def _heap_pop(keys, nodes, size):
    top_key = keys[0]
    top_node = nodes[0]
    size -= 1
    if size > 0:
        key = keys[size]
        node = nodes[size]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            if child + 1 < size and keys[child + 1] < keys[child]:
                child += 1
            if keys[child] >= key:
                break
            keys[i] = keys[child]
            nodes[i] = nodes[child]
            i = child
        keys[i] = key
        nodes[i] = node
    return top_key, top_node, size


@njit(cache=True)
def dijkstra_to_targets(pred, costs, targets, out):
    """Cost-to-go to each target: ``out[g, i]`` = cheapest cost of a path from ``i`` to ``targets[g]``.

    Dijkstra on the reversed graph, exact in float64.  ``costs`` must be positive.

    With at most two distinct action costs (always the case on a grid: straight and diagonal) the
    priority queue is two FIFO queues, one per cost, instead of a heap.  A node reached through an
    edge of cost ``c`` is appended to queue ``c`` with key ``d_u + c``; nodes ``u`` are settled in
    nondecreasing ``d_u`` and float addition is monotone, so each queue stays sorted and the smaller
    head is the global minimum: every operation is O(1).  A node enters a given queue at most once (a
    later entry would need a smaller key), so a queue holds at most ``N`` entries; an ``inf`` key
    after each tail marks it empty.  An entry whose key is no longer ``d[node]`` is stale and skipped.
    A missing predecessor (-1) indexes ``dist[-1]``, a dummy cell ``N`` whose distance is ``-inf``, so
    it is never relaxed (branch-free, which is faster than an explicit ``p < 0`` test).  The
    result is the same as a heap Dijkstra's, bit for bit: the unique solution of
    ``d[i] = min over moves i -> j of fl(d[j] + c)``.  With more distinct costs a lazy binary heap is
    used (the two queues against a heap, and this kernel against scipy: ``benchmarks/README.md``).
    """
    n = pred.shape[0]
    g_count = targets.shape[0]
    # Queue of each action: 0 for the cost of action 0, 1 for the other cost (if any).
    qof = np.zeros(8, dtype=np.int64)
    c1 = -1.0
    two = True
    for a in range(8):
        if costs[a] == costs[0]:
            qof[a] = 0
        elif c1 < 0.0 or costs[a] == c1:
            c1 = costs[a]
            qof[a] = 1
        else:
            two = False
    if not two:
        cap = 8 * n + 1
        hkeys = np.empty(cap, dtype=np.float64)
        hnodes = np.empty(cap, dtype=np.int64)
        for g in range(g_count):
            d = out[g]
            d[:] = np.inf
            t = targets[g]
            d[t] = 0.0
            size = _heap_push(hkeys, hnodes, 0, 0.0, t)
            while size > 0:
                du, u, size = _heap_pop(hkeys, hnodes, size)
                if du != d[u]:
                    continue
                for a in range(8):
                    p = pred[u, a]
                    if p >= 0:
                        nd = du + costs[a]
                        if nd < d[p]:
                            d[p] = nd
                            size = _heap_push(hkeys, hnodes, size, nd, p)
        return out
    cap = n + 2  # queue q occupies [q * cap, (q + 1) * cap): at most n entries and the sentinel
    keys = np.empty(2 * cap, dtype=np.float64)
    nodes = np.empty(2 * cap, dtype=np.int32)
    tail = np.empty(2, dtype=np.int64)
    dist = np.empty(n + 1, dtype=np.float64)
    for g in range(g_count):
        for i in range(n):
            dist[i] = np.inf
        dist[n] = -np.inf
        t = targets[g]
        dist[t] = 0.0
        keys[0] = 0.0
        nodes[0] = t
        keys[1] = np.inf
        keys[cap] = np.inf
        h0 = 0
        h1 = cap
        tail[0] = 1
        tail[1] = cap
        while True:
            k0 = keys[h0]
            k1 = keys[h1]
            if k1 < k0:
                du = k1
                u = nodes[h1]
                h1 += 1
            elif k0 == np.inf:
                break  # both queues empty
            else:
                du = k0
                u = nodes[h0]
                h0 += 1
            if du != dist[u]:
                continue  # stale: u was reached more cheaply after this entry was queued
            for a in range(8):
                p = pred[u, a]  # -1 (no predecessor) indexes dist[-1], the dummy cell: never relaxed
                nd = du + costs[a]
                if nd < dist[p]:
                    dist[p] = nd
                    q = qof[a]
                    tq = tail[q]
                    keys[tq] = nd
                    nodes[tq] = p
                    keys[tq + 1] = np.inf
                    tail[q] = tq + 1
        d = out[g]
        for i in range(n):
            d[i] = dist[i]
    return out


@njit(cache=True)
def q_values(dist_g, nbr, costs):
    """Q_g(s, a) = -(c(s, a) + d_g(s')) for legal moves, -inf otherwise.  Shape (N, D), as ``nbr``."""
    n = nbr.shape[0]
    q = np.full((n, nbr.shape[1]), -np.inf)  # D columns: a graph's out-degree may exceed the grid's 8
    for i in range(n):
        for a in range(nbr.shape[1]):
            j = nbr[i, a]
            if j >= 0:
                q[i, a] = -(costs[i, a] + dist_g[j])
    return q


@njit(cache=True)
def q_differences_along(dist, costs, cells, actions):
    """Snapped Q-differences V_g(s_t) - Q_g(s_t, a_t) for every step and goal.  Shape (T, G).

    ``cells`` has T + 1 flat indices, ``actions`` T action indices (consistent with ``cells``).
    A step whose cells cannot reach goal g gives +inf for g.
    """
    g_count = dist.shape[0]
    t_count = actions.shape[0]
    out = np.empty((t_count, g_count))
    for t in range(t_count):
        s = cells[t]
        sp = cells[t + 1]
        c = costs[actions[t]]
        for g in range(g_count):
            ds = dist[g, s]
            dsp = dist[g, sp]
            if np.isinf(ds) or np.isinf(dsp):
                out[t, g] = np.inf
            else:
                out[t, g] = snap(c + dsp - ds)
    return out


@njit(cache=True)
def greedy_path(dist_g, nbr, costs, start, target, max_len):
    """Optimal path from ``start`` to ``target`` following ``dist_g``; ties to the lowest action index.

    Returns the flat cells (start and target included) or an empty array if the start cannot reach it.
    """
    if np.isinf(dist_g[start]):
        return np.empty(0, dtype=np.int64)
    path = np.empty(max_len + 1, dtype=np.int64)
    path[0] = start
    n = 1
    s = start
    while s != target and n <= max_len:
        best = -1
        best_q = np.inf
        for a in range(nbr.shape[1]):
            j = nbr[s, a]
            if j >= 0:
                q = snap(costs[s, a] + dist_g[j] - dist_g[s])
                if q < best_q:
                    best_q = q
                    best = a
        s = nbr[s, best]
        path[n] = s
        n += 1
    return path[:n]


@njit(cache=True)
def _entropy_of_scores(scores, k):
    """Entropy (bits) of p ∝ exp(-score), after dividing the scores by their sum when it is > 0."""
    total = 0.0
    for i in range(k):
        total += scores[i]
    if total > 0.0:
        for i in range(k):
            scores[i] /= total
    m = scores[0]
    for i in range(1, k):
        if scores[i] < m:
            m = scores[i]
    z = 0.0
    for i in range(k):
        z += np.exp(-(scores[i] - m))
    h = 0.0
    for i in range(k):
        p = np.exp(-(scores[i] - m)) / z
        if p > 0.0:
            h -= p * np.log2(p)
    return h


@njit(cache=True)
def am_walk(dist, goal_cells, real, nbr, costs, start, max_len):
    """The AM (ambiguity model) walk of Liu et al., exactly as the reference rule.

    Returns ``(cells, status)``: status 0 reached the real goal, 1 hit ``max_len``, 2 dead-ended.
    See ``planners.am`` for the rule in words.
    """
    g_count = dist.shape[0]
    n = nbr.shape[0]
    sigma = np.zeros(g_count)
    active = np.ones(g_count, dtype=np.bool_)
    active[real] = False
    passed = np.zeros(g_count, dtype=np.bool_)
    closest = np.full(g_count, np.inf)  # smallest d_g seen; the reference's "largest V_g", which starts at 0
    visited = np.zeros(n, dtype=np.bool_)
    scores = np.empty(g_count)
    path = np.empty(max_len + 1, dtype=np.int64)
    path[0] = start
    length = 1
    s = start
    target = goal_cells[real]
    d_real = dist[real]
    while s != target:
        if length > max_len:
            return path[:length], 1
        any_active = False
        for g in range(g_count):
            if active[g]:
                any_active = True
        best_a = -1
        best_h = -np.inf
        best_q = np.inf  # smallest snapped Q-difference of the real goal = highest Q_rg
        for a in range(nbr.shape[1]):
            sp = nbr[s, a]
            if sp < 0 or visited[sp]:
                continue
            if d_real[sp] > d_real[s] + EPS:  # the move would increase the real goal's cost-to-go
                continue
            q_real = snap(costs[s, a] + d_real[sp] - d_real[s])
            if not any_active:
                if best_a < 0 or q_real <= best_q:  # ties: the later (higher) action index wins
                    best_a = a
                    best_q = q_real
                continue
            k = 0
            for g in range(g_count):
                if g == real or not active[g]:
                    continue
                if dist[g, sp] > dist[g, s] + EPS:  # diverging from g: left out of the scores
                    continue
                scores[k] = sigma[g] + snap(costs[s, a] + dist[g, sp] - dist[g, s])
                k += 1
            scores[k] = sigma[real] + q_real
            k += 1
            h = _entropy_of_scores(scores, k)
            if best_a < 0 or h > best_h + EPS:
                best_a, best_h, best_q = a, h, q_real
            elif abs(h - best_h) <= EPS and q_real <= best_q:
                best_a, best_h, best_q = a, h, q_real
        if best_a < 0:
            return path[:length], 2
        sp = nbr[s, best_a]
        for g in range(g_count):
            if g == real:
                continue
            if active[g]:
                if s == goal_cells[g]:
                    passed[g] = True
                    active[g] = False
                elif dist[g, sp] > dist[g, s] + EPS:
                    active[g] = False
            elif not passed[g]:
                if dist[g, s] <= closest[g] + EPS and dist[g, sp] <= dist[g, s] + EPS:
                    active[g] = True
        for g in range(g_count):
            sigma[g] += snap(costs[s, best_a] + dist[g, sp] - dist[g, s])
        s = sp
        for g in range(g_count):
            if g != real and dist[g, s] < closest[g]:
                closest[g] = dist[g, s]
        visited[s] = True
        path[length] = s
        length += 1
    return path[:length], 0


@njit(cache=True)
def sample_path(dist_g, nbr, costs, start, target, beta, uniforms, max_len):
    """A Boltzmann-rational walk toward ``target``: P(a | s) ∝ exp(-beta · (c(a) + d(s') - d(s))).

    ``beta = inf`` gives an optimal path with uniformly random tie-breaking among optimal moves.
    ``uniforms`` holds one U[0, 1) number per step (from the caller's seeded generator).
    Moves that reach cells with infinite cost-to-go are never taken.  Returns the flat cells; the
    walk stops at ``target`` or after ``max_len`` steps.
    """
    path = np.empty(max_len + 1, dtype=np.int64)
    path[0] = start
    n = 1
    s = start
    w = np.empty(nbr.shape[1])
    while s != target and n <= max_len:
        total = 0.0
        for a in range(nbr.shape[1]):
            j = nbr[s, a]
            w[a] = 0.0
            if j >= 0 and not np.isinf(dist_g[j]):
                q = snap(costs[s, a] + dist_g[j] - dist_g[s])
                if np.isinf(beta):
                    w[a] = 1.0 if q == 0.0 else 0.0
                else:
                    w[a] = np.exp(-beta * q)
                total += w[a]
        u = uniforms[n - 1] * total
        acc = 0.0
        choice = -1
        for a in range(nbr.shape[1]):
            if w[a] > 0.0:
                choice = a
                acc += w[a]
                if u < acc:
                    break
        s = nbr[s, choice]
        path[n] = s
        n += 1
    return path[:n]


#: :func:`csr_dijkstra` renumbers the nodes of graphs with at least this many nodes when it has two or more
#: sources.  Measured on subgraphs of a road graph (``benchmarks/README.md``): at 30k nodes the renumbered
#: search took 1.08x the time for 5 sources (the arrays mostly fit in cache), at 60k 0.97x, at 126k 0.64x;
#: with one source 1.19x at 60k and 0.92x at 126k.
CSR_RENUMBER_MIN_NODES = 65536


@njit(cache=True, inline="always")  # inlined: a process then loads one cached function per path, not two
def _csr_dijkstra_one(indptr, heads, weights, t, d, hkeys, hnodes):
    """One source of :func:`csr_dijkstra`: ``d`` (N,) gets the costs from node ``t``.  ``hkeys``, ``hnodes``
    (E + 1,) are the heap's storage (``hnodes`` of the type of ``heads``)."""
    n = indptr.shape[0] - 1
    for i in range(n):
        d[i] = np.inf
    d[t] = 0.0
    hkeys[0] = 0.0
    hnodes[0] = t
    size = 1
    while size > 0:
        du = hkeys[0]
        u = hnodes[0]
        # Pop: sift the last entry down from the root, each step to the smallest of up to 4 children.
        size -= 1
        if size > 0:
            key = hkeys[size]
            node = hnodes[size]
            i = 0
            while True:
                c = 4 * i + 1
                if c >= size:
                    break
                m = c
                mk = hkeys[c]
                last = min(c + 4, size)
                for j in range(c + 1, last):
                    if hkeys[j] < mk:
                        mk = hkeys[j]
                        m = j
                if mk >= key:
                    break
                hkeys[i] = mk
                hnodes[i] = hnodes[m]
                i = m
            hkeys[i] = key
            hnodes[i] = node
        if du != d[u]:
            continue  # stale: u was pushed again with a smaller key, which was popped first
        for e in range(indptr[u], indptr[u + 1]):
            v = heads[e]
            nd = du + weights[e]
            if nd < d[v]:
                d[v] = nd
                # Push: sift up from the end (the parent of slot i is (i - 1) // 4).
                i = size
                size += 1
                while i > 0:
                    p = (i - 1) >> 2
                    if hkeys[p] <= nd:
                        break
                    hkeys[i] = hkeys[p]
                    hnodes[i] = hnodes[p]
                    i = p
                hkeys[i] = nd
                hnodes[i] = v
    return d


@njit(cache=True)
def _csr_dijkstra_plain(indptr, heads, weights, sources, out):
    """:func:`csr_dijkstra` in the caller's node numbering (``heads`` int32)."""
    cap = heads.shape[0] + 1
    hkeys = np.empty(cap, dtype=np.float64)
    hnodes = np.empty(cap, dtype=np.int32)
    for k in range(sources.shape[0]):
        _csr_dijkstra_one(indptr, heads, weights, sources[k], out[k], hkeys, hnodes)
    return out


@njit(cache=True)
def _csr_dijkstra_renumbered(indptr, heads, weights, sources, out):
    """:func:`csr_dijkstra` on a copy of the graph renumbered in breadth-first order (from the sources, then
    from every node not yet numbered), results mapped back.  Needs N < 2**31 (int32 numbers)."""
    n = indptr.shape[0] - 1
    m = heads.shape[0]
    order = np.empty(n, dtype=np.int32)  # order[new] = old
    newid = np.full(n, -1, dtype=np.int32)  # newid[old] = new
    ip2 = np.empty(n + 1, dtype=np.int64)
    hd2 = np.empty(m, dtype=np.int32)
    w2 = np.empty(m, dtype=np.float64)
    ip2[0] = 0
    count = 0
    head = 0  # the queue is order[head:count]; node order[i]'s row is written when it leaves the queue
    a = 0
    s_count = sources.shape[0]
    for r in range(s_count + n):
        root = sources[r] if r < s_count else r - s_count
        if newid[root] >= 0:
            continue
        newid[root] = count
        order[count] = root
        count += 1
        while head < count:
            u = order[head]
            for e in range(indptr[u], indptr[u + 1]):
                v = heads[e]
                if newid[v] < 0:
                    newid[v] = count
                    order[count] = v
                    count += 1
                hd2[a] = newid[v]
                w2[a] = weights[e]
                a += 1
            head += 1
            ip2[head] = a
    hkeys = np.empty(m + 1, dtype=np.float64)
    hnodes = np.empty(m + 1, dtype=np.int32)
    d = np.empty(n, dtype=np.float64)
    for k in range(s_count):
        _csr_dijkstra_one(ip2, hd2, w2, newid[sources[k]], d, hkeys, hnodes)
        row = out[k]
        for v in range(n):
            row[v] = d[newid[v]]
    return out


def csr_dijkstra(indptr, heads, weights, sources, out):
    """Shortest-path costs from each source over a CSR graph: ``out[k, i]`` = cheapest cost of a walk from
    ``sources[k]`` to ``i`` along the edges ``u -> heads[e]`` (``e`` in ``indptr[u]:indptr[u + 1]``) of
    cost ``weights[e]`` (> 0), ``inf`` where unreachable.  Float64 (S, N).

    Lazy 4-ary-heap Dijkstra: a node is pushed whenever its cost drops, and a popped entry whose key is
    no longer the node's cost is stale and skipped, so the heap holds at most ``E + 1`` entries and
    needs no decrease-key.  The heap and the edge heads are int32 (an int32 copy of ``heads``, O(E) per
    call; a graph of ``2**31 - 1`` nodes or more raises :class:`dpp.errors.MapFormatError`).  A Python dispatcher over two Numba kernels, so that a process compiles (or
    loads from Numba's cache) only the one it uses.  On a graph of at least :data:`CSR_RENUMBER_MIN_NODES` nodes with two or
    more sources the search runs on a copy renumbered in breadth-first order (one O(N + E) pass per
    call), so that a search's frontier lies in few cache lines: on road graphs the heap stays small
    (hundreds of entries) and the time goes to reading the CSR rows and the costs.  Measured on a
    126k-node road graph with 5 sources (``bench_graph_fields.py``, ``benchmarks/README.md``; paired CPU
    times on the shared machine): 0.5-0.7 of the time of the lazy binary heap on int64 indices that this
    replaced and 0.72-0.79 of ``scipy.sparse.csgraph.dijkstra``'s; with the renumbering it took 0.63-1.09
    of the time of the same search in the given numbering (the more other jobs competed for the cache,
    the more it saved).  The result does not depend on the numbering: it is the unique solution of
    ``d[v] = min over edges u -> v of fl(d[u] + w)`` with ``d[source] = 0``, which scipy's and networkx's
    Dijkstra compute too (``tests/test_graph_dijkstra.py`` checks equality bit for bit).
    Run it on the reversed graph (:attr:`dpp.graphs.RoadGraph.reverse`) from the goals to get every
    node's cost-to-go to each goal.
    """
    n = indptr.shape[0] - 1
    if n >= 2**31 - 1:
        raise MapFormatError(f"a graph of {n} nodes: csr_dijkstra numbers nodes in int32 (at most 2**31 - 2)")
    if n >= CSR_RENUMBER_MIN_NODES and len(sources) >= 2:
        return _csr_dijkstra_renumbered(indptr, heads, weights, sources, out)
    return _csr_dijkstra_plain(indptr, heads.astype(np.int32, copy=False), weights, sources, out)
