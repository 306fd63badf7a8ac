"""Multi-agent: learning traffic, reward modes, and the parameter-shared SuperSuit adapter."""

from __future__ import annotations

import dataclasses
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import load_experiment
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.test import parallel_api_test, parallel_seed_test

import acas_marl
from acas_marl.envs.shared_policy import (
    JointEvalEnv,
    SharedPolicyAgents,
    make_marl_vec_env,
    shared_policy_vec_env,
)
from acas_marl.envs.wrappers import ScriptedAgents
from acas_marl.errors import UserError
from acas_marl.sim.scenario import (
    AircraftSpec,
    Goal,
    ObservationParams,
    Scenario,
    StartState,
    Uniform,
)


# --- scenarios built in Python ----------------------------------------------------------------
def _learner(
    name: str, x: float, y: float, gx: float, gy: float, speed: float = 40.0
) -> AircraftSpec:
    return AircraftSpec(
        name=name,
        control="learn",
        speed=speed,
        start=StartState(x=x, y=y, psi=Uniform(-3.0, 3.0), psi_relative_to_goal=True),
        goal=Goal(x=gx, y=gy, radius=28.8),
    )


def staggered(n: int, reward_mode: str = "independent") -> Scenario:
    """``n`` learning aircraft whose goals lie at different distances, so that flown straight
    they reach them at different steps (and never meet: parallel tracks 40 m apart)."""
    aircraft = tuple(
        _learner(f"ownship_{i}", 9.6, 20.0 + 40.0 * i, 80.0 + 60.0 * i, 20.0 + 40.0 * i)
        for i in range(n)
    )
    return Scenario(
        name=f"staggered_{n}",
        aircraft=aircraft,
        observation=ObservationParams(n_intruders=max(1, n - 1)),
        reward_mode=reward_mode,  # type: ignore[arg-type]
    )


def crossing_pair(reward_mode: str = "independent", t_episode: float = 10.0) -> Scenario:
    """cooperative_pair's geometry: two learners on crossing diagonals."""
    return Scenario(
        name="crossing_pair",
        aircraft=(
            _learner("ownship_0", 9.6, 9.6, 310.4, 190.4),
            _learner("ownship_1", 9.6, 190.4, 310.4, 9.6),
        ),
        t_episode=t_episode,
        reward_mode=reward_mode,  # type: ignore[arg-type]
    )


def zeros(agents: Any) -> dict[str, np.ndarray]:
    return {a: np.zeros(1, np.float32) for a in agents}


def finish_steps(sc: Scenario, seed: int) -> dict[str, tuple[int, str]]:
    """Step at which each aircraft finishes, flying straight, and how."""
    env = acas_marl.parallel_env(sc)
    env.reset(seed=seed)
    out: dict[str, tuple[int, str]] = {}
    k = 0
    while env.agents:
        _, _, _, _, infos = env.step(zeros(env.agents))
        k += 1
        for a, info in infos.items():
            if info["outcome"] is not None:
                out[a] = (k, info["outcome"])
    return out


# --- the env with several learners: PettingZoo checks ------------------------------------------
SCENARIOS = {
    "staggered_2": lambda: staggered(2),
    "staggered_4": lambda: staggered(4, "shared"),
    "cooperative_pair": lambda: acas_marl.load_scenario("cooperative_pair"),
    "cooperative_four": lambda: acas_marl.load_scenario("cooperative_four"),
    "cooperative_eight": lambda: acas_marl.load_scenario("cooperative_eight"),
}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_parallel_api_and_seed(name: str) -> None:
    sc = SCENARIOS[name]()
    parallel_api_test(acas_marl.parallel_env(sc), num_cycles=1000)
    parallel_seed_test(lambda: acas_marl.parallel_env(sc), num_cycles=300)
    parallel_api_test(SharedPolicyAgents(ScriptedAgents(acas_marl.parallel_env(sc))), 300)


@pytest.mark.parametrize("n", [2, 4])
def test_staggered_aircraft_finish_at_different_steps(n: int) -> None:
    fin = finish_steps(staggered(n), seed=0)
    assert sorted(fin) == [f"ownship_{i}" for i in range(n)]
    assert all(how == "goal" for _, how in fin.values())
    assert len({k for k, _ in fin.values()}) == n


