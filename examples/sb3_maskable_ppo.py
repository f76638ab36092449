"""Train Stable-Baselines3's MaskablePPO on ``dpp/DPP-v0`` against a fixed AM observer, and put the trained
walk beside the honest route, AM's route and the exact frontier at the environment's budget.

    python examples/sb3_maskable_ppo.py                    # drl-21, 200,000 steps, 4 environments (minutes)
    python examples/sb3_maskable_ppo.py --smoke            # a few hundred steps: the pipeline runs (seconds)
    python examples/sb3_maskable_ppo.py --steps 20000 --budget 1.25 --json out/ppo.json --plot out/ppo.png

Needs the optional extra ``sb3`` (``pip install -c constraints.txt -e ".[sb3]"``: gymnasium, sb3-contrib
and stable-baselines3).  Every number printed is exact against the fixed observer
(:meth:`dpp.envs.RDPPEnv.route_value`): the trained policy is run greedily (its most probable allowed
action at every step) once, which gives one route; ``P(G*)`` is ``E_α P(G* | ζ)`` over the protocol's
``α ~ U[0.4, 0.6]`` (the frontier's ``D``), the cost ratio is cost / C*, the return the episode's expected
return.  The exact frontier (``--frontier``, on by default; the dynamic programme of
:func:`dpp.game.frontier.exact_frontier`) is the least ``P(G*)`` any walk within the budget reaches.
``docs/gymnasium.md`` reports a run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def _args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--problem", default="drl-21", help="a built-in grid problem (default drl-21)")
    ap.add_argument("--observer", default="am", help="a static observer: am, deam, ms-... (default am)")
    ap.add_argument("--budget", type=float, default=None,
                    help="the walk's cost cap in multiples of C* (default the environment's, dpp.envs.DEFAULT_BUDGET)")
    ap.add_argument("--steps", type=int, default=200_000, help="environment steps of training (default 200000)")
    ap.add_argument("--envs", type=int, default=4, help="parallel environments, one process (default 4)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the environments and the policy (default 0)")
    ap.add_argument("--gamma", type=float, default=1.0,
                    help="PPO's discount (default 1: the environment's return is undiscounted; SB3's 0.99 discounts "
                         "the arrival reward of a 45-move walk to 0.64 of its worth and learned far less here)")
    ap.add_argument("--ent-coef", type=float, default=0.01, help="PPO's entropy bonus (default 0.01)")
    ap.add_argument("--eval-every", type=int, default=None, metavar="N",
                    help="evaluate the greedy walk every N steps (default a quarter of --steps)")
    ap.add_argument("--no-frontier", dest="frontier", action="store_false",
                    help="skip the exact frontier at the budget")
    ap.add_argument("--json", metavar="FILE", help="also write the table as JSON")
    ap.add_argument("--plot", metavar="PNG", help="draw the frontier (budgets 1.05, 1.10 and the budget) with the trained "
                                                  "walk and the planners as points (builds the route library: a minute)")
    ap.add_argument("--smoke", action="store_true",
                    help="a few hundred steps on 1 environment, no frontier: checks the pipeline in seconds")
    return ap.parse_args(argv)


def greedy_route(model, env):
    """One episode of the trained policy, its most probable allowed action at every step; returns the
    episode's trajectory and whether it arrived."""
    obs, info = env.reset(seed=0)
    while True:
        action, _ = model.predict(obs, action_masks=env.action_masks(), deterministic=True)
        obs, _, terminated, truncated, info = env.step(int(action))
        if terminated or truncated:
            return info["trajectory"], bool(terminated)


