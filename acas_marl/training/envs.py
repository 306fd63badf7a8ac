"""The training VecEnv: SB3 DummyVecEnv or acas_marl's batched VecEnv, the multi-agent adapter for
several learning aircraft, and the wrappers the hyperparameters ask for (terminal timeouts,
reward normalisation)."""

from __future__ import annotations

from typing import Any

from acas_marl.envs.shared_policy import make_marl_vec_env
from acas_marl.envs.single_agent import AcasGymEnv
from acas_marl.envs.vec_env import BatchedVecEnv
from acas_marl.errors import UserError
from acas_marl.sim.scenario import Scenario


def timeout_is_terminal(venv: Any) -> Any:
    """Wrap an SB3 VecEnv so that PPO treats running out of time as a true end of episode.

    SB3 bootstraps a truncated episode (``info["TimeLimit.truncated"]``) with the value of its
    last observation, right for a time limit outside the task. Here the limit is part of the
    task: the observation holds t / T_episode, the shaping reward's d_t reaches 0 at T_episode,
    and nothing follows it. With bootstrapping the critic's value of the final state is never
    anchored, so a long discount horizon can make circling until the timeout look as good as
    reaching the goal. The paper's Gym env (old API) ended the episode with ``done=True``.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class TimeoutIsTerminal(VecEnvWrapper):
        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            obs, rewards, dones, infos = self.venv.step_wait()
            for info in infos:
                if info.get("TimeLimit.truncated"):
                    info["TimeLimit.truncated"] = False
            return obs, rewards, dones, infos

    return TimeoutIsTerminal(venv)




def make_train_env(sc: Scenario, n_envs: int, vec: str, timeout: str = "bootstrap",
                   normalize_reward: bool = False, gamma: float = 0.99) -> Any:
    """The training VecEnv (:func:`_make_vec`); ``timeout="terminal"`` wraps it in
    :func:`timeout_is_terminal`, ``normalize_reward`` in SB3's ``VecNormalize`` (rewards
    scaled by the running standard deviation of the ``gamma``-discounted return; observations
    untouched, so the saved policy needs no statistics)."""
    venv = _make_vec(sc, n_envs, vec)
    if timeout == "terminal":
        venv = timeout_is_terminal(venv)
    if normalize_reward:
        from stable_baselines3.common.vec_env import VecNormalize

        venv = VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=gamma)
    return venv


def _make_vec(sc: Scenario, n_envs: int, vec: str) -> Any:
    """``n_envs`` single-agent envs (SB3 Monitor-wrapped for episode
    statistics) in a DummyVecEnv, or acas_marl's batched VecEnv. A scenario with several
    learning aircraft trains one shared policy for all of them: ``n_envs`` copies of its
    parallel env, one slot per learning aircraft
    (:func:`acas_marl.envs.shared_policy.make_marl_vec_env`)."""
    if len(sc.learning_agents) > 1:
        if vec == "batched":
            raise UserError(f"--vec batched trains one learning aircraft; scenario {sc.name!r} "
                            f"has {len(sc.learning_agents)}: use --vec dummy")

        return make_marl_vec_env(sc, n_copies=n_envs)
    if vec == "batched":
        return BatchedVecEnv(sc, n_envs=n_envs)  # it writes Monitor-style episode infos itself
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def factory() -> Any:
        return Monitor(AcasGymEnv(sc))

    return DummyVecEnv([factory] * n_envs)