def test_shipped_multi_agent_scenarios() -> None:
    pair = acas_marl.load_scenario("cooperative_pair")
    four = acas_marl.load_scenario("cooperative_four")
    assert pair.learning_agents == ("ownship_0", "ownship_1")
    assert len(four.learning_agents) == 4 and four.observation.n_intruders == 3
    env = acas_marl.parallel_env(four)
    obs, _ = env.reset(seed=3)
    assert all(o.shape == (14,) for o in obs.values())
    eight = acas_marl.load_scenario("cooperative_eight")
    assert len(eight.learning_agents) == 8 and eight.observation.n_intruders == 7
    env = acas_marl.parallel_env(eight)
    obs, _ = env.reset(seed=3)
    assert len(obs) == 8 and all(o.shape == (26,) for o in obs.values())
    other, _ = env.reset(seed=4)  # starts and headings are drawn: encounters differ
    assert not np.array_equal(obs["ownship_0"], other["ownship_0"])


# --- the core's multi-agent claims --------------------------------------------------------------
def test_collision_ends_both_aircraft_episodes() -> None:
    # straight flight on cooperative_pair's diagonals: both reach the centre together
    sc = crossing_pair()
    for seed in range(5):
        fin = finish_steps(sc, seed)
        if any(how == "collision" for _, how in fin.values()):
            assert fin["ownship_0"] == fin["ownship_1"]
            assert fin["ownship_0"][1] == "collision"
            return
    pytest.fail("no collision in 5 straight-flight encounters on crossing diagonals")


def test_collision_with_three_aircraft_ends_only_the_pair() -> None:
    sc = dataclasses.replace(
        crossing_pair(),
        aircraft=(*crossing_pair().aircraft, _learner("ownship_2", 9.6, 100.0, 60.0, 100.0)),
        observation=ObservationParams(n_intruders=2),
    )
    for seed in range(5):
        fin = finish_steps(sc, seed)
        if fin["ownship_0"][1] == "collision":
            assert fin["ownship_1"] == fin["ownship_0"]
            assert fin["ownship_2"][1] == "goal"
            return
    pytest.fail("no collision of the crossing pair in 5 encounters")


def test_threat_ordering_and_padding() -> None:
    # K = 3 with two intruders: the last triple is padding (1, 1, 1); the closing intruder first
    sc = dataclasses.replace(staggered(3), observation=ObservationParams(n_intruders=3))
    env = acas_marl.parallel_env(sc)
    obs, infos = env.reset(seed=0)
    o = obs["ownship_0"]
    assert o.shape == (5 + 9,)
    assert np.allclose(o[-3:], 1.0)
    # parallel tracks, same speed: nobody closes, so the nearest (ownship_1, 40 m away) is first
    assert infos["ownship_0"]["intruder"] == "ownship_1"
    assert o[5] < o[8]
    # K = 1 with exactly one intruder is the paper's 8-feature vector
    env2 = acas_marl.parallel_env(staggered(2))
    obs2, _ = env2.reset(seed=0)
    assert obs2["ownship_0"].shape == (8,)


def test_reward_modes_independent_vs_shared() -> None:
    ind = acas_marl.parallel_env(staggered(3, "independent"))
    sha = acas_marl.parallel_env(staggered(3, "shared"))
    ind.reset(seed=7)
    sha.reset(seed=7)
    rng = np.random.default_rng(0)
    seen_partial = False
    while ind.agents:
        assert ind.agents == sha.agents
        acts = {a: rng.uniform(-0.2, 0.2, 1) for a in ind.agents}
        _, ri, _, _, _ = ind.step(acts)
        _, rs, _, _, _ = sha.step(acts)
        assert sorted(ri) == sorted(rs)
        mean = float(np.mean(list(ri.values())))
        for a in rs:
            assert rs[a] == pytest.approx(mean, rel=1e-9, abs=1e-9)
        if len(ri) < 3:
            seen_partial = True
        if len(ri) > 1:
            assert len({round(v, 9) for v in ri.values()}) > 1  # the modes really differ
    # once some aircraft finished, the mean is over those still flying
    assert seen_partial


