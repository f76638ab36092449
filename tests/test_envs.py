"""The Gymnasium environments dpp/DPP-v0 and dpp/RDPP-v0 against Gymnasium's checker and the RDPP protocol.

Oracles: ``gymnasium.utils.env_checker.check_env``; the protocol itself (:func:`dpp.game.protocol.run_rdpp`)
replaying the environment's walks against a copy of the same initial observer with the same seed; the
learners' reward function (:func:`learners.imitation.episode_rewards`) on the protocol's episodes.
"""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import dpp.envs  # noqa: E402,F401  (registers the ids)
from dpp.errors import DPPError  # noqa: E402
from dpp.game.protocol import PlannerAgent, freeze, run_rdpp  # noqa: E402

from conftest import small_problem  # noqa: E402

PROBLEM = "standard-49"


@pytest.fixture(scope="module")
def rdpp_env():
    env = gym.make("dpp/RDPP-v0", problem=PROBLEM, observer="lstm-quick")
    yield env
    env.close()


def _random_masked_walk(env, rng: np.random.Generator, seed: int | None = None):
    """One episode of a random agent that picks uniformly among the moves of ``info["action_mask"]``."""
    obs, info = env.reset(seed=seed)
    rewards, moves = [], []
    while True:
        a = int(rng.choice(np.flatnonzero(info["action_mask"])))
        assert env.observation_space.contains(obs)
        obs, r, terminated, truncated, info = env.step(a)
        moves.append(a)
        rewards.append(r)
        if terminated or truncated:
            return moves, np.array(rewards), terminated, info


def _lstm_parameters(observer) -> np.ndarray:
    return np.concatenate([p.detach().numpy().ravel() for p in observer.net.parameters()])


@pytest.mark.parametrize("env_id, observer", [("dpp/DPP-v0", "am"), ("dpp/RDPP-v0", "am"), ("dpp/RDPP-v0", "lstm-quick")])
def test_gymnasiums_checker_passes(env_id, observer):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, problem=PROBLEM, observer=observer)
    check_env(env.unwrapped)  # raises on any breach of the API (spaces, seeding, determinism, step results)
    assert env.unwrapped.repeated == (env_id == "dpp/RDPP-v0")


def test_a_random_masked_agent_plays_five_episodes_of_the_repeated_game(rdpp_env):
    env = rdpp_env.unwrapped
    rng = np.random.default_rng(0)
    problem = env.problem
    costs = env._tables.get(problem.start, problem.true_goal).features.fields.costs
    before = _lstm_parameters(env.observer)
    first_walk = None
    beliefs = []
    for k in range(5):
        moves, rewards, arrived, info = _random_masked_walk(rdpp_env, rng, seed=7 if k == 0 else None)
        assert info["episode"] == k and arrived  # the mask keeps every walk within the budget: it arrives
        record = info["record"]
        assert record.episode == k and record.trajectory.end == problem.goals[record.true_goal]
        assert record.cost_ratio <= env.budget + 1e-9 and len(moves) == len(record.trajectory)
        assert rewards[:-1] == pytest.approx(-costs[moves[:-1]] / record.optimal_cost)  # the arrival adds the rest
        first_walk = first_walk or record.trajectory
        beliefs.append(env.observer.posterior(first_walk))  # after this episode's update
        after = _lstm_parameters(env.observer)
        assert not np.array_equal(after, before), f"the observer was not updated after episode {k}"
        before = after
    # the same path is judged differently as the observer learns between the episodes
    assert all(not np.allclose(a, b) for a, b in zip(beliefs, beliefs[1:]))


def test_the_one_shot_problem_never_updates_its_observer():
    env = gym.make("dpp/DPP-v0", problem=PROBLEM, observer="lstm-quick").unwrapped
    rng = np.random.default_rng(1)
    start = _lstm_parameters(env.observer)
    for k in range(2):
        _random_masked_walk(env, rng, seed=3 if k == 0 else None)
    assert np.array_equal(_lstm_parameters(env.observer), start)


