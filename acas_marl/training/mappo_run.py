"""``acas-marl train --algo mappo|ippo``: a MAPPO / IPPO run (:mod:`acas_marl.training.mappo`)
written to a run directory.

The directory holds ``config.json`` (command, scenario, seed, every hyperparameter, package
versions), ``scenario.yaml`` (the exact scenario), ``tb/`` (TensorBoard scalars per
iteration), ``evaluations.csv`` (one row per evaluation), ``best_policy.mappo.zip`` (rewritten
atomically at each new best evaluation, so a killed run keeps its best model),
``final_policy.mappo.zip`` and ``state.json``. Policy files are those of
:func:`acas_marl.training.mappo.save_policy`: loading one never runs its code.

An evaluation flies ``eval_episodes`` encounters (seeds ``EVAL_SEED + k``, the same in every
evaluation) with the actor's deterministic action (``tanh`` of its mean) and scores the
fraction of encounters in which every learning aircraft reached its goal, then the mean
return. Resuming a killed MAPPO run is not implemented yet.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict.nn import InteractionType, set_interaction_type

from acas_marl.errors import UserError
from acas_marl.run_record import TENSORBOARD, RunDirectory, package_versions
from acas_marl.sim.core import COLLISION, GOAL
from acas_marl.sim.scenario_io import resolve_scenario
from acas_marl.torchrl import AcasTorchRLEnv
from acas_marl.training.hyperparams import HYPERPARAMS_DIR, resolve_hyperparams_path
from acas_marl.training.mappo import (
    IterationStats,
    MappoTrainer,
    config_from_mapping,
    save_policy,
)

BEST = "best_policy.mappo.zip"
FINAL = "final_policy.mappo.zip"
EVAL_SEED = 10**9  # evaluation encounters' seeds: EVAL_SEED + k, apart from training's
#: Keys of a MAPPO hyperparameter file besides :class:`MappoConfig`'s fields.
RUN_KEYS = ("scenario", "eval_every", "eval_episodes", "env_kwargs")


def load_mappo_hyperparams(path: Path | None) -> dict[str, Any]:
    """The mapping of a MAPPO hyperparameter file (default: the shipped ``mappo.yaml``)."""
    import yaml

    path = resolve_hyperparams_path(path) if path is not None else HYPERPARAMS_DIR / "mappo.yaml"
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise UserError(f"--hyperparams {path}: cannot read it as YAML "
                        f"({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise UserError(f"--hyperparams {path}: expected a mapping")
    return dict(data)


def evaluate(trainer: MappoTrainer, episodes: int, **overrides: Any) -> dict[str, float]:
    """Deterministic actor on ``episodes`` fixed encounters: the fraction with every agent at
    its goal, with any collision, and the mean agent return."""
    env = AcasTorchRLEnv(trainer.env.scenario, num_envs=episodes, seed=EVAL_SEED)
    td = env.reset()
    ret = torch.zeros(episodes, len(env.agents))
    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        for _ in range(env.scenario.max_steps + 1):
            trainer.actor(td)
            out = env.step(td)["next"]
            ret += out["agents", "reward"][..., 0]
            if out["done"].all():
                break
            td = out
    status = env.core.status[:, env.learners]
    return {"all_goal": float(np.mean((status == GOAL).all(1))),
            "any_collision": float(np.mean((status == COLLISION).any(1))),
            "mean_return": float(ret.mean())}


def _atomic_policy(trainer: MappoTrainer, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    save_policy(tmp, trainer.arch, trainer.actor, trainer.critic)
    os.replace(tmp, path)


def run_mappo(args: argparse.Namespace) -> int:
    """Train as ``args`` say (``acas-marl train`` options) and write the run directory."""
    if args.resume is not None:
        raise UserError("--resume: not implemented for --algo mappo/ippo yet")
    hp = load_mappo_hyperparams(args.hyperparams)
    run = {k: hp.pop(k) for k in RUN_KEYS if k in hp}
    hp["algo"] = args.algo
    if args.n_envs is not None:
        hp["num_envs"] = args.n_envs
    try:
        cfg = config_from_mapping(hp)
        if args.steps is not None:  # encounter steps, as SB3 counts timesteps
            per = cfg.num_envs * cfg.rollout_steps
            cfg = config_from_mapping({**hp, "iterations": max(1, math.ceil(args.steps / per))})
    except ValueError as exc:
        raise UserError(f"--hyperparams: {exc}") from None
    scenario_arg = args.scenario or run.get("scenario", "cooperative_pair")
    env_kwargs = dict(run.get("env_kwargs") or {})
    sc = resolve_scenario(scenario_arg, env_kwargs)
    seed = 0 if args.seed is None else int(args.seed)
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.out or f"runs/{sc.name}-{args.algo}-{stamp}-s{seed}")
    record = RunDirectory(run_dir)
    if record.is_run:
        raise UserError(f"--out {run_dir}: already holds a run; choose another directory")
    run_dir.mkdir(parents=True, exist_ok=True)
    record.save_scenario(sc)
    eval_every = int(run.get("eval_every", 10))
    eval_episodes = int(args.eval_episodes or run.get("eval_episodes", 256))
    record.write_config({
        "command": " ".join(sys.argv), "argv": sys.argv, "cwd": os.getcwd(),
        "algo": args.algo, "scenario": scenario_arg, "scenario_name": sc.name,
        "scenario_file": "scenario.yaml", "seed": seed, "hyperparams": dict(
            vars(cfg), hidden=list(cfg.hidden)), "eval_every": eval_every,
        "eval_episodes": eval_episodes, "eval_seeds": f"{EVAL_SEED} + k",
        "threads": 1, "versions": package_versions(),
        "started": _dt.datetime.now().isoformat(timespec="seconds")})
    trainer = MappoTrainer(sc, cfg, seed=seed)
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(record.file(TENSORBOARD)))
    evals = record.file("evaluations.csv")
    best: tuple[float, float] | None = None
    state: dict[str, Any] = {"iterations": 0, "agent_steps": 0, "best": None}

    def on_iteration(s: IterationStats) -> None:
        nonlocal best
        state["iterations"] = s.iteration + 1
        state["agent_steps"] += s.agent_steps
        for k in ("loss", "loss_objective", "loss_critic", "mean_return"):
            if math.isfinite(getattr(s, k)):
                writer.add_scalar(f"train/{k}", getattr(s, k), state["agent_steps"])
        writer.add_scalar("time/agent_steps_per_s", state["agent_steps"] / s.seconds,
                          state["agent_steps"])
        if (s.iteration + 1) % eval_every and s.iteration + 1 != cfg.iterations:
            return
        ev = evaluate(trainer, eval_episodes)
        for k, v in ev.items():
            writer.add_scalar(f"eval/{k}", v, state["agent_steps"])
        new = not evals.exists()
        with evals.open("a", newline="") as f:
            w = csv.writer(f)
            if new:
                w.writerow(["iteration", "agent_steps", *ev])
            w.writerow([s.iteration + 1, state["agent_steps"], *ev.values()])
        score = (ev["all_goal"], ev["mean_return"])
        if best is None or score > best:
            best = score
            _atomic_policy(trainer, record.file(BEST))
            state["best"] = {"iteration": s.iteration + 1, **ev}
        record.write_state(state)

    stats = trainer.train(on_iteration)
    writer.close()
    _atomic_policy(trainer, record.file(FINAL))
    state["seconds"] = stats[-1].seconds if stats else 0.0
    record.write_state(state)
    print(f"{args.algo}: {state['iterations']} iterations, {state['agent_steps']} agent steps "
          f"in {state['seconds']:.1f} s; best evaluation {state['best']}; run in {run_dir}")
    return 0
