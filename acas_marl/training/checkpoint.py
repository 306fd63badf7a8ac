"""Resuming a training run from its checkpoint without unpickling the checkpoint.

The checkpoint is an SB3 zip (:mod:`acas_marl.policy_zip` reads it); the PPO is rebuilt from
the run's own record (its ``config.json``) and gets the checkpoint's weights, optimizer state
and counters.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from acas_marl.errors import UserError
from acas_marl.policy_zip import (
    algorithm_of,
    load_tensors,
    one_line,
    open_zip,
    read_data,
    state_dict,
)
from acas_marl.training.hyperparams import ppo_kwargs
from acas_marl.training.lagrangian import build_model, restore_extras


def load_checkpoint(path: str | Path, env: Any, config: Mapping[str, Any],
                    run_dir: Path) -> Any:
    """A PPO that continues a run from its checkpoint ``path``, without unpickling.

    The PPO is built as ``acas-marl train`` built it (``MlpPolicy``, the class of the run's
    ``algo`` (:func:`acas_marl.training.lagrangian.build_model`), the hyperparameters and
    seed of the run's ``config.json``, ``RUN/tb``); the checkpoint gives the policy weights
    and optimizer state (``torch.load(weights_only=True)``) and, from its plain JSON, the
    timestep, update and episode counters. What ``PPO.load`` would also restore is either
    reset by ``learn`` anyway (last observation, episode starts) or only logged (the window of
    recent episode rewards, which restarts empty).

    Raises:
        UserError: the checkpoint is not a PPO zip of plain tensors that fits the run.
    """
    p = Path(path)
    where = f"checkpoint {str(p)!r}"
    data = read_data(p)
    if algorithm_of(data) != "PPO":
        raise UserError(f"{where} is not a PPO model")
    counters: dict[str, int] = {}
    for key in ("num_timesteps", "_n_updates", "_episode_num"):
        value = data.get(key, 0)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise UserError(f"{where}: {key} is not a non-negative integer")
        counters[key] = value
    hp = config.get("hyperparams") or {}
    if not isinstance(hp, Mapping):
        raise UserError(f"{run_dir / 'config.json'}: hyperparams is not a mapping")
    where_hp = f"{run_dir / 'config.json'}: hyperparams"
    model = build_model(str(config.get("algo", "ppo")), env, config.get("seed"), run_dir,
                        ppo_kwargs(hp, where_hp), hp, where_hp)
    with open_zip(p) as archive:
        state = state_dict(archive, p)
        optimizer = load_tensors(archive, p, "policy.optimizer.pth")
    try:
        model.policy.load_state_dict(state, strict=True)
        model.policy.optimizer.load_state_dict(optimizer)
    except (RuntimeError, ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{where} does not fit the run's policy "
                        f"({one_line(f'{type(exc).__name__}: {exc}', 160)})") from None
    with open_zip(p) as archive:
        restore_extras(model, archive, p, data)
    model.num_timesteps = counters["num_timesteps"]
    model._n_updates = counters["_n_updates"]
    model._episode_num = counters["_episode_num"]
    return model
