"""MAPPO and IPPO on the native batched TorchRL env (extra ``[torchrl]``).

Both train one actor shared by every learning aircraft (TorchRL's ``MultiAgentMLP`` with
``share_params=True``, a ``TanhNormal`` policy on [-1, 1] with a state-independent scale) with
TorchRL's ``ClipPPOLoss`` and ``GAE`` on :class:`acas_marl.torchrl.AcasTorchRLEnv`. They
differ in the critic:

* ``mappo``: centralised (``MultiAgentMLP(centralized=True)``): agent a's value sees every
  aircraft's observation. With ``critic_share_params=True`` (the default) one network gives
  the same team value to all agents, which is the value of a ``reward_mode: shared``
  scenario; ``False`` gives each agent its own head on the joint input.
* ``ippo``: per agent (``centralized=False``): agent a's value sees only its own observation.

Finished agents: the env's ``("agents", "mask")`` is True while an agent flies, so an agent's
transition at step t is real iff its mask at t is True. Transitions after an agent's end are
left out of every loss term and of the advantage normalisation; the agent's done flag on its
last real transition cuts GAE's recursion there (``terminated`` does not bootstrap,
``truncated`` bootstraps from the value of its final observation); and the centralised critic
sees a finished agent's observation as zeros, so what a finished aircraft "observes" does not
move the values of those still flying.

Importing this module needs torch, torchrl and tensordict: ``pip install acas_marl[torchrl]``.
"""

from __future__ import annotations

import dataclasses
import inspect
import io
import json
import pickle
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule, TensorDictSequential
from torch import nn

try:  # torchrl >= 0.15 names the single-process collector Collector
    from torchrl.collectors import Collector
except ImportError:  # pragma: no cover - older torchrl
    from torchrl.collectors import SyncDataCollector as Collector
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from acas_marl.errors import UserError
from acas_marl.policy_file import MAPPO_POLICY_FORMAT
from acas_marl.torchrl import AcasTorchRLEnv

#: The two algorithms: centralised or per-agent critic.
ALGOS = ("mappo", "ippo")
#: How GAE treats an agent that ran out of time (as SB3 training's ``timeout``).
TIMEOUT_MODES = ("bootstrap", "terminal")
#: Whose rewards an agent's advantage holds (:func:`team_credit`).
CREDIT_MODES = ("agent", "team")
G = "agents"  # the env's group


@dataclass(frozen=True)
class MappoConfig:
    """The hyperparameters of one MAPPO / IPPO run (``hyperparams/mappo.yaml`` names them)."""

    algo: str = "mappo"
    num_envs: int = 256            # encounters stepped together
    rollout_steps: int = 64        # env steps per encounter per iteration
    iterations: int = 100          # collect + update rounds
    epochs: int = 4                # passes over each batch
    minibatches: int = 4           # per epoch
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coef: float = 0.0
    critic_coef: float = 1.0
    max_grad_norm: float = 0.5
    hidden: tuple[int, ...] = (64, 64)
    log_std_init: float = -1.0
    reward_scale: float = 0.01     # rewards times this in GAE and the critic (terminal +-1000)
    critic_share_params: bool = True
    #: ``"terminal"``: an agent that runs out of time is not bootstrapped (the limit is part of
    #: the task: the observation holds t / T); ``"bootstrap"``: from its final state's value.
    timeout: str = "terminal"
    #: ``"agent"``: each agent's own rewards until its own end; ``"team"``: every agent is
    #: credited with the team's rewards until the encounter ends (:func:`team_credit`).
    credit: str = "agent"

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo: expected one of {ALGOS}, found {self.algo!r}")
        if self.credit not in CREDIT_MODES:
            raise ValueError(f"credit: expected one of {CREDIT_MODES}, found {self.credit!r}")
        if self.timeout not in TIMEOUT_MODES:
            raise ValueError(f"timeout: expected one of {TIMEOUT_MODES}, found "
                             f"{self.timeout!r}")
        for k in ("num_envs", "rollout_steps", "iterations", "epochs", "minibatches"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{k}: expected a positive integer, found {v!r}")
        if not self.hidden or any(isinstance(h, bool) or not isinstance(h, int) or h < 1
                                  for h in self.hidden):
            raise ValueError(f"hidden: expected positive integer layer sizes, found "
                             f"{self.hidden!r}")

    def architecture(self, n_agents: int, obs_dim: int) -> dict[str, Any]:
        """Everything needed to rebuild the networks (a policy file's JSON half)."""
        return {"algo": self.algo, "n_agents": n_agents, "obs_dim": obs_dim,
                "hidden": list(self.hidden), "log_std_init": self.log_std_init,
                "critic_share_params": self.critic_share_params}


# -- networks ---------------------------------------------------------------------------------
def _mlp(n_agents: int, obs_dim: int, out: int, hidden: tuple[int, ...], centralized: bool,
         share: bool) -> MultiAgentMLP:
    return MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=out, n_agents=n_agents,
                         centralized=centralized, share_params=share, depth=len(hidden),
                         num_cells=list(hidden), activation_class=nn.Tanh)