def test_reward_shared_includes_the_goal_bonus() -> None:
    sha = acas_marl.parallel_env(staggered(2, "shared"))
    ind = acas_marl.parallel_env(staggered(2, "independent"))
    sha.reset(seed=1)
    ind.reset(seed=1)
    while ind.agents:
        _, ri, _, _, ii = ind.step(zeros(ind.agents))
        _, rs, _, _, _ = sha.step(zeros(sha.agents))
        if ii.get("ownship_0", {}).get("outcome") == "goal":
            assert ri["ownship_0"] > 900.0
            assert rs["ownship_0"] == pytest.approx((ri["ownship_0"] + ri["ownship_1"]) / 2)
            assert rs["ownship_1"] == pytest.approx(rs["ownship_0"])
            return
    pytest.fail("ownship_0 never reached its goal")


# --- the adapter on hand-built episodes ---------------------------------------------------------
class ScriptedFinishEnv(ParallelEnv):
    """A tiny parallel env: agent ``a`` terminates at step 2, ``b`` is truncated at step 4.

    Observation ``[x0, t]`` with ``x0`` drawn at reset from the env's generator (made at
    construction, so pickled copies are identical unless seeded); reward 1 per step.
    """

    metadata = {"name": "scripted_finish_v0"}
    render_mode = None

    def __init__(self, finish: dict[str, tuple[int, str]] | None = None) -> None:
        self.finish = finish or {"a": (2, "term"), "b": (4, "trunc")}
        self.possible_agents = list(self.finish)
        self.agents: list[str] = []
        self.rng = np.random.default_rng()
        self.t = 0
        self.x0 = 0.0

    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-10.0, 10.0, (2,), np.float32)

    def action_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.t = 0
        self.agents = list(self.possible_agents)
        self.x0 = float(self.rng.uniform())
        return {a: self._obs() for a in self.agents}, {a: {} for a in self.agents}

    def _obs(self) -> np.ndarray:
        return np.array([self.x0, self.t], np.float32)

    def step(self, actions: dict) -> tuple[dict, ...]:
        if not self.agents:
            raise RuntimeError("step() after the episode ended")
        self.t += 1
        live = self.agents
        term = {a: self.finish[a] == (self.t, "term") for a in live}
        trunc = {a: self.finish[a] == (self.t, "trunc") for a in live}
        self.agents = [a for a in live if not (term[a] or trunc[a])]
        return (
            {a: self._obs() for a in live},
            {a: 1.0 for a in live},
            term,
            trunc,
            {a: {} for a in live},
        )


def test_adapter_done_on_the_finishing_step_and_truncation() -> None:
    venv = shared_policy_vec_env(ScriptedFinishEnv(), n_copies=2, seed=3)
    obs = venv.reset()
    assert obs.shape == (4, 2)
    act = np.zeros((4, 1), np.float32)
    _, r1, d1, _ = venv.step(act)
    assert not d1.any() and np.all(r1 == 1.0)
    # step 2: "a" (slots 0, 2) terminates: done now, its real last observation is terminal
    o2, _, d2, i2 = venv.step(act)
    assert d2.tolist() == [True, False, True, False]
    for k in (0, 2):
        assert i2[k]["TimeLimit.truncated"] is False
        assert i2[k]["terminal_observation"][1] == 2.0
        assert i2[k]["episode"]["r"] == 2.0 and i2[k]["episode"]["l"] == 2
        assert np.all(o2[k] == 0.0)  # the black-death filler starts
    assert o2[1, 1] == 2.0 and "episode" not in i2[1]
    # step 3: the filler: zero observation, zero reward, not done
    o3, r3, d3, _ = venv.step(act)
    assert not d3.any() and r3.tolist() == [0.0, 1.0, 0.0, 1.0] and np.all(o3[0] == 0.0)
    # step 4: "b" is truncated (reported as truncation), the filler ends as a terminal state
    o4, _, d4, i4 = venv.step(act)
    assert d4.all()
    for k in (1, 3):
        assert i4[k]["TimeLimit.truncated"] is True
        assert i4[k]["terminal_observation"][1] == 4.0
        assert i4[k]["episode"] == {**i4[k]["episode"], "r": 4.0, "l": 4}
    for k in (0, 2):
        assert i4[k]["TimeLimit.truncated"] is False and "episode" not in i4[k]
        assert np.all(i4[k]["terminal_observation"] == 0.0)
    assert np.all(o4[:, 1] == 0.0) and np.all(o4[:, 0] != 0.0)  # the next episode started
    # and the next episode repeats the pattern
    venv.step(act)
    _, _, d6, _ = venv.step(act)
    assert d6.tolist() == [True, False, True, False]


