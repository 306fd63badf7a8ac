"""Seed ranges: training, evaluation during training and Monte-Carlo evaluation never share an
encounter.

An encounter is a pure function of its reset seed (``AcasParallelEnv.reset(seed=s)`` draws
``scenario.sample_encounter(gymnasium.utils.seeding.np_random(s)[0])``), so disjoint seed
ranges give disjoint random streams:

* training with ``--seed S`` resets its ``n_envs`` environments once with seeds
  ``S, S + 1, ..., S + n_envs - 1`` (SB3's convention) and continues their generators;
  ``S + n_envs <= TRAIN_SEED_LIMIT`` is enforced;
* evaluation episode ``k`` of ``acas-marl evaluate --seed S`` is reset with
  ``eval_seeds(S, n)[k] = EVAL_SEED_BASE * (1 + S) + k`` (>= 10^9);
* the periodic evaluation inside ``acas-marl train --seed S`` resets its ``j``-th episode
  (counted over the whole run) with ``callback_seeds(S, n)[j] = CALLBACK_SEED_BASE
  + EVAL_SEED_BASE * S + j``, above every ``eval_seeds`` value of a seed ``< TRAIN_SEED_LIMIT``.
"""

from __future__ import annotations

import numpy as np

#: Training seeds (and ``seed + n_envs``) stay below this.
TRAIN_SEED_LIMIT = 10**9
#: ``eval_seeds(S, n) = EVAL_SEED_BASE * (1 + S) + arange(n)``.
EVAL_SEED_BASE = 10**9
#: Seeds of the evaluation episodes run during training (see the module docstring).
CALLBACK_SEED_BASE = 2 * 10**18


def eval_seeds(seed: int, n: int) -> np.ndarray:
    """Reset seeds of the ``n`` Monte-Carlo evaluation episodes of ``--seed seed``, int64."""
    _check(seed, n)
    return EVAL_SEED_BASE * (1 + seed) + np.arange(n, dtype=np.int64)


def callback_seeds(seed: int, n: int, start: int = 0) -> np.ndarray:
    """Reset seeds of evaluation episodes ``start .. start + n - 1`` of training run ``seed``."""
    _check(seed, n)
    if start < 0 or start + n > EVAL_SEED_BASE:
        raise ValueError(f"callback episodes must lie in [0, {EVAL_SEED_BASE}), got start={start}")
    return CALLBACK_SEED_BASE + EVAL_SEED_BASE * seed + start + np.arange(n, dtype=np.int64)


def _check(seed: int, n: int) -> None:
    if not 0 <= seed < TRAIN_SEED_LIMIT:
        raise ValueError(f"seed must be in [0, {TRAIN_SEED_LIMIT}), got {seed}")
    if not 0 <= n <= EVAL_SEED_BASE:
        raise ValueError(f"the number of episodes must be in [0, {EVAL_SEED_BASE}], got {n}")