class _MaskObservations(nn.Module):
    """Zeros the observations of agents that are not flying (the critic's input)."""

    def forward(self, obs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return obs * mask.unsqueeze(-1).to(obs.dtype)


def build_actor(arch: dict[str, Any]) -> ProbabilisticActor:
    """The shared actor: per agent, its own observation -> TanhNormal on [-1, 1]."""
    n, d, hidden = int(arch["n_agents"]), int(arch["obs_dim"]), tuple(arch["hidden"])
    net = nn.Sequential(
        _mlp(n, d, 1, hidden, centralized=False, share=True),
        AddStateIndependentNormalScale(1, init_value=float(torch.exp(
            torch.tensor(float(arch["log_std_init"]))))),
    )
    module = TensorDictModule(net, in_keys=[(G, "observation")],
                              out_keys=[(G, "loc"), (G, "scale")])
    return ProbabilisticActor(
        module, in_keys=[(G, "loc"), (G, "scale")], out_keys=[(G, "action")],
        distribution_class=TanhNormal, distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True, log_prob_key=(G, "sample_log_prob"))


def build_critic(arch: dict[str, Any]) -> TensorDictSequential:
    """The critic: centralised over every agent's (masked) observation for MAPPO, per agent
    for IPPO; writes ``("agents", "state_value")``."""
    n, d, hidden = int(arch["n_agents"]), int(arch["obs_dim"]), tuple(arch["hidden"])
    central = arch["algo"] == "mappo"
    share = bool(arch["critic_share_params"]) if central else True
    return TensorDictSequential(
        TensorDictModule(_MaskObservations(), in_keys=[(G, "observation"), (G, "critic_mask")],
                         out_keys=[(G, "critic_input")]),
        TensorDictModule(_mlp(n, d, 1, hidden, centralized=central, share=share),
                         in_keys=[(G, "critic_input")], out_keys=[(G, "state_value")]),
    )


def build_loss(actor: ProbabilisticActor, critic: TensorDictSequential,
               cfg: MappoConfig) -> ClipPPOLoss:
    """TorchRL's ClipPPOLoss (unreduced: :func:`masked_loss` averages over real transitions)
    with its GAE value estimator on the group's keys."""
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic,
                       clip_epsilon=cfg.clip_epsilon, entropy_bonus=cfg.entropy_coef > 0,
                       entropy_coeff=cfg.entropy_coef, critic_coeff=cfg.critic_coef,
                       normalize_advantage=False, reduction="none")
    loss.set_keys(reward=(G, "reward"), action=(G, "action"),
                  sample_log_prob=(G, "sample_log_prob"), value=(G, "state_value"),
                  done=(G, "done"), terminated=(G, "terminated"),
                  advantage=(G, "advantage"), value_target=(G, "value_target"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=cfg.gamma, lmbda=cfg.gae_lambda)
    return loss


# -- the masked objective ---------------------------------------------------------------------
def real(td: TensorDictBase) -> torch.Tensor:
    """(..., n_agents) bool: which agent transitions are real (the agent flew in them)."""
    return td.get((G, "mask"))


def set_critic_mask(data: TensorDictBase) -> TensorDictBase:
    """``("agents", "critic_mask")`` at t and at ``"next"``: the step's mask, i.e. whether the
    agent flew in transition t. The next state of an agent's last transition is its final
    real observation (a truncated agent bootstraps from its value), so it is kept; every
    state after that is zeroed in the critic's input."""
    m = real(data)
    data.set((G, "critic_mask"), m)
    data.set(("next", G, "critic_mask"), m.clone())
    return data


def team_credit(data: TensorDictBase, timeout: str) -> TensorDictBase:
    """Rewrite ``data`` (in place) so that GAE credits every agent with the team's return:
    each agent's reward becomes the sum of the step's real rewards of all agents, and its
    done and terminated flags the encounter's (every agent finished). An agent's rows after
    its end stay masked out of the losses, but GAE runs through them, so the advantage of
    an early action includes what the team earns after the agent finished (e.g. a partner's
    later goal). The critic's next-state input hides an agent from the step after which it
    no longer flies."""
    r = data.get(("next", G, "reward"))
    done = data.get(("next", G, "done"))
    m = real(data)
    data.set(("next", G, "critic_mask"), m & ~done[..., 0])
    data.set(("next", G, "reward"), r.sum(-2, keepdim=True).expand_as(r).clone())
    root_done = data.get(("next", "done")).unsqueeze(-2).expand_as(done)
    root_term = (root_done if timeout == "terminal"
                 else data.get(("next", "terminated")).unsqueeze(-2).expand_as(done))
    data.set(("next", G, "done"), root_done.clone())
    data.set(("next", G, "terminated"), root_term.clone())
    return data


def advantages(loss: ClipPPOLoss, data: TensorDictBase, reward_scale: float = 1.0,
               timeout: str = "bootstrap", credit: str = "agent") -> TensorDictBase:
    """GAE advantages and value targets into ``data`` (batch (E, T); its rewards scaled by
    ``reward_scale`` in place), the advantage normalised over the real transitions only
    (zero elsewhere). ``timeout="terminal"`` marks truncated agents terminated (in place), so
    GAE does not bootstrap them; ``credit="team"``: :func:`team_credit`."""
    set_critic_mask(data)
    if credit == "team":
        team_credit(data, timeout)
    elif timeout == "terminal":
        key = ("next", G, "terminated")
        data.set(key, data.get(key) | data.get(("next", G, "truncated")))
    if reward_scale != 1.0:
        key = ("next", G, "reward")
        data.set(key, data.get(key) * reward_scale)
    with torch.no_grad():
        loss.value_estimator(data, params=loss.critic_network_params,
                             target_params=loss.target_critic_network_params)
        adv = data.get((G, "advantage"))
        m = real(data).unsqueeze(-1).expand_as(adv)
        mean = adv[m].mean()
        std = adv[m].std() if int(m.sum()) > 1 else torch.ones(())
        data.set((G, "advantage"), torch.where(m, (adv - mean) / (std + 1e-8),
                                               torch.zeros_like(adv)))
    return data


def masked_loss(loss: ClipPPOLoss, batch: TensorDictBase) -> dict[str, torch.Tensor]:
    """ClipPPOLoss's terms, each averaged over the real agent transitions of ``batch``.

    The entries of transitions that are not real (observation, action, log-probability,
    advantage, value target) are replaced by zeros first, so whatever they hold (the actions
    of a finished agent, even a NaN) cannot reach the loss or its gradients."""
    m = real(batch)
    batch = batch.clone(recurse=False)
    g = batch.get(G).clone(recurse=False)
    for k in ("observation", "action", "sample_log_prob", "advantage", "value_target"):
        x = g.get(k)
        g.set(k, torch.where(m.reshape(*m.shape, *[1] * (x.dim() - m.dim())), x,
                             torch.zeros_like(x)))
    batch.set(G, g)
    out = loss(batch)
    denom = m.sum().clamp_min(1)

    def mean(x: torch.Tensor) -> torch.Tensor:
        while x.dim() > m.dim():  # (..., n, 1) -> (..., n)
            x = x.squeeze(-1) if x.shape[-1] == 1 else x.mean(-1)
        return torch.where(m, x, torch.zeros_like(x)).sum() / denom

    terms = {k: mean(v) for k in ("loss_objective", "loss_critic", "loss_entropy")
             if (v := out.get(k, None)) is not None}
    terms["loss"] = sum(terms.values(), torch.zeros(()))
    return terms


# -- training ---------------------------------------------------------------------------------
@dataclass
class IterationStats:
    """One iteration's figures."""

    iteration: int
    agent_steps: int           # real agent transitions collected
    episodes: int              # agent episodes that ended
    mean_return: float         # their mean return (nan when none ended)
    loss: float
    loss_objective: float
    loss_critic: float
    seconds: float


class MappoTrainer:
    """Collect with TorchRL's single-process collector, update with the masked ClipPPOLoss.

    ``scenario``: as :class:`AcasTorchRLEnv`; ``overrides``: scenario fields to replace (e.g.
    ``dt``). ``seed`` seeds torch and the env's encounters.
    """

    def __init__(self, scenario: Any, cfg: MappoConfig, seed: int = 0,
                 **overrides: Any) -> None:
        torch.set_num_threads(1)
        torch.manual_seed(seed)
        self.cfg = cfg
        self.env = AcasTorchRLEnv(scenario, num_envs=cfg.num_envs, seed=seed, **overrides)
        n, d = len(self.env.agents), int(self.env.core.obs_dim)
        self.arch = cfg.architecture(n, d)
        self.actor = build_actor(self.arch)
        self.critic = build_critic(self.arch)
        self.loss = build_loss(self.actor, self.critic, cfg)
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=cfg.learning_rate)
        self._ret = torch.zeros(cfg.num_envs, n)
        self._gen = torch.Generator().manual_seed(seed)
        #: Iterations already done (a resumed run starts after them).
        self.start_iteration = 0
        #: Set (e.g. by a signal handler) to stop after the current iteration.
        self.stop_requested = False

    def _collector(self, iterations: int) -> Any:
        cfg = self.cfg
        extra = ({"auto_register_policy_transforms": False}  # the actor keeps no state
                 if "auto_register_policy_transforms" in inspect.signature(Collector).parameters
                 else {})
        return Collector(
            self.env, self.actor, frames_per_batch=cfg.num_envs * cfg.rollout_steps,
            total_frames=cfg.num_envs * cfg.rollout_steps * iterations, **extra)

    def checkpoint(self) -> dict[str, Any]:
        """What :meth:`restore` needs to continue training: networks, optimizer, the torch
        and minibatch generators' states and the iteration count (tensors and plain values
        only, so ``torch.load(weights_only=True)`` reads it back)."""
        return {"format": CHECKPOINT_FORMAT, "arch": dict(self.arch),
                "iteration": self.start_iteration,
                "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "optim": self.optim.state_dict(), "torch_rng": torch.get_rng_state(),
                "minibatch_rng": self._gen.get_state()}

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`checkpoint`'s ``state`` (ValueError if it is not one of a
        run with this architecture)."""
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"not a MAPPO checkpoint (format {CHECKPOINT_FORMAT!r})")
        if state.get("arch") != self.arch:
            raise ValueError(f"architecture {state.get('arch')} differs from the run's "
                             f"{self.arch}")
        it = state.get("iteration")
        if isinstance(it, bool) or not isinstance(it, int) or it < 0:
            raise ValueError(f"iteration: expected a non-negative integer, found {it!r}")
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.optim.load_state_dict(state["optim"])
        torch.set_rng_state(state["torch_rng"])
        self._gen.set_state(state["minibatch_rng"])
        self.start_iteration = it

    def _episode_returns(self, data: TensorDictBase) -> torch.Tensor:
        """Returns of the agent episodes that ended in ``data`` (running sums carried over)."""
        r = data.get(("next", G, "reward"))[..., 0]
        ended = real(data) & data.get(("next", G, "done"))[..., 0]
        out = []
        for t in range(r.shape[1]):
            self._ret += r[:, t]
            out.append(self._ret[ended[:, t]].clone())
            self._ret[ended[:, t]] = 0.0
        return torch.cat(out)

    def update(self, data: TensorDictBase) -> dict[str, float]:
        """The PPO epochs on one batch ``data`` of shape (E, T)."""
        cfg = self.cfg
        advantages(self.loss, data, cfg.reward_scale, cfg.timeout, cfg.credit)
        flat = data.reshape(-1)
        size = flat.shape[0] // cfg.minibatches
        last: dict[str, torch.Tensor] = {}
        for _ in range(cfg.epochs):
            perm = torch.randperm(flat.shape[0], generator=self._gen)
            for b in range(cfg.minibatches):
                terms = masked_loss(self.loss, flat[perm[b * size:(b + 1) * size]])
                self.optim.zero_grad()
                terms["loss"].backward()
                nn.utils.clip_grad_norm_(self.loss.parameters(), cfg.max_grad_norm)
                self.optim.step()
                last = terms
        return {k: float(v.detach()) for k, v in last.items()}

    def train(self, callback: Callable[[IterationStats], None] | None = None
              ) -> list[IterationStats]:
        """Run the iterations from ``start_iteration`` to ``cfg.iterations`` (or until
        ``stop_requested`` is set); ``callback`` sees each one's figures."""
        stats: list[IterationStats] = []
        left = self.cfg.iterations - self.start_iteration
        if left <= 0:
            return stats
        collector = self._collector(left)
        t0 = time.perf_counter()
        for i, data in enumerate(collector, start=self.start_iteration):
            rets = self._episode_returns(data)
            steps = int(real(data).sum())
            terms = self.update(data)
            collector.update_policy_weights_()
            self.start_iteration = i + 1
            s = IterationStats(
                iteration=i, agent_steps=steps, episodes=int(rets.numel()),
                mean_return=float(rets.mean()) if rets.numel() else float("nan"),
                loss=terms["loss"], loss_objective=terms["loss_objective"],
                loss_critic=terms["loss_critic"], seconds=time.perf_counter() - t0)
            stats.append(s)
            if callback is not None:
                callback(s)
            if self.stop_requested:
                break
        collector.shutdown()
        return stats


