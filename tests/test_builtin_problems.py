import numpy as np

from dpp import builtin_map, builtin_problem, list_builtins
from dpp.builtin_problems import GENERATED_PROBLEMS, large_obstacles_map, random_obstacles_map
from dpp.roads import ROAD_PROBLEMS
from planners import cost_to_go, problem_fields


def _pick_layout(grid, seed: int, n_goals: int):
    """The rule the built-in layouts were drawn with (``GeneratedProblemSpec``), on the project's Dijkstra."""
    rng = np.random.default_rng(seed)
    free = grid.free_cells()
    size = max(grid.width, grid.height)
    for min_sep in (0.3 * size, 0.25 * size, 0.2 * size, 0.15 * size):
        for _ in range(200):
            start = tuple(int(v) for v in free[rng.integers(len(free))])
            d = cost_to_go(grid, [start])[0]  # = distance from the start: the maps have no water
            far = free[d[free[:, 1], free[:, 0]] >= 0.55 * size]
            if len(far) < n_goals:
                continue
            goals = []
            for idx in rng.permutation(len(far)):
                c = (int(far[idx, 0]), int(far[idx, 1]))
                if all(max(abs(c[0] - g[0]), abs(c[1] - g[1])) >= min_sep for g in goals):
                    goals.append(c)
                    if len(goals) == n_goals:
                        break
            if len(goals) == n_goals:
                goals.sort()
                centre = np.mean(goals, axis=0)
                true_goal = int(np.argmin([np.hypot(*(np.array(g) - centre)) for g in goals]))
                return start, tuple(goals), true_goal
    raise AssertionError("no layout")


def test_stored_layouts_are_what_the_rule_draws():
    for name, spec in GENERATED_PROBLEMS.items():
        assert _pick_layout(builtin_map(spec.map_name), spec.seed, spec.n_goals) == (spec.start, spec.goals, spec.true_goal)


def test_generated_problems_are_well_posed():
    sizes = {"standard-49": 49, "standard-100": 100, "pirate-49": 49}
    for name, size in sizes.items():
        p = builtin_problem(name)
        assert p.grid.shape == (size, size) and p.n_goals == 5
        d = problem_fields(p).dist[:, p.grid.index(p.start)]
        assert np.all(np.isfinite(d)) and d.min() >= 0.5 * size
        goals = np.array(p.goals)
        sep = np.abs(goals[:, None, :] - goals[None, :, :]).max(axis=2)
        assert sep[~np.eye(5, dtype=bool)].min() >= 0.15 * size
    assert {r["name"] for r in list_builtins()} == set(GENERATED_PROBLEMS) | set(ROAD_PROBLEMS)


def test_generators_are_seeded_and_families_differ():
    a = large_obstacles_map(49, seed=1)
    assert np.array_equal(a.terrain, large_obstacles_map(49, seed=1).terrain)
    assert not np.array_equal(a.terrain, large_obstacles_map(49, seed=2).terrain)
    dense = 1 - builtin_map("random-49").passable.mean()
    assert dense > 0.3  # high-density random obstacles
    r = random_obstacles_map(30, 0.3, seed=5)
    # every free cell is in one connected region
    p = builtin_problem("pirate-49")
    assert np.isfinite(problem_fields(p).dist[0][p.grid.passable.ravel()]).all()
    assert r.passable.sum() > 0
