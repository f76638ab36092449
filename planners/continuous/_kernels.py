"""Numba kernels of the continuous planners.  Internal: the Python wrappers validate every input.

They run on the geometry kernels of :mod:`dpp.continuous._kernels` (exact segment tests, the
cost-to-go point query) and the arrays of a :class:`~dpp.continuous.GeodesicCostToGo`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dpp.continuous._kernels import _prepare_point, _query_one

#: Grid of the snapped Q-differences (as :data:`planners.continuous.common.SNAP`).
SNAP = 1e-6
EPS = 1e-9

_REACHED, _CAPPED = 0, 1


@njit(cache=True, inline="always")
def _snap(x):
    v = np.rint(x / SNAP) * SNAP
    return v if v > 0.0 else 0.0


@njit(cache=True)
def _distances(blocked, nodes, lattice, quadrants, node_dist, goals, px, py, vis, dpv, vals, out, first, skip):
    """Cost-to-go of one point to every goal but ``skip`` (``out``) and each first waypoint (``first``).

    ``skip = -1`` computes every goal; the values do not depend on the order of the queries
    (see :func:`dpp.continuous._kernels._query_one`)."""
    _prepare_point(nodes, lattice, quadrants, px, py, vis, dpv)
    for g in range(goals.shape[0]):
        if g == skip:
            continue
        d, f = _query_one(blocked, nodes, node_dist, g, px, py, goals[g, 0], goals[g, 1], vis, dpv, vals)
        out[g] = d
        first[g] = f


@njit(cache=True)
def deam_walk(blocked, nodes, lattice, quadrants, node_dist, next_node, goals, rg, sx, sy, step, cap, softmax, tau,
              prune, temperature, random_ties, uniforms):
    """DEAM's walk (:mod:`planners.continuous.deam`): points (T + 1, 2), entropies, candidates, status, and
    the cost-to-go of every visited point to every goal (T + 1, G), as :func:`~dpp.continuous._kernels.cost_to_go_points`
    gives it (the same queries, bit for bit).

    ``uniforms[t]`` is the uniform number of step ``t`` (softmax sampling or a random tie-break).
    """
    n_goals = goals.shape[0]
    n = nodes.shape[0]
    vis = np.empty(n, np.int8)
    vals = np.empty(n, np.float64)
    dpv = np.empty(n, np.float64)
    first = np.empty(n_goals, np.int64)
    d = np.empty(n_goals)
    pts = np.empty((cap + 1, 2))
    dists = np.empty((cap + 1, n_goals))  # d_g at every visited point (the observer's queries, already made)
    ents = np.empty(cap)
    ncand = np.empty(cap, np.int64)
    props = np.empty((n_goals, 2))
    owner = np.empty(n_goals, np.int64)
    dn = np.empty((n_goals, n_goals))
    first_k = np.empty((n_goals, n_goals), np.int64)
    delta = np.empty((n_goals, n_goals))
    ent = np.empty(n_goals)
    wv = np.empty(n_goals)
    keep = np.empty(n_goals, np.bool_)
    sigma = np.zeros(n_goals)
    px, py = sx, sy
    pts[0, 0], pts[0, 1] = px, py
    _distances(blocked, nodes, lattice, quadrants, node_dist, goals, px, py, vis, dpv, vals, d, first, -1)
    for g in range(n_goals):
        dists[0, g] = d[g]
    q_ref = -np.inf
    t = 0
    status = _REACHED
    while not (px == goals[rg, 0] and py == goals[rg, 1]):
        if t >= cap:
            status = _CAPPED
            break
        # 1. every goal's honest step from p (its first waypoint, at most one step away)
        m = 0
        for g in range(n_goals):
            if px == goals[g, 0] and py == goals[g, 1]:
                continue
            v = first[g]
            if v == -2:
                continue
            while v >= 0 and math.hypot(nodes[v, 0] - px, nodes[v, 1] - py) <= 1e-9:
                v = next_node[g, v]
            wx = goals[g, 0] if v == -1 else nodes[v, 0]
            wy = goals[g, 1] if v == -1 else nodes[v, 1]
            length = math.hypot(wx - px, wy - py)
            if length <= step:
                props[m, 0], props[m, 1] = wx, wy
            else:
                props[m, 0] = px + (wx - px) * (step / length)
                props[m, 1] = py + (wy - py) * (step / length)
            owner[m] = g
            m += 1
        # 2. pruning on the real goal's Q (only the real goal's distance first: a pruned proposal needs
        # no other; a kept one gets the rest, and its first waypoints serve the next step if chosen)
        any_kept = False
        for k in range(m):
            dup = -1  # goals whose shortest paths leave p together propose the same point
            for j in range(k):
                if props[j, 0] == props[k, 0] and props[j, 1] == props[k, 1]:
                    dup = j
                    break
            if dup >= 0:  # same q, same verdict: the row (full when kept) is the same too
                for g in range(n_goals):
                    dn[k, g] = dn[dup, g]
                    first_k[k, g] = first_k[dup, g]
                keep[k] = keep[dup]
                continue
            _prepare_point(nodes, lattice, quadrants, props[k, 0], props[k, 1], vis, dpv)
            dn[k, rg], first_k[k, rg] = _query_one(blocked, nodes, node_dist, rg, props[k, 0], props[k, 1], goals[rg, 0],
                                                   goals[rg, 1], vis, dpv, vals)
            q = -math.hypot(props[k, 0] - px, props[k, 1] - py) - dn[k, rg]
            keep[k] = q - q_ref > prune
            any_kept = any_kept or keep[k]
            if keep[k]:
                for g in range(n_goals):
                    if g != rg:
                        dn[k, g], first_k[k, g] = _query_one(blocked, nodes, node_dist, g, props[k, 0], props[k, 1],
                                                             goals[g, 0], goals[g, 1], vis, dpv, vals)
        if not any_kept:
            for k in range(m):
                keep[k] = owner[k] == rg
                if keep[k]:
                    _distances(blocked, nodes, lattice, quadrants, node_dist, goals, props[k, 0], props[k, 1], vis, dpv,
                               vals, dn[k], first_k[k], rg)
        # 3. the DEAM observer's entropy after each kept proposal
        best = -np.inf
        n_kept = 0
        for k in range(m):
            if not keep[k]:
                continue
            n_kept += 1
            length = math.hypot(props[k, 0] - px, props[k, 1] - py)
            lo = np.inf
            for g in range(n_goals):
                delta[k, g] = sigma[g] - _snap(length + dn[k, g] - d[g])
                if abs(delta[k, g]) < lo:
                    lo = abs(delta[k, g])
            zmax = -np.inf
            for g in range(n_goals):
                z = -(abs(delta[k, g]) - lo) / temperature
                wv[g] = z
                if z > zmax:
                    zmax = z
            tot = 0.0
            for g in range(n_goals):
                wv[g] = math.exp(wv[g] - zmax)
                tot += wv[g]
            h = 0.0
            for g in range(n_goals):
                pr = wv[g] / tot
                if pr > 0:
                    h -= pr * math.log(pr)
            ent[k] = h
            if h > best:
                best = h
        # 4. selection
        chosen = -1
        u = uniforms[t]
        if softmax:
            tot = 0.0
            for k in range(m):
                if keep[k]:
                    tot += math.exp((ent[k] - best) / tau)
            acc = 0.0
            for k in range(m):
                if keep[k]:
                    acc += math.exp((ent[k] - best) / tau)
                    chosen = k
                    if u * tot < acc:
                        break
        else:
            n_tied = 0
            for k in range(m):
                if keep[k] and ent[k] >= best - EPS:
                    n_tied += 1
            if random_ties:
                pick = min(int(u * n_tied), n_tied - 1)
                for k in range(m):
                    if keep[k] and ent[k] >= best - EPS:
                        if pick == 0:
                            chosen = k
                            break
                        pick -= 1
            else:
                for k in range(m):
                    if keep[k] and ent[k] >= best - EPS and (chosen < 0 or owner[k] == rg):
                        if chosen < 0 or (owner[k] == rg and owner[chosen] != rg):
                            chosen = k
        ents[t] = ent[chosen]
        ncand[t] = n_kept
        for g in range(n_goals):
            sigma[g] = delta[chosen, g]
        q_ref = -math.hypot(props[chosen, 0] - px, props[chosen, 1] - py) - dn[chosen, rg]
        px, py = props[chosen, 0], props[chosen, 1]
        t += 1
        pts[t, 0], pts[t, 1] = px, py
        for g in range(n_goals):
            d[g] = dn[chosen, g]
            first[g] = first_k[chosen, g]
            dists[t, g] = d[g]
    return pts[: t + 1], ents[:t], ncand[:t], status, dists[: t + 1]