# -- policy files -----------------------------------------------------------------------------
#: The members of a MAPPO / IPPO policy file (a zip): the architecture as JSON, the weights as
#: ``torch.save`` state dicts, read back with ``torch.load(weights_only=True)`` (tensors and
#: plain containers only: loading a file never runs its code).
POLICY_MEMBERS = ("architecture.json", "actor.pt", "critic.pt")
POLICY_FORMAT = MAPPO_POLICY_FORMAT
#: A training checkpoint (:meth:`MappoTrainer.checkpoint`), also read with weights_only.
CHECKPOINT_FORMAT = "acas_marl.mappo-checkpoint/1"


def save_policy(path: str | Path, arch: dict[str, Any], actor: nn.Module,
                critic: nn.Module) -> Path:
    """Write ``actor`` and ``critic`` (built from ``arch``) to the zip ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("architecture.json", json.dumps({"format": POLICY_FORMAT, **arch}, indent=1))
        for name, mod in (("actor.pt", actor), ("critic.pt", critic)):
            buf = io.BytesIO()
            torch.save(mod.state_dict(), buf)
            z.writestr(name, buf.getvalue())
    return path


def load_policy(path: str | Path) -> tuple[dict[str, Any], ProbabilisticActor,
                                           TensorDictSequential]:
    """``(arch, actor, critic)`` from a file of :func:`save_policy`, without unpickling: the
    architecture from JSON (checked key by key), the weights by
    ``torch.load(weights_only=True)``. A file that is not one gives a one-line UserError."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            if not set(POLICY_MEMBERS) <= names:
                raise UserError(f"{path}: not a MAPPO policy file (needs members "
                                f"{list(POLICY_MEMBERS)}, found {sorted(names)})")
            arch = json.loads(z.read("architecture.json"))
            blobs = {n: z.read(n) for n in POLICY_MEMBERS[1:]}
    except (OSError, zipfile.BadZipFile, json.JSONDecodeError) as e:
        raise UserError(f"{path}: cannot read a MAPPO policy file: {e}") from None
    if not isinstance(arch, dict) or arch.pop("format", None) != POLICY_FORMAT:
        raise UserError(f"{path}: architecture.json: expected format {POLICY_FORMAT!r}")
    want = set(MappoConfig().architecture(1, 1))
    if set(arch) != want:
        raise UserError(f"{path}: architecture.json: expected keys {sorted(want)}, found "
                        f"{sorted(arch)}")
    try:
        cfg = MappoConfig(algo=arch["algo"], hidden=tuple(arch["hidden"]))
        n, d = int(arch["n_agents"]), int(arch["obs_dim"])
        if n < 1 or d < 1:
            raise ValueError(f"n_agents and obs_dim must be positive, found {n}, {d}")
        del cfg
        actor, critic = build_actor(arch), build_critic(arch)
        for mod, name in ((actor, "actor.pt"), (critic, "critic.pt")):
            state = torch.load(io.BytesIO(blobs[name]), weights_only=True)
            mod.load_state_dict(state)
    except (ValueError, TypeError, RuntimeError, KeyError, pickle.UnpicklingError) as e:
        raise UserError(f"{path}: cannot load the MAPPO policy: "
                        f"{str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    return arch, actor, critic


def config_from_mapping(values: dict[str, Any]) -> MappoConfig:
    """A :class:`MappoConfig` from plain values; unknown keys refused with the valid ones."""
    names = [f.name for f in dataclasses.fields(MappoConfig)]
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ValueError(f"unknown MAPPO hyperparameter(s) {unknown}; valid: {names}")
    v = dict(values)
    if "hidden" in v:
        v["hidden"] = tuple(v["hidden"])
    return MappoConfig(**v)
