"""Parameter-shared multi-agent training: a PettingZoo parallel env as one SB3 ``VecEnv``.

Every learning aircraft of every copy of the env is one slot of the ``VecEnv``, so one PPO
policy is trained on the experience of all of them (parameter sharing). The stack is the
standard one::

    ScriptedAgents(AcasParallelEnv(scenario))   scripted aircraft out
    -> SharedPolicyAgents                               one space for all, the finish step marked
    -> pettingzoo.utils.wrappers.BlackDeathParallelV4   finished aircraft stay as zero slots
    -> supersuit.pettingzoo_env_to_vec_env_v1           one slot per aircraft
    -> supersuit.concat_vec_envs_v1(..., base_class="stable_baselines3")   n copies
    -> SharedPolicyVecEnv                               the fixes below

On the installed versions (supersuit 3.11, pettingzoo 1.28, stable-baselines3 2.9) the
SuperSuit path alone is wrong in four ways, each handled here and tested in
``tests/test_marl.py``:

1. Aircraft that finish early leave the parallel env, which SuperSuit's vector env does not
   allow, so a black-death wrapper is needed. SuperSuit's ``black_death_v3`` decides the end of
   the episode with ``(terminations & truncations).all()``: an AND where an OR is meant, so the
   episode never ends on the step the last aircraft finishes; it then steps the finished env
   once more (``AcasParallelEnv`` raises
   :class:`acas_marl.envs.parallel.EpisodeFinishedError`; an env that accepts an empty step
   gets its done flags one step late). PettingZoo 1.28's
   ``BlackDeathParallelV4`` ends the episode on the right step, with each aircraft's own
   termination/truncation, but only when the *whole* episode ends: an aircraft that finished
   earlier gets its done flag on the last step. :class:`SharedPolicyVecEnv` reports each
   aircraft's done on the step it finishes, with its real final observation as
   ``terminal_observation``; the slot then holds the black-death filler (zero observation, zero
   reward, ignored actions), which ends as a terminal transition when the episode ends, so the
   filler never leaks into the value target of a real step.
2. ``PPO(seed=...)`` calls ``env.seed``, which SuperSuit's SB3 wrapper forwards to a
   ``ConcatVecEnv`` without ``seed`` (``AttributeError``); its ``reset`` ignores seeds too.
   :meth:`SharedPolicyVecEnv.seed` records the seed and the next reset resets copy ``i`` with
   ``seed + i`` (SB3's convention, as ``acas_marl.seeding`` documents for training).
3. ``concat_vec_envs_v1`` makes its copies by pickling the env, so an env that draws its
   generator at construction gives identical copies unless each is seeded. Every copy is
   seeded distinctly from the user's seed (item 2); without a seed one is drawn from entropy,
   as SB3's ``VecEnv.seed(None)`` does, so the copies still differ.
4. SuperSuit's SB3 wrapper merges truncation into ``dones`` and drops the distinction, so PPO
   treats the time limit as a terminal state and never bootstraps there. The finishing step's
   info carries ``TimeLimit.truncated`` (and ``terminal_observation``), as SB3 expects.

Each real aircraft-episode also gets a Monitor-style ``info["episode"]`` (``r``, ``l``, ``t``)
on its finishing step, so SB3's ``rollout/ep_rew_mean`` counts real episodes only.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper, BlackDeathParallelV4
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from acas_marl.envs.parallel import AcasParallelEnv
from acas_marl.envs.wrappers import ScriptedAgents
from acas_marl.errors import UserError
from acas_marl.sim.policies import Policy
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import resolve_scenario

#: Info key set on the step an agent leaves the parallel env: ``"terminated"`` or
#: ``"truncated"``.
FINISH_KEY = "finished_as"


class SharedPolicyAgents(BaseParallelWrapper):
    """The parallel env as a parameter-shared policy sees it.

    * Every agent gets the same observation space: the smallest ``Box`` holding all agents'
      spaces (SuperSuit's vector env requires one space; the shapes already agree when the
      aircraft observe the same number of intruders).
    * On the step an agent leaves, its info gets ``FINISH_KEY``: ``"terminated"`` or
      ``"truncated"``, which the black-death layer above would otherwise hide until the end
      of the episode.

    Args:
        env: a PettingZoo parallel env with ``Box`` observation spaces of one shape and the
            same action space for every agent.

    Raises:
        UserError: the agents' spaces differ in shape, or their action spaces differ.
    """

    def __init__(self, env: ParallelEnv) -> None:
        super().__init__(env)
        agents = list(env.possible_agents)
        if not agents:
            raise UserError("the env has no agents to train (every aircraft is scripted)")
        obs_spaces = [env.observation_space(a) for a in agents]
        act_spaces = [env.action_space(a) for a in agents]
        if not all(isinstance(s, spaces.Box) for s in obs_spaces):
            raise UserError("a shared policy needs Box observation spaces for every agent")
        shapes = {s.shape for s in obs_spaces}
        if len(shapes) != 1:
            raise UserError(
                f"a shared policy needs one observation shape; the agents {agents} have "
                f"{sorted(shapes)}"
            )
        if any(s != act_spaces[0] for s in act_spaces):
            raise UserError(f"a shared policy needs one action space; the agents {agents} differ")
        low = np.min([s.low for s in obs_spaces], axis=0)
        high = np.max([s.high for s in obs_spaces], axis=0)
        self._obs_space = spaces.Box(low, high, dtype=obs_spaces[0].dtype)
        self._act_space = act_spaces[0]
        self.possible_agents = agents

    def observation_space(self, agent: Any) -> spaces.Box:
        return self._obs_space

    def action_space(self, agent: Any) -> spaces.Space:
        return self._act_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[Any, Any], dict[Any, dict[str, Any]]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.env.agents)
        return obs, infos

    def step(self, actions: Mapping[Any, Any]) -> tuple[dict[Any, Any], ...]:
        obs, rew, term, trunc, infos = self.env.step(actions)
        for agent in set(term) | set(trunc):
            if term.get(agent, False):
                infos[agent] = {**infos.get(agent, {}), FINISH_KEY: "terminated"}
            elif trunc.get(agent, False):
                infos[agent] = {**infos.get(agent, {}), FINISH_KEY: "truncated"}
        self.agents = list(self.env.agents)
        return obs, rew, term, trunc, infos


class SharedPolicyVecEnv(VecEnvWrapper):
    """SuperSuit's SB3 ``VecEnv`` of a black-death parallel env, with per-aircraft episodes.

    Wraps ``supersuit.concat_vec_envs_v1(pettingzoo_env_to_vec_env_v1(BlackDeathParallelV4(
    SharedPolicyAgents(env))), n, base_class="stable_baselines3")``; build it with
    :func:`make_marl_vec_env` or :func:`shared_policy_vec_env`. Slot ``c * n_agents + j`` is
    agent ``j`` of copy ``c``. See the module docstring for what it fixes.

    Args:
        venv: the SuperSuit SB3 vector env described above.
        n_agents: agents per copy.
        seed: seed of the first reset (copy ``i`` gets ``seed + i``); ``None``: from entropy.
    """

    def __init__(self, venv: VecEnv, n_agents: int, seed: int | None = None) -> None:
        super().__init__(venv)
        self.n_agents = n_agents
        self.n_copies = self.num_envs // n_agents
        self._pending_seed: int | None = seed
        self._finished = np.zeros(self.num_envs, dtype=bool)
        self._ret = np.zeros(self.num_envs)
        self._len = np.zeros(self.num_envs, dtype=np.int64)
        self._t0 = time.perf_counter()
        box = self.observation_space
        assert isinstance(box, spaces.Box)
        self._zero = np.zeros(box.shape, dtype=box.dtype)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if attr_name == "render_mode":  # SuperSuit's ConcatVecEnv has no get_attr
            n = self.num_envs if indices is None else len(list(self._get_indices(indices)))
            return [getattr(self.venv, "render_mode", None)] * n
        return list(self.venv.get_attr(attr_name, indices))

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the next reset: copy ``i`` is reset with ``seed + i``. Returns the slot seeds."""
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        self._pending_seed = int(seed)
        return [self._pending_seed + k // self.n_agents for k in range(self.num_envs)]

    def _concat(self) -> Any:
        venv: Any = self.venv
        return venv.venv  # supersuit's ConcatVecEnv under its SB3 wrapper

    def reset(self) -> VecEnvObs:
        if self._pending_seed is None:
            self.seed(None)
        obs, infos = self._concat().reset(seed=self._pending_seed)
        self._pending_seed = None
        self.venv.reset_infos = list(infos)
        self.reset_infos = list(infos)
        self._finished[:] = False
        self._ret[:] = 0.0
        self._len[:] = 0
        return np.asarray(obs)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rew, done, infos = self.venv.step_wait()
        obs = np.array(obs, copy=True)
        rew = np.asarray(rew, dtype=np.float32)
        dones = np.asarray(done, dtype=bool).copy()
        infos = [dict(info) for info in infos]
        for k in range(self.num_envs):
            info = infos[k]
            episode_end = bool(dones[k])
            if self._finished[k]:
                # black-death filler; it ends (terminal, value 0) with the episode
                info["TimeLimit.truncated"] = False
                info.pop(FINISH_KEY, None)
                if episode_end:
                    self._finished[k] = False
                continue
            self._ret[k] += float(rew[k])
            self._len[k] += 1
            how = info.pop(FINISH_KEY, None)
            if how is None:
                if episode_end:
                    raise RuntimeError(
                        f"slot {k}: the episode ended but its agent never reported "
                        "terminated or truncated"
                    )
                continue
            dones[k] = True
            info["TimeLimit.truncated"] = how == "truncated"
            info["episode"] = {
                "r": float(self._ret[k]),
                "l": int(self._len[k]),
                "t": round(time.perf_counter() - self._t0, 6),
            }
            self._ret[k] = 0.0
            self._len[k] = 0
            if not episode_end:
                # the agent left before the others: its real last observation is terminal,
                # the next one is the filler's
                info["terminal_observation"] = obs[k].copy()
                obs[k] = self._zero
                self._finished[k] = True
        return obs, rew, dones, infos


def shared_policy_vec_env(
    parallel_env: ParallelEnv, n_copies: int = 1, seed: int | None = None
) -> SharedPolicyVecEnv:
    """An SB3 ``VecEnv`` with one slot per agent of ``n_copies`` copies of ``parallel_env``.

    Args:
        parallel_env: a PettingZoo parallel env whose agents all learn (one policy for all).
        n_copies: copies stepped together (SuperSuit's ``concat_vec_envs_v1``, one process).
        seed: seed of the first reset (copy ``i``: ``seed + i``); PPO's ``seed`` overrides it.

    Raises:
        UserError: ``n_copies < 1``, or the agents cannot share a policy.
    """
    import supersuit

    if not isinstance(n_copies, int) or isinstance(n_copies, bool) or n_copies < 1:
        raise UserError(f"n_copies must be a positive integer, got {n_copies!r}")
    par = BlackDeathParallelV4(SharedPolicyAgents(parallel_env))
    n_agents = len(par.possible_agents)
    vec = supersuit.pettingzoo_env_to_vec_env_v1(par)
    sb3 = supersuit.concat_vec_envs_v1(vec, n_copies, num_cpus=0, base_class="stable_baselines3")
    return SharedPolicyVecEnv(sb3, n_agents, seed=seed)


def make_marl_vec_env(
    scenario: Scenario | str | None,
    n_copies: int = 1,
    seed: int | None = None,
    policies: Mapping[str, Policy] | None = None,
) -> SharedPolicyVecEnv:
    """The training ``VecEnv`` of a scenario's learning aircraft, for one shared policy.

    Scripted aircraft are flown by :class:`acas_marl.envs.wrappers.ScriptedAgents` (their scenario
    policies, or ``policies``); every learning aircraft of each of ``n_copies`` copies is a slot.

    Raises:
        UserError: the scenario has no learning aircraft, or ``n_copies < 1``.
    """

    sc = resolve_scenario(scenario)
    if not sc.learning_agents:
        raise UserError(f"scenario {sc.name!r} has no learning aircraft (control: learn)")
    env = ScriptedAgents(AcasParallelEnv(sc), policies)
    return shared_policy_vec_env(env, n_copies, seed)


class JointEvalEnv:
    """All learning aircraft of a scenario flown by one policy, one episode at a time.

    The interface of the single-agent env that ``acas_marl.training.run_episodes`` uses:
    ``reset(seed) -> (obs, info)`` and ``step(actions) -> (obs, reward, terminated, truncated,
    info)``, where ``obs`` is the ``(n_learning, obs_dim)`` batch (zeros for an aircraft that
    has finished) that ``model.predict`` maps to ``(n_learning, 1)`` actions; the reward is the
    sum over the learning aircraft; the episode ends when every aircraft has finished;
    ``info["outcome"]`` is then ``"collision"`` if any aircraft collided, ``"goal"`` if every
    learning aircraft with a goal reached it, else ``"timeout"``.
    """

    def __init__(self, scenario: Scenario | str | None) -> None:

        self.scenario = resolve_scenario(scenario)
        self.env = ScriptedAgents(AcasParallelEnv(self.scenario))
        self.agents = list(self.env.possible_agents)
        if not self.agents:
            raise UserError(f"scenario {self.scenario.name!r} has no learning aircraft")
        self.observation_space = self.env.observation_space(self.agents[0])
        self._obs = np.zeros((len(self.agents), *self.observation_space.shape), np.float32)
        self._outcomes: dict[str, str] = {}

    def _joint(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        out = np.zeros_like(self._obs)
        for j, a in enumerate(self.agents):
            if a in obs:
                out[j] = obs[a]
        return out

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        obs, _ = self.env.reset(seed=seed)
        self._outcomes = {}
        self._obs = self._joint(obs)
        return self._obs, {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        acts = np.asarray(actions, dtype=np.float64).reshape(len(self.agents), -1)
        live = set(self.env.agents)
        obs, rew, _, _, infos = self.env.step(
            {a: acts[j] for j, a in enumerate(self.agents) if a in live}
        )
        for a, agent_info in {**infos, **self.env.scripted_infos}.items():
            if agent_info.get("outcome") is not None:
                self._outcomes[a] = str(agent_info["outcome"])
        self._obs = self._joint({a: o for a, o in obs.items() if a in self.env.agents})
        done = not self.env.unwrapped.agents
        info: dict[str, Any] = {"outcomes": dict(self._outcomes), "outcome": None}
        if done:
            sc = self.scenario
            with_goal = [a for a in self.agents if sc.aircraft[sc.index(a)].goal is not None]
            if "collision" in self._outcomes.values():
                info["outcome"] = "collision"
            elif with_goal and all(self._outcomes.get(a) == "goal" for a in with_goal):
                info["outcome"] = "goal"
            else:
                info["outcome"] = "timeout"
        terminated = done and info["outcome"] != "timeout"
        return self._obs, float(sum(rew.values())), terminated, done and not terminated, info
