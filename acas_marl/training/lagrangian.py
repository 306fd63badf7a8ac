"""Constrained PPO on Stable-Baselines3: a cost critic, cost advantages and a Lagrange multiplier.

The safety cost of a step is the core's ``cost`` (1 while an intruder is inside D_safe, see
:mod:`acas_marl.sim.core`); the cost of an episode is its sum (undiscounted, in steps). The
constraint is ``J_c = E[episode cost] <= cost_limit``. Two multiplier updates:

* ``ppo-lag`` (Ray, Achiam, Amodei 2019, "Benchmarking Safe Exploration in Deep RL"):
  projected gradient ascent, ``lambda <- max(0, lambda + lr * (J_c - d))``;
* ``pid-lag`` (Stooke, Achiam, Abbeel 2020, "Responsive Safety in RL by PID Lagrangian
  Methods", Algorithm 2): ``I <- max(0, I + K_i e)``, ``lambda = max(0, K_p e + I + K_d
  max(0, J_c - J_c_prev))`` with ``e = J_c - d``.

``J_c`` is the mean cost of the last ``cost_window`` finished training episodes, measured
before each policy update; the multiplier stays at ``lambda_init`` (0) for the first
``warmup_steps`` (a curriculum: the policy first learns to reach its goal, otherwise the early
random policy's large cost drives it to circle until the timeout). The policy loss is PPO's
clipped surrogate of the advantage ``(A_r - lambda A_c) / (1 + lambda)``, where ``A_r`` and
``A_c`` are the GAE advantages of reward and cost, each standardised over the whole rollout
(SB3's own per-minibatch normalisation is then skipped, so the ``1 / (1 + lambda)`` scale of
those papers is kept).

The cost critic is a separate network with its own Adam optimizer, kept outside
``model.policy``: the saved zip's ``policy.pth`` is exactly an SB3 ``ActorCriticPolicy``
(``acas-marl evaluate`` loads it with :func:`acas_marl.policy_file.load_safe`); the critic
and its optimizer travel beside it as ``cost_critic.pth`` / ``cost_optimizer.pth``, and the
multiplier's state as the plain-JSON attribute ``lagrange_state``.
"""

from __future__ import annotations

import csv
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.envs.vec_env import BatchedVecEnv
from acas_marl.errors import UserError
from acas_marl.policy_zip import load_tensors, one_line
from acas_marl.sim.core import O_COST

#: ``--algo`` values: SB3's PPO and the two constrained variants.
ALGOS = ("ppo", "ppo-lag", "pid-lag")
#: Settings of the ``lagrangian`` mapping of a hyperparameter file, with their defaults.
LAGRANGIAN_DEFAULTS: dict[str, float] = {
    "lambda_init": 0.0, "lambda_lr": 0.05, "kp": 0.05, "ki": 0.01, "kd": 0.05,
    "cost_gamma": 0.99, "cost_gae_lambda": 0.95, "cost_window": 100, "warmup_steps": 0,
}
#: Columns of ``RUN/safety.csv``, one row per policy update.
SAFETY_FIELDS = ("timesteps", "lambda", "ep_cost", "cost_limit", "cost_value", "cost_return",
                 "episodes")


# -- pieces with known values -----------------------------------------------------------------
def gae(rewards: np.ndarray, values: np.ndarray, episode_starts: np.ndarray,
        last_values: np.ndarray, dones: np.ndarray, gamma: float,
        lam: float) -> tuple[np.ndarray, np.ndarray]:
    """GAE(gamma, lambda) advantages and returns of a rollout, as SB3's ``RolloutBuffer``.

    Args:
        rewards, values, episode_starts: shape (n_steps, n_envs); ``episode_starts[t]`` is 1
            where step t began a new episode.
        last_values: value of the observation after the last step, shape (n_envs,).
        dones: 1 where the last step ended its episode, shape (n_envs,).

    Returns:
        (advantages, returns), both (n_steps, n_envs), ``returns = advantages + values``.
    """
    n = rewards.shape[0]
    adv = np.zeros_like(rewards, dtype=np.float64)
    last = np.zeros(rewards.shape[1:], dtype=np.float64)
    for t in reversed(range(n)):
        if t == n - 1:
            nonterminal, next_values = 1.0 - dones, last_values
        else:
            nonterminal, next_values = 1.0 - episode_starts[t + 1], values[t + 1]
        delta = rewards[t] + gamma * next_values * nonterminal - values[t]
        last = delta + gamma * lam * nonterminal * last
        adv[t] = last
    return adv, adv + values