def test_adapter_seeding() -> None:
    def first_obs(seed: int | None) -> np.ndarray:
        venv = shared_policy_vec_env(ScriptedFinishEnv(), n_copies=3)
        if seed is not None:
            venv.seed(seed)
        return venv.reset()

    a, b, c = first_obs(5), first_obs(5), first_obs(6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # copy i is reset with seed + i, so copies differ and copy 0 of seed 6 is copy 1 of seed 5
    assert len(set(a[::2, 0].tolist())) == 3
    assert a[2, 0] == c[0, 0]
    # without a seed the copies still differ (SuperSuit's pickled copies would not)
    u = first_obs(None)
    assert len(set(u[::2, 0].tolist())) == 3


@pytest.mark.skipif(
    version("supersuit") != "3.11.0",
    reason="documents supersuit 3.11.0, the version the adapter was measured on",
)
def test_supersuit_upstream_behaviour_this_adapter_works_around() -> None:
    """Documents the installed SuperSuit: if this fails, SuperSuit changed; recheck marl.py."""
    import supersuit
    from pettingzoo.utils.wrappers import BlackDeathParallelV4

    env = supersuit.black_death_v3(ScriptedFinishEnv())
    env.reset(seed=0)
    for _ in range(4):  # both agents have finished after step 4 ...
        _, _, term, trunc, _ = env.step(zeros(env.possible_agents))
    assert not any(term.values()) and not any(trunc.values())  # ... but no done flag
    with pytest.raises(RuntimeError):
        env.step(zeros(env.possible_agents))  # and it steps the finished env again
    vec = supersuit.concat_vec_envs_v1(
        supersuit.pettingzoo_env_to_vec_env_v1(BlackDeathParallelV4(ScriptedFinishEnv())),
        2,
        base_class="stable_baselines3",
    )
    with pytest.raises(AttributeError):
        vec.seed(0)
    obs = vec.reset()
    assert obs[0, 0] == obs[2, 0]  # unseeded pickled copies are identical
    for _ in range(4):
        _, _, dones, infos = vec.step(np.zeros((4, 1)))
    assert dones.all() and "TimeLimit.truncated" not in infos[1]


def test_adapter_rejects_bad_input() -> None:
    with pytest.raises(UserError, match="n_copies"):
        shared_policy_vec_env(ScriptedFinishEnv(), n_copies=0)
    paper_scripted = dataclasses.replace(
        acas_marl.paper(),
        aircraft=tuple(
            dataclasses.replace(a, control="straight") for a in acas_marl.paper().aircraft
        ),
    )
    with pytest.raises(UserError, match="no learning aircraft"):
        make_marl_vec_env(paper_scripted)


# --- the adapter on the real env ----------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 4])
def test_adapter_matches_the_parallel_env(n: int) -> None:
    """Done flags on each aircraft's finishing step, rewards and episodes as the env has them."""
    sc = staggered(n)
    fin = finish_steps(sc, seed=11)
    venv = make_marl_vec_env(sc, n_copies=1, seed=11)
    venv.reset()
    returns = np.zeros(n)
    env = acas_marl.parallel_env(sc)
    env.reset(seed=11)
    ret_env = np.zeros(n)
    last = max(k for k, _ in fin.values())
    for k in range(1, last + 1):
        _, rew, dones, infos = venv.step(np.zeros((n, 1), np.float32))
        _, r_env, _, _, _ = env.step(zeros(env.agents))
        for j in range(n):
            ret_env[j] += r_env.get(f"ownship_{j}", 0.0)
        returns += rew
        for j in range(n):
            step_j, _ = fin[f"ownship_{j}"]
            assert bool(dones[j]) == (k in (step_j, last) and k >= step_j), (k, j)
            if k == step_j:
                assert infos[j]["TimeLimit.truncated"] is False
                assert infos[j]["episode"]["l"] == step_j
                assert infos[j]["episode"]["r"] == pytest.approx(ret_env[j], rel=1e-5)
    assert np.allclose(returns, ret_env, rtol=1e-5)


def test_adapter_truncation_on_the_real_env() -> None:
    sc = crossing_pair(t_episode=0.5)  # 50 steps: both are truncated
    venv = make_marl_vec_env(sc, n_copies=2, seed=0)
    venv.reset()
    for _ in range(49):
        _, _, dones, _ = venv.step(np.zeros((4, 1), np.float32))
        assert not dones.any()
    _, _, dones, infos = venv.step(np.zeros((4, 1), np.float32))
    assert dones.all()
    assert all(info["TimeLimit.truncated"] is True for info in infos)
    assert all(info["terminal_observation"][0] == pytest.approx(1.0) for info in infos)


def _first_rollout(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    venv = make_marl_vec_env(crossing_pair("shared"), n_copies=2)
    model = PPO("MlpPolicy", venv, seed=seed, n_steps=64, batch_size=64, n_epochs=1, device="cpu")
    model.learn(total_timesteps=64 * 4)
    buf = model.rollout_buffer
    return buf.observations.copy(), buf.actions.copy(), buf.rewards.copy()


def test_ppo_seed_gives_the_same_first_rollout() -> None:
    a = _first_rollout(3)
    b = _first_rollout(3)
    c = _first_rollout(4)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def test_ppo_learns_on_cooperative_pair() -> None:
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    sc = acas_marl.load_scenario("cooperative_pair").with_overrides(max_cycles=100)
    venv = make_marl_vec_env(sc, n_copies=2, seed=0)
    model = PPO("MlpPolicy", venv, seed=0, n_steps=128, batch_size=128, n_epochs=1, device="cpu")
    model.learn(total_timesteps=1024)
    assert model.num_timesteps >= 1024
    assert len(model.ep_info_buffer) > 0  # real aircraft-episodes, from the adapter
    obs = np.zeros((2, *venv.observation_space.shape), np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (2, 1)


def test_joint_eval_env() -> None:
    env = JointEvalEnv(staggered(2))
    obs, _ = env.reset(seed=11)
    assert obs.shape == (2, 8)
    fin = finish_steps(staggered(2), seed=11)
    first = min(k for k, _ in fin.values())
    k, done, info = 0, False, {}
    while not done:
        obs, _, term, trunc, info = env.step(np.zeros((2, 1)))
        k += 1
        done = term or trunc
        if k == first:
            assert np.all(obs[0] == 0.0)  # ownship_0 (nearest goal) finished first
    assert info["outcome"] == "goal" and term
    assert k == max(k for k, _ in fin.values())


# --- evaluation of every aircraft ---------------------------------------------------------------
class ConstantTurn:
    """A controller that always commands ``a`` (a fraction of the limit)."""

    def __init__(self, a: float) -> None:
        self.a = a

    def act(self, obs: np.ndarray, info: Any = None) -> np.ndarray:
        return np.full(obs.shape[0], self.a)


def test_per_aircraft_summary_hand_checked() -> None:
    from acas_marl.evaluation import baseline_controllers, run_batched
    from acas_marl.evaluation.multi_agent import format_per_aircraft, per_aircraft_summary
    from acas_marl.sim.scenario import G0

    seeds = np.arange(20)
    sc = staggered(2)
    base = run_batched(sc, seeds, baseline_controllers(sc), record=20)
    s = per_aircraft_summary(base, base)
    assert s["p_nmac"] == 0.0 and s["crr"] is None and s["p_all_goal"] == 1.0
    for a in s["aircraft"].values():
        assert a["heading_change_deg"] == 0.0 and a["mean_abs_a_lat_g"] == 0.0
        assert a["max_offset_m"] == pytest.approx(0.0, abs=1e-3)
        # straight to the goal circle: the extra path is below one step (0.4 m) plus the
        # detour of a +-3 deg heading error
        assert -0.1 < a["extra_path_m"] < 1.0
        assert a["extra_time_s"] == pytest.approx(a["extra_path_m"] / 40.0)
    # a constant half-limit turn: mean |a_lat| = 0.5 * 4 g, heading change = rate * t
    short = sc.with_overrides(t_episode=0.5)
    turn = run_batched(short, seeds, {0: ConstantTurn(0.5), 1: ConstantTurn(-0.5)}, record=20)
    s2 = per_aircraft_summary(turn, run_batched(short, seeds, baseline_controllers(short)))
    rate_deg = np.degrees(0.5 * 4 * G0 / 40.0)
    for a in s2["aircraft"].values():
        assert a["outcomes"]["timeout"] == 20
        assert a["mean_abs_a_lat_g"] == pytest.approx(2.0, rel=1e-3)
        assert a["heading_change_deg"] == pytest.approx(rate_deg * 0.5, rel=1e-3)
        # on a circle of radius V / omega: the offset after turning by theta is r (1 - cos theta)
        r, theta = 40.0 / np.radians(rate_deg), np.radians(rate_deg) * 0.5
        assert a["max_offset_m"] == pytest.approx(r * (1 - np.cos(theta)), rel=1e-2)
        assert a["extra_path_m"] is None  # no goal reached
    assert "ownship_1" in format_per_aircraft(s2)
    # the crossing pair flown straight collides: P(NMAC) and the CRR interval against itself
    pair = crossing_pair()
    b = run_batched(pair, seeds, baseline_controllers(pair))
    s3 = per_aircraft_summary(b, b)
    assert s3["nmac"] == int(b.nmac.sum()) > 0
    assert s3["crr"] == 1.0 and s3["crr_ci95"][0] < 1.0 < s3["crr_ci95"][1]
    assert s3["p_nmac_ci95"][0] <= s3["p_nmac"] <= s3["p_nmac_ci95"][1]
    # loss of separation of any pair: the crossing pair's, while a third aircraft (the primary,
    # listed first) flies a short leg 60 m or more from their tracks and never loses it
    three = Scenario(name="far_and_pair", aircraft=(
        _learner("ownship_0", 9.6, 100.0, 60.0, 100.0), *(
            dataclasses.replace(a, name=f"ownship_{k + 1}") for k, a in enumerate(pair.aircraft))),
        observation=ObservationParams(n_intruders=2))
    b3 = run_batched(three, seeds, baseline_controllers(three))
    s4 = per_aircraft_summary(b3, b3)
    assert s4["los"] == 20 and s4["p_los_ci95"][0] > 0.8
    assert (b3.metric("min_d_sep", 0) > 60.0).all()  # the primary's own: no loss
    assert "loss of separation, any pair" in format_per_aircraft(s4)


def test_cli_train_and_evaluate_cooperative_pair(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    from acas_marl.cli import main

    hp = tmp_path / "tiny.yaml"
    hp.write_text("n_steps: 64\nbatch_size: 64\nn_epochs: 1\n")
    run = tmp_path / "run"
    assert main(["train", "--scenario", "cooperative_pair", "--steps", "256", "--eval-freq", "128",
                 "--eval-episodes", "1", "--checkpoint-freq", "256", "--no-progress",
                 "--hyperparams", str(hp), "--seed", "1", "--out", str(run)]) == 0
    config = json.loads((run / "config.json").read_text())
    assert config["scenario"] == "cooperative_pair"
    rows = (run / "evaluations.csv").read_text().splitlines()
    assert len(rows) == 3  # header + 2 evaluations of the joint policy
    out = tmp_path / "eval"
    capsys.readouterr()
    assert main(["evaluate", "--policy", str(run), "--episodes", "20", "--trajectories", "20",
                 "--out", str(out), "--no-progress"]) == 0
    assert "every aircraft (20 encounters)" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    per = summary["per_aircraft"]
    assert set(per["aircraft"]) == {"ownship_0", "ownship_1"}
    assert per["episodes"] == 20 and 0.0 <= per["p_nmac"] <= 1.0
    # the baseline of the per-aircraft table is straight flight on the same encounters
    from acas_marl.evaluation import baseline_controllers, run_batched
    from acas_marl.seeding import eval_seeds

    pair = acas_marl.load_scenario("cooperative_pair")
    straight = run_batched(pair, eval_seeds(0, 20), baseline_controllers(pair))
    assert per["baseline_p_nmac"] == summary["baseline"]["p_nmac"] == straight.nmac.mean()
    # every aircraft's outcome is counted
    for a in per["aircraft"].values():
        assert sum(a["outcomes"].values()) == 20
    # the study driver of docs/cooperative.md on the same tiny run
    cs = load_experiment("cooperative_study")

    res = cs.study({"a": run, "c": run}, episodes=10, figures=tmp_path / "fig")
    for table in cs.markdown_tables(res).split("\n\n"):  # safety/efficiency, then who manoeuvres
        lines = table.splitlines()
        assert len(lines) == 2 + 3 and lines[2].startswith("| both straight |")
    assert res["regimes"]["a"]["aircraft"]["ownship_1"]["heading_change_deg"] == 0.0
    assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == [
        "extra_path.png",
        "mean_abs_a_lat.png",
        "p_nmac.png",
        "tracks.png",
        "who_manoeuvres.png",
    ]


def test_cli_train_rejects_batched_with_several_learners(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from acas_marl.cli import main

    assert main(["train", "--scenario", "cooperative_pair", "--vec", "batched", "--steps", "64",
                 "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("acas-marl train: error: ")
    assert "--vec batched" in err[0]


def test_k1_observation_is_the_papers_vector() -> None:
    """With one intruder and K = 1 the observation is eq. 21 with the authors' scaling."""
    sc = acas_marl.paper()
    env = acas_marl.parallel_env(sc)
    obs, infos = env.reset(seed=5)
    T, V, D = sc.t_episode, 40.0, sc.airspace.diagonal
    d_goal0 = infos["ownship"]["d_goal"]
    rng = np.random.default_rng(1)
    for _ in range(150):
        o, i = obs["ownship"], infos["ownship"]
        want = [
            i["t"] / T,
            i["psi"] / 360.0,
            i["d_dev"] / (V * T),
            i["d_goal"] / (d_goal0 + V * T),
            i["phi_goal"] / 360.0,
            i["d_sep"] / (D + 2 * V * T),
            i["d_cpa"] / D,
            i["v_closing"] / (2 * V),
        ]
        assert np.allclose(o, want, rtol=1e-5, atol=1e-6)
        if not env.agents:
            break
        obs, _, _, _, infos = env.step({a: rng.uniform(-1, 1, 1) for a in env.agents})


def _fake_run(path: Path, scenario: Any) -> Path:
    """A run directory as `acas-marl train` leaves it, as far as the study driver reads it."""
    import json

    from acas_marl.sim.scenario_io import save_scenario

    path.mkdir()
    save_scenario(scenario, path / "scenario.yaml")
    (path / "config.json").write_text(json.dumps({"scenario_file": "scenario.yaml"}))
    return path


def test_study_flies_the_runs_settings_and_refuses_mixed_ones(tmp_path: Path) -> None:
    """The study evaluates every regime, and the both-straight baseline, at the dt and
    observation the runs were trained with, and refuses runs that disagree or draw other
    encounters."""
    from dataclasses import replace

    from acas_marl.errors import UserError
    evaluation_scenario = load_experiment("cooperative_study").evaluation_scenario
    from acas_marl.sim.scenario_io import load_scenario

    base = load_scenario("cooperative_pair")
    obs = replace(base.observation, heading_encoding="sincos")
    fast = base.with_overrides(dt=0.1, observation=obs)
    seeds = np.arange(5)
    a = _fake_run(tmp_path / "a", fast)
    b = _fake_run(tmp_path / "b", replace(fast, reward_mode="independent"))
    sc = evaluation_scenario(base, {"a": a, "b": b}, seeds)
    assert sc.dt == 0.1 and sc.observation.heading_encoding == "sincos"
    assert sc.reward_mode == base.reward_mode  # only the training settings are taken over

    slow = _fake_run(tmp_path / "slow", base)
    with pytest.raises(UserError, match="different dt"):
        evaluation_scenario(base, {"a": a, "slow": slow}, seeds)

    ac0 = fast.aircraft[0]
    moved_start = replace(ac0.start, x=ac0.start.x + 10.0)
    moved = replace(fast, aircraft=(replace(ac0, start=moved_start), *fast.aircraft[1:]))
    other = _fake_run(tmp_path / "other", moved)
    with pytest.raises(UserError, match="draws other encounters"):
        evaluation_scenario(base, {"a": a, "other": other}, seeds)