def test_an_environment_episode_is_the_protocols_episode_for_the_same_moves(rdpp_env):
    """Walk three episodes in the environment; the protocol replays those walks with the same seed against
    a copy of the same initial observer: same paths, α, predictions, records and rewards."""
    from learners.imitation import episode_rewards
    from learners.rollout import Episode

    env = rdpp_env.unwrapped
    rng = np.random.default_rng(11)
    seed = 5
    walks = [_random_masked_walk(rdpp_env, rng, seed=seed if k == 0 else None) for k in range(3)]

    class Replay:
        """Plans the environment's walks, one per episode."""

        def __init__(self):
            self.k = 0

        def plan(self, problem, _rng):
            self.k += 1
            return walks[self.k - 1][3]["trajectory"]

    records = run_rdpp(env.problem, PlannerAgent(Replay()), freeze(env._initial_observer), 3, seed,
                       env.prefix_range)
    for (moves, rewards, _, info), rec in zip(walks, records):
        mine = info["record"]
        assert np.array_equal(mine.trajectory.cells, rec.trajectory.cells)
        assert mine.alpha == rec.alpha and mine.prefix_steps == rec.prefix_steps == info["prefix_steps"]
        np.testing.assert_allclose(info["prediction"], rec.prediction, rtol=0, atol=1e-12)
        a, b = mine.to_dict(), rec.to_dict()
        a.pop("timings"), b.pop("timings")
        assert a == b  # the same computation on the same inputs: equal to the bit
        table = env._tables.get(env.problem.start, rec.true_goal).features
        flat = rec.trajectory.flat(env.problem.grid)
        acts = np.asarray(moves, dtype=np.int64)
        states, masks = table.along(flat, acts)
        expected = episode_rewards(Episode(table, flat, acts, states, masks, len(acts)), np.array(rec.prediction),
                                   rec.true_goal, env.lam, env.arrival_reward)
        np.testing.assert_allclose(rewards, expected, rtol=0, atol=1e-12)


def test_a_masked_move_leaves_the_agent_in_place_and_the_cap_truncates():
    env = gym.make("dpp/DPP-v0", problem=small_problem(), observer="am").unwrapped
    _, info = env.reset(seed=0)
    blocked = np.flatnonzero(info["action_mask"] == 0)
    assert blocked.size  # the start (0, 9) is the map's bottom-left corner
    first = env._observation()
    for _ in range(env._cap - 1):
        obs, r, terminated, truncated, info = env.step(int(blocked[0]))
        assert r == 0.0 and info["masked_move"] and not (terminated or truncated)
        np.testing.assert_array_equal(obs["cell"], first["cell"])
    _, r, terminated, truncated, info = env.step(int(blocked[0]))
    assert truncated and not terminated and info["record"].truncated and r == 0.0
    with pytest.raises(DPPError, match="reset"):
        env.step(0)


def test_bad_options_are_refused_by_name():
    with pytest.raises(DPPError, match="unknown observer"):
        gym.make("dpp/RDPP-v0", problem=PROBLEM, observer="oracle")
    with pytest.raises(DPPError, match="unknown problem"):
        gym.make("dpp/RDPP-v0", problem="nowhere-7", observer="am")
    with pytest.raises(DPPError, match="budget"):
        gym.make("dpp/DPP-v0", problem=PROBLEM, observer="am", budget=0.5)


def test_the_gymnasium_example_runs_and_prints_what_its_page_shows(capsys):
    """``docs/gymnasium.md`` shows the whole of ``examples/gym_env.py`` and what it prints: the page's code
    is the script's, and the script, executed, prints the page's output."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    page = (root / "docs" / "gymnasium.md").read_text(encoding="utf-8")
    code = page[page.index("```python\n") + len("```python\n"):]
    code = code[:code.index("```")]
    expected = page[page.index("```text\n") + len("```text\n"):]
    expected = expected[:expected.index("```")]
    script = (root / "examples" / "gym_env.py").read_text(encoding="utf-8")
    assert script.endswith(code) and script[:-len(code)].rstrip().endswith('"""')  # the docstring, then the page's code
    exec(compile(script, "examples/gym_env.py", "exec"), {"__name__": "__main__"})
    printed = capsys.readouterr().out
    assert printed == expected  # the same seeds, the same walks and the same numbers as the page says