class LagrangeMultiplier:
    """Ray et al. (2019): ``lambda <- max(0, lambda + lr (J_c - cost_limit))``."""

    def __init__(self, cost_limit: float, lambda_lr: float = 0.05,
                 lambda_init: float = 0.0) -> None:
        self.cost_limit = float(cost_limit)
        self.lr = float(lambda_lr)
        self.value = max(0.0, float(lambda_init))

    def update(self, ep_cost: float) -> float:
        """One ascent step from the measured mean episode cost; the new multiplier."""
        self.value = max(0.0, self.value + self.lr * (float(ep_cost) - self.cost_limit))
        return self.value

    def state(self) -> dict[str, float]:
        """Plain numbers to restore the multiplier with :meth:`load_state`."""
        return {"value": self.value}

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state`."""
        self.value = max(0.0, float(state.get("value", self.value)))


class PIDLagrangian:
    """Stooke et al. (2020), Algorithm 2 (without the EMA smoothing of the cost):
    ``I <- max(0, I + ki e)``, ``lambda = max(0, kp e + I + kd max(0, J_c - J_prev))``."""

    def __init__(self, cost_limit: float, kp: float = 0.05, ki: float = 0.01, kd: float = 0.05,
                 lambda_init: float = 0.0) -> None:
        self.cost_limit = float(cost_limit)
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.integral = max(0.0, float(lambda_init))
        self.previous: float | None = None
        self.value = self.integral

    def update(self, ep_cost: float) -> float:
        """One PID step from the measured mean episode cost; the new multiplier."""
        j = float(ep_cost)
        error = j - self.cost_limit
        self.integral = max(0.0, self.integral + self.ki * error)
        deriv = 0.0 if self.previous is None else max(0.0, j - self.previous)
        self.previous = j
        self.value = max(0.0, self.kp * error + self.integral + self.kd * deriv)
        return self.value

    def state(self) -> dict[str, float | None]:
        """Plain numbers to restore the controller with :meth:`load_state`."""
        return {"value": self.value, "integral": self.integral, "previous": self.previous}

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state`."""
        self.value = float(state.get("value", self.value))
        self.integral = float(state.get("integral", self.integral))
        prev = state.get("previous")
        self.previous = None if prev is None else float(prev)


def make_multiplier(algo: str, cost_limit: float,
                    settings: Mapping[str, float]) -> LagrangeMultiplier | PIDLagrangian:
    """The multiplier of ``algo`` ("ppo-lag" or "pid-lag")."""
    s = {**LAGRANGIAN_DEFAULTS, **settings}
    if algo == "pid-lag":
        return PIDLagrangian(cost_limit, s["kp"], s["ki"], s["kd"], s["lambda_init"])
    return LagrangeMultiplier(cost_limit, s["lambda_lr"], s["lambda_init"])


def lagrangian_settings(hp: Mapping[str, Any], where: str) -> tuple[float, dict[str, float]]:
    """``cost_limit`` and the ``lagrangian`` mapping of a hyperparameter file, checked.

    Raises:
        UserError: a missing or negative cost limit, an unknown or non-numeric setting.
    """
    limit = hp.get("cost_limit", None)
    if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not limit >= 0 \
            or not np.isfinite(limit):
        raise UserError(f"{where}: a constrained algorithm needs cost_limit, a number >= 0 "
                        f"(mean steps per episode inside D_safe), got {limit!r}")
    raw = hp.get("lagrangian") or {}
    if not isinstance(raw, Mapping):
        raise UserError(f"{where}: lagrangian must be a mapping, got {type(raw).__name__}")
    out: dict[str, float] = {}
    for key, value in raw.items():
        if key not in LAGRANGIAN_DEFAULTS:
            raise UserError(f"{where}: lagrangian: unknown key {key!r}; valid: "
                            f"{', '.join(LAGRANGIAN_DEFAULTS)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0 \
                or not np.isfinite(value):
            raise UserError(f"{where}: lagrangian.{key} must be a number >= 0, got {value!r}")
        out[key] = float(value)
    for key in ("cost_gamma", "cost_gae_lambda"):
        if out.get(key, 0.0) > 1:
            raise UserError(f"{where}: lagrangian.{key} must lie in [0, 1], got {out[key]}")
    if int(out.get("cost_window", 1)) < 1:
        raise UserError(f"{where}: lagrangian.cost_window must be at least 1")
    return float(limit), out


def _batched(env: Any) -> BatchedVecEnv | None:
    """The BatchedVecEnv under SB3 VecEnv wrappers, if the env is one."""
    while env is not None and not isinstance(env, BatchedVecEnv):
        env = getattr(env, "venv", None)
    return env


# -- the algorithm ----------------------------------------------------------------------------
def make_lagrangian_ppo(algo: str, env: Any, cost_limit: float,
                        settings: Mapping[str, float], log_path: Path | None = None,
                        **ppo_kwargs: Any) -> Any:
    """A constrained PPO (``algo`` "ppo-lag" or "pid-lag") on ``env``; ``ppo_kwargs`` go to
    SB3's ``PPO`` (``policy`` defaults to ``"MlpPolicy"``); ``log_path`` gets one CSV row per
    update (:data:`SAFETY_FIELDS`)."""
    cls = lagrangian_ppo_class()
    ppo_kwargs.setdefault("policy", "MlpPolicy")
    return cls(env=env, algo=algo, cost_limit=cost_limit, lagrangian=dict(settings),
               safety_log=None if log_path is None else str(log_path), **ppo_kwargs)


_CLASS: Any = None


def lagrangian_ppo_class() -> Any:
    """The ``LagrangianPPO`` class (SB3 and torch are imported on first use only)."""
    global _CLASS
    if _CLASS is None:
        _CLASS = _define()
    return _CLASS


def _define() -> Any:
    import torch as th
    from stable_baselines3 import PPO
    from torch import nn

    class LagrangianPPO(PPO):
        """SB3 PPO with a cost critic, cost GAE and a Lagrange multiplier (module docstring).

        Args:
            algo: "ppo-lag" (Ray et al.) or "pid-lag" (Stooke et al.).
            cost_limit: the bound on the mean episode cost (steps inside D_safe).
            lagrangian: :data:`LAGRANGIAN_DEFAULTS` overrides.
            safety_log: CSV file to append one row per update to, or None.
            **kwargs: SB3 ``PPO`` arguments.
        """

        def __init__(self, *args: Any, algo: str = "ppo-lag", cost_limit: float = 0.0,
                     lagrangian: Mapping[str, float] | None = None,
                     safety_log: str | None = None, **kwargs: Any) -> None:
            self.algo = algo
            self.cost_limit = float(cost_limit)
            self.lagrangian = {**LAGRANGIAN_DEFAULTS, **(lagrangian or {})}
            self.safety_log = safety_log
            self.multiplier = make_multiplier(algo, self.cost_limit, self.lagrangian)
            self.lagrange_state: dict[str, Any] = self.multiplier.state()
            super().__init__(*args, **kwargs)

        def _setup_model(self) -> None:
            super()._setup_model()
            obs_dim = int(np.prod(self.observation_space.shape or (1,)))
            arch = self.policy_kwargs.get("net_arch", None)
            hidden = [64, 64]
            if isinstance(arch, dict):
                hidden = list(arch.get("vf", hidden))
            elif isinstance(arch, list) and arch:
                hidden = list(arch)
            layers: list[nn.Module] = []
            width = obs_dim
            for h in hidden:
                layers += [nn.Linear(width, h), nn.Tanh()]
                width = h
            layers.append(nn.Linear(width, 1))
            self.cost_critic = nn.Sequential(*layers).to(self.device)
            self.cost_optimizer = th.optim.Adam(self.cost_critic.parameters(),
                                                lr=float(self.lr_schedule(1.0)), eps=1e-5)
            n, e = self.n_steps, self.n_envs
            self._costs = np.zeros((n, e), dtype=np.float64)
            self._ep_cost_now = np.zeros(e, dtype=np.float64)
            self.ep_cost_buffer: deque[float] = deque(
                maxlen=int(self.lagrangian["cost_window"]))
            self._collecting = False
            self.cost_advantages = np.zeros((n, e))
            self.cost_returns = np.zeros((n, e))

        # -- saving: the cost critic beside the policy, never in policy.pth --------------------
        def _excluded_save_params(self) -> list[str]:
            return [*super()._excluded_save_params(), "cost_critic", "cost_optimizer",
                    "multiplier", "ep_cost_buffer", "_costs", "_ep_cost_now", "_collecting",
                    "cost_advantages", "cost_returns"]

        def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
            state_dicts, other = super()._get_torch_save_params()
            return [*state_dicts, "cost_critic", "cost_optimizer"], other

        def restore_multiplier(self, state: Mapping[str, Any]) -> None:
            """Set the multiplier's state (from a checkpoint's ``lagrange_state``)."""
            self.multiplier.load_state(state)
            self.lagrange_state = self.multiplier.state()

        # -- rollouts ------------------------------------------------------------------------
        def cost_values(self, obs: np.ndarray) -> np.ndarray:
            """The cost critic's values of a batch of observations, shape (B,)."""
            with th.no_grad():
                x = th.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
                return self.cost_critic(x.reshape(x.shape[0], -1)).squeeze(-1).cpu().numpy()

        def _step_costs(self, infos: list[dict[str, Any]], dones: np.ndarray) -> np.ndarray:
            venv = _batched(self.env)
            if venv is not None and not venv.full_info:
                costs = venv.core.O[:, venv.agent_index, O_COST].astype(np.float64)
                for k in np.flatnonzero(dones).tolist():  # rows reset: their last step's info
                    costs[k] = float(infos[k].get("cost", 0.0))
                return costs
            return np.asarray([float(i.get("cost", 0.0)) for i in infos])

        def _update_info_buffer(self, infos: list[dict[str, Any]],
                                dones: np.ndarray | None = None) -> None:
            super()._update_info_buffer(infos, dones)
            if not self._collecting or dones is None:
                return
            costs = self._step_costs(infos, dones)
            self._ep_cost_now += costs
            for k in np.flatnonzero(dones).tolist():
                self.ep_cost_buffer.append(float(self._ep_cost_now[k]))
                self._ep_cost_now[k] = 0.0
                info = infos[k]
                if info.get("TimeLimit.truncated") and info.get("terminal_observation") is not None:
                    costs[k] += self.lagrangian["cost_gamma"] * float(
                        self.cost_values(info["terminal_observation"][None])[0])
            self._costs[self.rollout_buffer.pos] = costs

        def collect_rollouts(self, env: Any, callback: Any, rollout_buffer: Any,
                             n_rollout_steps: int) -> bool:
            self._costs[:] = 0.0
            self._collecting = True
            try:
                ok = super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
            finally:
                self._collecting = False
            if not ok:
                return False
            buf = rollout_buffer
            obs = buf.observations.reshape(self.n_steps * self.n_envs, -1)
            values = self.cost_values(obs).reshape(self.n_steps, self.n_envs)
            last = self.cost_values(np.asarray(self._last_obs))
            self.cost_advantages, self.cost_returns = gae(
                self._costs, values, buf.episode_starts, last,
                np.asarray(self._last_episode_starts, dtype=np.float64),
                self.lagrangian["cost_gamma"], self.lagrangian["cost_gae_lambda"])
            return True

        # -- the update ------------------------------------------------------------------------
        def _fit_cost_critic(self) -> float:
            obs = th.as_tensor(self.rollout_buffer.observations.reshape(
                self.n_steps * self.n_envs, -1), dtype=th.float32, device=self.device)
            target = th.as_tensor(self.cost_returns.reshape(-1), dtype=th.float32,
                                  device=self.device)
            n = obs.shape[0]
            loss = th.zeros(())
            for _ in range(self.n_epochs):
                perm = th.randperm(n, device=self.device)
                for start in range(0, n, self.batch_size):
                    idx = perm[start:start + self.batch_size]
                    loss = ((self.cost_critic(obs[idx]).squeeze(-1) - target[idx]) ** 2).mean()
                    self.cost_optimizer.zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(self.cost_critic.parameters(), self.max_grad_norm)
                    self.cost_optimizer.step()
            return float(loss.item())

        def train(self) -> None:
            ep_cost = (float(np.mean(self.ep_cost_buffer)) if self.ep_cost_buffer
                       else float("nan"))
            if self.ep_cost_buffer and self.num_timesteps > self.lagrangian["warmup_steps"]:
                lam = self.multiplier.update(ep_cost)
            else:
                lam = self.multiplier.value
            self.lagrange_state = self.multiplier.state()
            buf = self.rollout_buffer
            a_r = buf.advantages
            a_c = self.cost_advantages
            a_r = (a_r - a_r.mean()) / (a_r.std() + 1e-8)
            a_c = (a_c - a_c.mean()) / (a_c.std() + 1e-8) if a_c.std() > 1e-8 else 0.0 * a_c
            buf.advantages = ((a_r - lam * a_c) / (1.0 + lam)).astype(np.float32)
            cost_value = float(self.cost_values(
                buf.observations.reshape(self.n_steps * self.n_envs, -1)).mean())
            cost_loss = self._fit_cost_critic()
            normalize = self.normalize_advantage
            self.normalize_advantage = False
            try:
                super().train()
            finally:
                self.normalize_advantage = normalize
            row = {"timesteps": self.num_timesteps, "lambda": lam, "ep_cost": ep_cost,
                   "cost_limit": self.cost_limit, "cost_value": cost_value,
                   "cost_return": float(self.cost_returns.mean()),
                   "episodes": len(self.ep_cost_buffer)}
            for key in ("lambda", "ep_cost", "cost_value", "cost_limit"):
                self.logger.record(f"safe/{key}", row[key])
            self.logger.record("safe/cost_value_loss", cost_loss)
            if self.safety_log is not None:
                path = Path(self.safety_log)
                new = not path.exists()
                with open(path, "a", newline="") as f:
                    w = csv.DictWriter(f, fieldnames=SAFETY_FIELDS)
                    if new:
                        w.writeheader()
                    w.writerow(row)

    return LagrangianPPO


