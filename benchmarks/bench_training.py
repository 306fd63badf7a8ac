"""PPO training throughput on the project env against a trivial env with the same spaces.

SB3 PPO (default hyperparameters, one torch thread, CPU) learns for ``--steps`` steps on

* ``acas``: ``acas_marl/Acas2D-v0`` (``AcasGymEnv`` + SB3 ``Monitor``) in a ``DummyVecEnv``,
* ``batched``: ``acas_marl.envs.vec_env.BatchedVecEnv`` (when ``n_envs > 1`` and it exists),
* ``trivial``: an env with the same observation and action spaces whose ``step`` does nothing
  (constant observation, zero reward, episodes of ``--episode-length`` steps), also in a
  ``DummyVecEnv`` with ``Monitor``,

in interleaved repeats (trivial, acas, batched, trivial, ...), so that load from other processes
hits all of them alike. It prints the median steps/s of each and the ratio to the trivial env:
the env's share of training time is ``1 - ratio``. The paper's protocol is 2^20 steps, so
``2**20 / fps`` estimates its training time without the periodic evaluation.

    python benchmarks/bench_training.py                 # n_envs 1 and 8, 2^15 steps, 3 repeats
    python benchmarks/bench_training.py --n-envs 1 --steps 65536 --repeats 5
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import gymnasium
import numpy as np


class TrivialEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """The project env's spaces, nothing else: the cost floor of an env for PPO."""

    def __init__(self, observation_space: gymnasium.spaces.Box,
                 action_space: gymnasium.spaces.Box, episode_length: int) -> None:
        self.observation_space = observation_space
        self.action_space = action_space
        self.episode_length = episode_length
        self._obs = np.clip(np.zeros(observation_space.shape, np.float32),
                            observation_space.low, observation_space.high)
        self._t = 0

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._t = 0
        return self._obs.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._t += 1
        return self._obs.copy(), 0.0, self._t >= self.episode_length, False, {}


def make_env(kind: str, n_envs: int, episode_length: int, seed: int) -> Any:
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from acas_marl.envs.single_agent import AcasGymEnv

    if kind == "batched":
        from acas_marl.envs.vec_env import BatchedVecEnv

        return BatchedVecEnv("paper", n_envs=n_envs, seed=seed)
    if kind == "acas":
        return DummyVecEnv([lambda: Monitor(AcasGymEnv("paper"))] * n_envs)
    ref = AcasGymEnv("paper")
    return DummyVecEnv([lambda: Monitor(TrivialEnv(ref.observation_space, ref.action_space,
                                                   episode_length))] * n_envs)


def ppo_fps(kind: str, n_envs: int, steps: int, episode_length: int, seed: int) -> float:
    from stable_baselines3 import PPO

    env = make_env(kind, n_envs, episode_length, seed)
    model = PPO("MlpPolicy", env, seed=seed, device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    env.close()
    return model.num_timesteps / wall


def env_only_fps(n_steps: int = 50_000) -> float:
    """Steps/s of the bare single-agent env at zero action (no PPO)."""
    from acas_marl.envs.single_agent import AcasGymEnv

    env = AcasGymEnv("paper")
    env.reset(seed=0)
    a = np.zeros(1, np.float32)
    t0 = time.perf_counter()
    for _ in range(n_steps):
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return n_steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=2**15, help="PPO steps per measurement")
    p.add_argument("--repeats", type=int, default=3, help="interleaved repeats per config")
    p.add_argument("--n-envs", type=int, nargs="+", default=[1, 8], help="vector env sizes")
    p.add_argument("--episode-length", type=int, default=400,
                   help="trivial env episode length (steps); the trained ownship's is ~250-400")
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    args = p.parse_args()
    import importlib.util

    import torch

    torch.set_num_threads(1)
    import acas_marl  # noqa: F401 (registers the env)

    have_batched = importlib.util.find_spec("acas_marl.envs.vec_env") is not None
    print(f"bare AcasGymEnv: {env_only_fps():,.0f} steps/s (zero action, no PPO)")
    results: dict[str, Any] = {"steps": args.steps, "repeats": args.repeats, "configs": {}}
    for n in args.n_envs:
        kinds = ["trivial", "acas"] + (["batched"] if have_batched and n > 1 else [])
        fps: dict[str, list[float]] = {k: [] for k in kinds}
        ppo_fps("trivial", n, 2048 * n, args.episode_length, 0)  # warm-up (numba, torch)
        ppo_fps("acas", n, 2048 * n, args.episode_length, 0)
        for r in range(args.repeats):
            for k in kinds:
                fps[k].append(ppo_fps(k, n, args.steps, args.episode_length, r))
        med = {k: statistics.median(v) for k, v in fps.items()}
        print(f"n_envs={n}: " + ", ".join(
            f"{k} {med[k]:,.0f} steps/s (runs {', '.join(f'{x:,.0f}' for x in fps[k])})"
            for k in kinds))
        for k in kinds[1:]:
            print(f"  {k}/trivial = {med[k] / med['trivial']:.3f}; 2^20 steps in "
                  f"{2**20 / med[k] / 60:.1f} min (trivial: {2**20 / med['trivial'] / 60:.1f})")
        results["configs"][str(n)] = {"fps": fps, "median": med,
                                      "ratio": {k: med[k] / med["trivial"] for k in kinds[1:]}}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