# -- the practitioner's defects (issue 29, item 4) ----------------------------------------------------------
def test_the_environment_touches_no_global_generator(rdpp_env):
    """After seeding torch, numpy and random, a construction, a seeded reset, a whole episode and a picture
    leave each global generator where it was: the next draws are those of the seeds alone."""
    import random

    import torch

    def draws():
        return torch.rand(3).tolist(), np.random.random(3).tolist(), [random.random() for _ in range(3)]

    def seed_all():
        torch.manual_seed(123)
        np.random.seed(123)
        random.seed(123)

    seed_all()
    expected = draws()
    seed_all()
    env = gym.make("dpp/RDPP-v0", problem=PROBLEM, observer="lstm-quick", render_mode="rgb_array")
    _random_masked_walk(env, np.random.default_rng(0), seed=0)
    env.render()
    _random_masked_walk(env, np.random.default_rng(1))  # the next episode: the observer was fine-tuned
    assert draws() == expected


def test_the_observation_bounds_are_finite_and_hold_along_walks():
    env = gym.make("dpp/DPP-v0", problem=PROBLEM, observer="am", budget=2.0).unwrapped
    box = env.observation_space["features"]
    assert np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high)) and np.all(box.low == 0.0)
    k = box.shape[0] - 1 - env.problem.n_goals
    assert box.high[k] == pytest.approx(2.0)  # the cost walked is capped by the budget
    assert box.high[:2].max() <= 1.0  # the normalised cell
    rng = np.random.default_rng(2)
    for seed in range(3):  # budget-2 random walks wander the most: every observation inside the box
        obs, info = env.reset(seed=seed)
        while True:
            assert env.observation_space.contains(obs)
            obs, _, terminated, truncated, info = env.step(int(rng.choice(np.flatnonzero(info["action_mask"]))))
            if terminated or truncated:
                assert env.observation_space.contains(obs)
                break


def test_mask_step_and_picture_before_reset_raise_a_clear_error():
    from dpp.envs import ResetNeeded

    env = gym.make("dpp/DPP-v0", problem=small_problem(), observer="am", render_mode="ansi").unwrapped
    for call in (env.action_masks, lambda: env.step(0), env.render):
        with pytest.raises(ResetNeeded, match="reset"):
            call()
    with pytest.raises(gym.error.ResetNeeded):  # also Gymnasium's own exception
        env.action_masks()
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(env.action_masks().astype(np.int8), info["action_mask"])


def test_the_pictures_show_the_walk():
    problem = small_problem()
    env = gym.make("dpp/DPP-v0", problem=problem, observer="am", render_mode="rgb_array").unwrapped
    assert set(env.metadata["render_modes"]) == {"rgb_array", "ansi"}
    env.reset(seed=0)
    first = env.render()
    env.step(int(np.flatnonzero(env.action_masks())[0]))
    second = env.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8 and (first != second).any()
    text = gym.make("dpp/DPP-v0", problem=problem, observer="am", render_mode="ansi").unwrapped
    _, info = text.reset(seed=0)
    lines = text.render().splitlines()
    assert len(lines) == problem.grid.height + 1
    x, y = problem.start
    assert lines[y][x] == "@"  # the agent stands on the start
    text.step(int(np.flatnonzero(info["action_mask"])[0]))
    lines = text.render().splitlines()
    assert lines[y][x] == "S" and sum(row.count("@") for row in lines[:-1]) == 1
    gx, gy = problem.goals[0]
    assert lines[gy][gx] == "0"
    with pytest.raises(DPPError, match="render_mode"):  # (gym.make would wrap "human" around rgb_array)
        dpp.envs.DPPEnv(problem, "am", render_mode="human")


def test_the_budget_caps_every_walk_and_budget_one_allows_only_optimal_moves():
    from dpp.envs import DEFAULT_BUDGET

    env = gym.make("dpp/DPP-v0", problem=PROBLEM, observer="am").unwrapped
    assert env.budget == DEFAULT_BUDGET == 1.15
    rng = np.random.default_rng(5)
    for seed in range(3):
        *_, arrived, info = _random_masked_walk(env, rng, seed=seed)
        assert arrived and info["record"].cost_ratio <= DEFAULT_BUDGET + 1e-9
    tight = gym.make("dpp/DPP-v0", problem=PROBLEM, observer="am", budget=1.0).unwrapped
    for seed in range(3):
        *_, arrived, info = _random_masked_walk(tight, rng, seed=seed)
        assert arrived and info["record"].cost_ratio == pytest.approx(1.0, abs=1e-9)


