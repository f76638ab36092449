"""A random agent in the repeated game as a Gymnasium environment (``dpp/RDPP-v0``), five episodes.

    python examples/gym_env.py

Needs the optional extra ``gym`` (``pip install -c constraints.txt -e ".[gym]"``; ``.[test]`` has it).
``docs/gymnasium.md`` shows this code and what it prints; the first run pretrains the small observer
(seconds) and caches it.
"""

import gymnasium as gym
import numpy as np

import dpp.envs  # noqa: F401  (registers dpp/DPP-v0 and dpp/RDPP-v0)

env = gym.make("dpp/RDPP-v0", problem="standard-49", observer="lstm-quick")
rng = np.random.default_rng(0)
obs, info = env.reset(seed=0)                  # episode 0 of a repeated game seeded 0
for _ in range(5):
    done = False
    while not done:                            # a random agent among the allowed moves
        action = rng.choice(np.flatnonzero(info["action_mask"]))
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    rec = info["record"]                       # the protocol's record of the walk
    print(f"episode {rec.episode}: {len(rec.trajectory)} moves, cost ratio {rec.cost_ratio:.2f}, "
          f"P(G*|zeta) {info['p_true']:.3f}, last reward {reward:+.3f}")
    obs, info = env.reset()                    # the next episode, against the fine-tuned observer
print(obs["features"].shape, obs["cell"], env.action_space)
