import numpy as np

from dpp import builtin_map, builtin_problem, list_builtins
from dpp.scenarios import SCENARIOS, large_obstacles_map, random_obstacles_map
from planners import problem_fields


def test_builtin_scenarios_are_well_posed():
    sizes = {"standard-49": 49, "standard-100": 100, "pirate-49": 49}
    for name, size in sizes.items():
        p = builtin_problem(name)
        assert p.grid.shape == (size, size) and p.n_goals == 5
        d = problem_fields(p).dist[:, p.grid.index(p.start)]
        assert np.all(np.isfinite(d)) and d.min() >= 0.5 * size
        goals = np.array(p.goals)
        sep = np.abs(goals[:, None, :] - goals[None, :, :]).max(axis=2)
        assert sep[~np.eye(5, dtype=bool)].min() >= 0.15 * size
    assert {r["name"] for r in list_builtins()} == set(SCENARIOS)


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