def test_route_value_is_the_frontiers_score_and_the_mean_return():
    """``route_value``'s P(G*) is the exact frontier's (the frontier's own scoring) for the frontier's walk,
    and its expected return is the mean of the returns the environment pays for that walk over α."""
    from dpp.game.frontier import exact_frontier
    from dpp.trajectory import Trajectory

    env = gym.make("dpp/DPP-v0", problem=small_problem(), observer="am", budget=1.25).unwrapped
    best = exact_frontier(env.problem, env.observer, 1.25, env.prefix_range).at(1.25)
    route = Trajectory.from_cells([tuple(c) for c in best["path"]])
    value = env.route_value(route)
    assert value["p_true"] == pytest.approx(best["p_true"], abs=1e-12)
    assert value["cost_ratio"] == pytest.approx(best["cost_ratio"], abs=1e-12)
    from dpp.moves import action_between

    moves = [action_between(tuple(c), tuple(d)) for c, d in zip(route.cells[:-1].tolist(), route.cells[1:].tolist())]
    returns = []
    for seed in range(300):
        env.reset(seed=seed)
        total = 0.0
        for a in moves:
            _, r, terminated, _, info = env.step(a)
            total += r
        assert terminated
        returns.append(total)
    returns = np.array(returns)
    assert abs(returns.mean() - value["expected_return"]) < 4 * returns.std() / np.sqrt(returns.size) + 1e-9
    with pytest.raises(DPPError, match="budget"):
        gym.make("dpp/DPP-v0", problem=small_problem(), observer="am", budget=1.0).unwrapped.route_value(route)


@pytest.mark.slow
def test_the_default_budget_follows_its_rule():
    """``DEFAULT_BUDGET``'s rule: the smallest budget of 1.05, 1.10, ..., 1.50 at which the exact frontier of
    drl-21 against a fixed AM observer falls below 0.05."""
    from dpp.builtin_problems import builtin_problem
    from dpp.envs import DEFAULT_BUDGET
    from dpp.game.frontier import exact_frontier
    from observers import AMObserver

    problem = builtin_problem("drl-21")
    search = exact_frontier(problem, AMObserver(problem), 1.5)
    grid = [round(1.0 + 0.05 * k, 2) for k in range(1, 11)]
    chosen = next(b for b in grid if search.at(b)["p_true"] < 0.05)
    assert chosen == DEFAULT_BUDGET


def test_the_maskable_ppo_example_runs_as_written_in_smoke_mode(tmp_path):
    """``python examples/sb3_maskable_ppo.py --smoke``: MaskablePPO trains a few hundred steps through the
    action mask and the table puts its greedy walk beside honest and AM, scored exactly."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("sb3_contrib")
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "ppo.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]),
           "MPLBACKEND": "Agg"}
    cp = subprocess.run([sys.executable, "examples/sb3_maskable_ppo.py", "--smoke", "--json", str(out)], cwd=root,
                        env=env, capture_output=True, text=True, timeout=300)
    assert cp.returncode == 0, cp.stderr[-3000:]
    assert "maskable_ppo" in cp.stdout and "honest" in cp.stdout and "am " in cp.stdout
    table = json.loads(out.read_text())
    rows = table["rows"]
    assert table["budget"] == dpp.envs.DEFAULT_BUDGET and table["steps"] == 256
    assert rows["honest"]["cost_ratio"] == pytest.approx(1.0) and rows["honest"]["p_true"] == pytest.approx(0.42213, abs=1e-4)
    if table["arrived"]:
        assert 1.0 - 1e-9 <= rows["maskable_ppo"]["cost_ratio"] <= dpp.envs.DEFAULT_BUDGET + 1e-9
        assert 0.0 <= rows["maskable_ppo"]["p_true"] <= 1.0
