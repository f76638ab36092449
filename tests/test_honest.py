import numpy as np
import pytest

from dpp import GridMap, InvalidProblemError, Problem, builtin_problem
from planners import honest_path, problem_fields


@pytest.fixture(scope="module")
def problem():
    return builtin_problem("standard-49")


def test_honest_path_is_optimal_for_every_goal(problem):
    f = problem_fields(problem)
    for g in range(problem.n_goals):
        path = honest_path(problem, goal=g)
        assert path.end == problem.goals[g]
        assert path.cost() == pytest.approx(f.optimal_cost(problem.start, g), abs=1e-9)


def test_random_tie_breaking_stays_optimal_and_is_seeded(problem):
    f = problem_fields(problem)
    paths = [honest_path(problem, tie_break="random", rng=np.random.default_rng(s)) for s in range(6)]
    for path in paths:
        path.validate(problem.grid)
        assert path.cost() == pytest.approx(f.optimal_cost(problem.start, problem.true_goal), abs=1e-9)
    assert len({tuple(map(tuple, p.to_list())) for p in paths}) > 1, "ties are broken differently"
    again = honest_path(problem, tie_break="random", rng=np.random.default_rng(3))
    assert again.to_list() == paths[3].to_list()


def test_boltzmann_paths_are_near_optimal_and_reach_the_goal(problem):
    opt = problem_fields(problem).optimal_cost(problem.start, problem.true_goal)
    ratios = []
    for s in range(10):
        path = honest_path(problem, beta=4.0, rng=np.random.default_rng(s))
        path.validate(problem.grid)
        assert path.end == problem.real_goal
        ratios.append(path.cost() / opt)
    assert 1.0 <= np.mean(ratios) < 1.6
    assert max(ratios) > 1.0  # noisy: not always optimal


def test_bad_arguments():
    p = Problem(GridMap.from_string("....\n...."), (0, 0), [(3, 0), (3, 1)])
    with pytest.raises(InvalidProblemError, match="rng"):
        honest_path(p, tie_break="random")
    with pytest.raises(InvalidProblemError, match="out of range"):
        honest_path(p, goal=5)
    with pytest.raises(InvalidProblemError, match="beta"):
        honest_path(p, beta=-1.0, rng=np.random.default_rng(0))