# -- building and restoring (acas-marl train, --resume) ---------------------------------------
def resolve_algo(cli: str | None, hp: Mapping[str, Any], where: str) -> str:
    """``--algo`` if given, else the hyperparameter file's ``algo``, else "ppo"; a constrained
    algorithm's ``cost_limit`` and ``lagrangian`` settings are checked here.

    Raises:
        UserError: an unknown algorithm, or bad constraint settings.
    """
    algo = cli if cli is not None else hp.get("algo", "ppo")
    if algo not in ALGOS:
        raise UserError(f"{where}: algo must be one of {list(ALGOS)}, got {algo!r}")
    if algo != "ppo":
        lagrangian_settings(hp, where)
    return str(algo)


def build_model(algo: str, env: Any, seed: int | None, run_dir: Path,
                ppo_kwargs: Mapping[str, Any], hp: Mapping[str, Any], where: str) -> Any:
    """The model ``acas-marl train`` trains: SB3 ``PPO("MlpPolicy")`` for "ppo", else the
    constrained PPO (cost limit and settings from ``hp``; ``RUN/safety.csv`` its log), on
    the CPU with TensorBoard in ``RUN/tb``."""
    common: dict[str, Any] = {"seed": seed, "device": "cpu",
                              "tensorboard_log": str(run_dir / "tb"), **ppo_kwargs}
    if algo == "ppo":
        from stable_baselines3 import PPO

        return PPO("MlpPolicy", env, **common)
    if algo not in ALGOS:
        raise UserError(f"{where}: algo must be one of {list(ALGOS)}, got {algo!r}")
    limit, settings = lagrangian_settings(hp, where)
    return make_lagrangian_ppo(algo, env, limit, settings, log_path=run_dir / "safety.csv",
                               **common)


def restore_extras(model: Any, archive: Any, path: Path, data: Mapping[str, Any]) -> None:
    """Give a constrained PPO its checkpoint's cost critic, cost optimizer and multiplier
    (tensors with ``torch.load(weights_only=True)``, the multiplier from plain JSON);
    nothing for SB3's PPO.

    Raises:
        UserError: the checkpoint lacks them or they do not fit.
    """
    if not hasattr(model, "cost_critic"):
        return
    try:
        model.cost_critic.load_state_dict(load_tensors(archive, path, "cost_critic.pth"),
                                          strict=True)
        model.cost_optimizer.load_state_dict(load_tensors(archive, path, "cost_optimizer.pth"))
    except (RuntimeError, ValueError, KeyError, TypeError) as exc:
        raise UserError(f"checkpoint {str(path)!r}: its cost critic does not fit the run "
                        f"({one_line(f'{type(exc).__name__}: {exc}', 160)})") from None
    state = data.get("lagrange_state")
    if isinstance(state, Mapping):
        model.restore_multiplier(state)