def _curve_callback(env, every: int, curve: list):
    """An SB3 callback that appends ``(steps, route_value of the greedy walk)`` to ``curve`` every ``every`` steps."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Curve(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next = every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.next += every
                route, arrived = greedy_route(self.model, env)
                if arrived:
                    curve.append({"steps": int(self.num_timesteps), **env.route_value(route)})
            return True

    return Curve()


def main(argv=None) -> int:
    a = _args(argv)
    try:
        import torch
        from sb3_contrib import MaskablePPO
        from stable_baselines3.common.env_util import make_vec_env
    except ImportError:
        print("this example needs sb3-contrib: pip install -c constraints.txt -e '.[sb3]'", file=sys.stderr)
        return 2
    import gymnasium as gym

    import dpp.envs  # noqa: F401  (registers dpp/DPP-v0)
    from planners import am_path, honest_path

    if a.smoke:
        a.steps, a.envs, a.frontier = 256, 1, False
    torch.set_num_threads(1)  # one process, one core: the small networks gain nothing from more
    kwargs = {"problem": a.problem, "observer": a.observer}
    if a.budget is not None:
        kwargs["budget"] = a.budget
    venv = make_vec_env("dpp/DPP-v0", n_envs=a.envs, seed=a.seed, env_kwargs=kwargs)
    n_steps = 64 if a.smoke else 512
    model = MaskablePPO("MultiInputPolicy", venv, n_steps=n_steps, batch_size=64 if a.smoke else 256,
                        gamma=a.gamma, ent_coef=a.ent_coef, seed=a.seed, device="cpu", verbose=0)
    env = gym.make("dpp/DPP-v0", **kwargs).unwrapped  # the evaluation's copy: the same fixed observer
    curve: list[dict] = []
    every = a.eval_every or max(1, a.steps // 4)
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=a.steps, callback=_curve_callback(env, every, curve))
    train_s, train_cpu_s = time.perf_counter() - t0, time.process_time() - c0

    problem = env.problem
    route, arrived = greedy_route(model, env)
    rows = {"maskable_ppo": env.route_value(route) if arrived else
            {"cost_ratio": float("nan"), "p_true": float("nan"), "expected_return": float("nan")}}
    for name, plan in (("honest", honest_path), ("am", am_path)):
        try:
            rows[name] = env.route_value(plan(problem))
        except Exception as e:  # AM's route can cost more than a tight budget allows: say so, keep the others
            rows[name] = {"cost_ratio": float("nan"), "p_true": float("nan"), "expected_return": float("nan"),
                          "note": str(e)}
    if a.frontier:
        from dpp.game.frontier import exact_frontier

        from dpp.trajectory import Trajectory

        search = exact_frontier(problem, env.observer, env.budget, env.prefix_range)
        rows["exact_frontier"] = env.route_value(Trajectory.from_cells([tuple(c) for c in search.at(env.budget)["path"]]))
        if arrived:  # the least P(G*) of any walk that costs no more than the trained one
            own = search.at(min(env.budget, rows["maskable_ppo"]["cost_ratio"] + 1e-12))
            rows["frontier_at_ppo_cost"] = env.route_value(Trajectory.from_cells([tuple(c) for c in own["path"]]))
    print(f"{a.problem} against a fixed {a.observer} observer, budget {env.budget:g} C*; MaskablePPO: {a.steps} "
          f"steps on {a.envs} environment(s), {train_s:.0f} s ({train_cpu_s:.0f} s CPU){'' if arrived else ' (its greedy walk did not arrive)'}")
    print("the greedy walk during training:", ", ".join(f"{c['steps']}: P(G*) {c['p_true']:.3f} at {c['cost_ratio']:.3f}"
                                                      for c in curve) or "-")
    print(f"{'method':<22}{'cost ratio':>11}{'P(G*|prefix)':>14}{'return':>9}")
    for name, r in rows.items():
        print(f"{name:<22}{r['cost_ratio']:>11.3f}{r['p_true']:>14.3f}{r['expected_return']:>9.3f}")
    if a.plot:
        from dpp.game.frontier import plot_frontier, static_frontier

        budgets = sorted({b for b in (1.05, 1.10) if b < env.budget} | {env.budget})
        result = static_frontier(problem, env.observer, budgets, env.prefix_range, exact=True)
        if arrived:
            result.planners["maskable_ppo"] = dict(rows["maskable_ppo"])
        plot_frontier(result, a.plot)
        print(f"wrote {a.plot}")
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump({"problem": a.problem, "observer": a.observer, "budget": env.budget, "steps": a.steps, "gamma": a.gamma,
                       "ent_coef": a.ent_coef,
                       "envs": a.envs, "seed": a.seed, "train_s": train_s, "train_cpu_s": train_cpu_s, "arrived": arrived, "rows": rows, "curve": curve}, fh,
                      indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
