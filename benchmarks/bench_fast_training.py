"""Training throughput: the ``fast`` hyperparameters against SB3 PPO's defaults, same run.

Both are ``stable_baselines3.PPO`` learning on the shipped policy's scenario (``paper`` at
dt = 0.1 s with sin/cos headings), torch on ``--threads`` threads:

* ``sb3_defaults``: PPO's default hyperparameters on 8 ``AcasGymEnv`` in a ``DummyVecEnv``
  (the configuration SB3 users start from; the paper trained with one env);
* ``fast``: ``acas_marl/hyperparams/fast.yaml`` as ``acas-marl train --hyperparams fast``
  builds it (``acas_marl.training.envs.make_train_env``: the batched VecEnv, terminal timeouts,
  reward normalisation; large rollouts and minibatches).

Each measurement is ``model.learn(--steps)`` after a warm-up (numba compilation, torch), the
two configurations interleaved ``--repeats`` times so that load from other processes hits both
alike. It prints the median steps/s of each and their ratio.

    python benchmarks/bench_fast_training.py                  # 2^17 steps, 3 repeats
    python benchmarks/bench_fast_training.py --steps 262144 --repeats 5 --threads 2
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from typing import Any


def _scenario() -> Any:
    from acas_marl import pretrained
    from acas_marl.run_record import training_scenario

    sc, _ = training_scenario(pretrained.path())
    assert sc is not None
    return sc


def make_model(kind: str, seed: int) -> Any:
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from acas_marl.envs.single_agent import AcasGymEnv
    from acas_marl.training.envs import make_train_env
    from acas_marl.training.hyperparams import load_hyperparams, normalize_option, ppo_kwargs

    sc = _scenario()
    if kind == "sb3_defaults":
        env = DummyVecEnv([lambda: Monitor(AcasGymEnv(sc))] * 8)
        env.seed(seed)
        return PPO("MlpPolicy", env, seed=seed, device="cpu")
    hp = load_hyperparams("fast")  # type: ignore[arg-type]
    kw = ppo_kwargs(hp, "fast.yaml")
    env = make_train_env(sc, hp["n_envs"], hp.get("vec", "batched"), hp.get("timeout", "terminal"),
                         normalize_option(hp.get("normalize", False), "fast.yaml"),
                         float(kw.get("gamma", 0.99)))
    env.seed(seed)
    return PPO("MlpPolicy", env, seed=seed, device="cpu", **kw)


def learn_fps(model: Any, steps: int) -> float:
    start = model.num_timesteps
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return (model.num_timesteps - start) / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=2**17, help="PPO steps per measurement")
    p.add_argument("--repeats", type=int, default=3, help="interleaved repeats")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    args = p.parse_args()
    if args.steps < 1 or args.repeats < 1 or args.threads < 1:
        p.error("--steps, --repeats and --threads must be positive")
    import torch

    torch.set_num_threads(args.threads)
    kinds = ("sb3_defaults", "fast")
    models = {k: make_model(k, 0) for k in kinds}
    for k in kinds:  # warm-up: numba compilation, torch kernels, first rollouts
        learn_fps(models[k], 2**14)
    fps: dict[str, list[float]] = {k: [] for k in kinds}
    for _ in range(args.repeats):
        for k in kinds:
            fps[k].append(learn_fps(models[k], args.steps))
    med = {k: statistics.median(v) for k, v in fps.items()}
    load = os.getloadavg()
    print(f"PPO learn() steps/s, {args.steps} steps x {args.repeats} repeats, torch threads "
          f"{args.threads}, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    for k in kinds:
        runs = ", ".join(f"{x:,.0f}" for x in fps[k])
        print(f"  {k:<13} median {med[k]:>9,.0f} steps/s (runs {runs}); 2^20 steps in "
              f"{2**20 / med[k]:.0f} s")
    print(f"  fast / sb3_defaults = {med['fast'] / med['sb3_defaults']:.2f}x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"steps": args.steps, "repeats": args.repeats, "threads": args.threads,
                       "load": load, "fps": fps, "median": med,
                       "ratio": med["fast"] / med["sb3_defaults"]}, f, indent=2)


if __name__ == "__main__":
    main()
