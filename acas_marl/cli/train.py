"""``acas-marl train``: PPO on the single-agent env, the paper's protocol by default
(:mod:`acas_marl.training.trainer`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from acas_marl.envs.single_agent import ENV_ID
from acas_marl.seeding import TRAIN_SEED_LIMIT
from acas_marl.sim.scenario_parse import HEADING_ENCODINGS
from acas_marl.training.hyperparams import (
    DEFAULT_CHECKPOINT_FREQ,
    PAPER_EVAL_EPISODES,
    PAPER_EVAL_FREQ,
    PAPER_STEPS,
    TIMEOUT_MODES,
)
from acas_marl.training.trainer import run

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=None,
                        help="scenario name or YAML path (default: the hyperparameter file's "
                             "scenario, else paper)")
    parser.add_argument("--steps", type=int, default=None,
                        help=f"environment steps in total (default: {PAPER_STEPS} = 2^20, "
                             "or the hyperparameter file's n_timesteps)")
    parser.add_argument("--n-envs", type=int, default=None,
                        help="parallel training environments (default: 1, or the file's n_envs)")
    parser.add_argument("--seed", type=int, default=None,
                        help=f"training seed in [0, {TRAIN_SEED_LIMIT} - n_envs] (default: 0)")
    parser.add_argument("--hyperparams", type=Path, default=None, metavar="YAML",
                        help="PPO hyperparameters, rl-baselines3-zoo style: a mapping keyed by "
                             f"env id ({ENV_ID}) or a flat mapping, or the name of a shipped "
                             "file (replication: the shipped policy's settings; fast: the same "
                             "result in about a minute; default: SB3's "
                             "defaults, as in the paper)")
    parser.add_argument("--heading-encoding", choices=HEADING_ENCODINGS, default=None,
                        help="observation heading encoding (default: the scenario's; the "
                             "paper's is psi/360)")
    parser.add_argument("--timeout", choices=TIMEOUT_MODES, default=None,
                        help="episodes that run out of time: 'bootstrap' (SB3's default for "
                             "Gymnasium truncation: the value of the last state is added) or "
                             "'terminal' (no bootstrap: the 10 s limit is part of the task, as "
                             "in the paper's Gym env) (default: bootstrap, or the file's "
                             "timeout)")
    parser.add_argument("--vec", choices=("dummy", "batched"), default=None,
                        help="vectorisation: SB3 DummyVecEnv or acas_marl's batched VecEnv "
                             "(default: dummy, or the hyperparameter file's vec)")
    parser.add_argument("--algo", choices=("ppo", "ppo-lag", "pid-lag", "mappo", "ippo"),
                        default=None,
                        help="ppo (SB3's), or constrained PPO with a Lagrange multiplier on the "
                             "mean episode cost (steps inside D_safe) against the file's "
                             "cost_limit: ppo-lag (Ray et al. 2019) or pid-lag (Stooke et al. "
                             "2020); docs/safe_rl.md; or mappo / ippo on the native TorchRL env "
                             "(extra [torchrl], hyperparams/mappo.yaml; default: ppo, or the "
                             "file's algo)")
    parser.add_argument("--eval-freq", type=int, default=None,
                        help=f"evaluate every this many steps (default: {PAPER_EVAL_FREQ})")
    parser.add_argument("--eval-episodes", type=int, default=None,
                        help=f"episodes per evaluation (default: {PAPER_EVAL_EPISODES})")
    parser.add_argument("--checkpoint-freq", type=int, default=None,
                        help=f"checkpoint every this many steps (default: "
                             f"{DEFAULT_CHECKPOINT_FREQ})")
    parser.add_argument("--out", type=Path, default=None, metavar="RUN_DIR",
                        help="run directory (default: runs/<scenario>-<timestamp>-s<seed>)")
    parser.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                        help="continue the run in RUN_DIR from its last checkpoint, keeping its "
                             "timestep count (--steps may raise the total)")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch CPU threads (default: 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")

