"""MAPPO / IPPO runs: checkpoint and resume, SIGTERM keeps the best policy, and the policy
flown by the evaluation engine (acas_marl.training.mappo_run, acas_marl.training.mappo_eval)."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl", reason="needs acas_marl[torchrl]")

from acas_marl.cli import main  # noqa: E402
from acas_marl.evaluation import policy_controllers, run_batched  # noqa: E402
from acas_marl.sim.core import ACCUMULATOR_FIELDS  # noqa: E402
from acas_marl.training import mappo_run  # noqa: E402
from acas_marl.training.mappo import MappoConfig, MappoTrainer, load_policy  # noqa: E402
from acas_marl.training.mappo_eval import MappoController, load_mappo_controller  # noqa: E402

SMALL = MappoConfig(num_envs=8, rollout_steps=16, iterations=4, epochs=2, minibatches=2)


def _reloaded(state: dict[str, Any]) -> dict[str, Any]:
    """``state`` through torch.save and torch.load(weights_only=True), as the file goes."""
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    loaded: dict[str, Any] = torch.load(buf, weights_only=True)
    return loaded


def test_a_restored_trainer_updates_exactly_as_the_uninterrupted_one() -> None:
    a = MappoTrainer("cooperative_pair", SMALL, seed=3, dt=0.1)
    collector = a._collector(1)
    data = next(iter(collector))
    collector.shutdown()
    a.update(data.clone())  # one update before the checkpoint: the optimizer has state
    b = MappoTrainer("cooperative_pair", SMALL, seed=99, dt=0.1)  # other initial weights
    b.restore(_reloaded(a.checkpoint()))
    assert b.start_iteration == a.start_iteration
    ta, tb = a.update(data.clone()), b.update(data.clone())
    assert ta == tb
    for pa, pb in zip(a.loss.parameters(), b.loss.parameters(), strict=True):
        assert torch.equal(pa, pb)
    with pytest.raises(ValueError, match="architecture"):
        MappoTrainer("cooperative_pair", MappoConfig(num_envs=8, hidden=(8,)), dt=0.1).restore(
            _reloaded(a.checkpoint()))


def _hyperparams(tmp_path: Path) -> Path:
    p = tmp_path / "hp.yaml"
    p.write_text("scenario: cooperative_pair\nenv_kwargs: {dt: 0.1, observation: "
                 "{heading_encoding: sincos}}\nnum_envs: 8\nrollout_steps: 16\nepochs: 1\n"
                 "minibatches: 2\neval_every: 1\neval_episodes: 4\ntimeout: terminal\n")
    return p


def test_sigterm_keeps_the_best_policy_and_resume_finishes_the_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "run"
    original = mappo_run.evaluate
    calls = {"n": 0}

    def evaluate_then_sigterm(*args: Any, **kwargs: Any) -> dict[str, float]:
        calls["n"] += 1
        if calls["n"] == 2:  # during iteration 2: the run stops after it
            os.kill(os.getpid(), signal.SIGTERM)
        return original(*args, **kwargs)

    monkeypatch.setattr(mappo_run, "evaluate", evaluate_then_sigterm)
    per = 8 * 16  # encounter steps per iteration
    argv = ["train", "--algo", "ippo", "--hyperparams", str(_hyperparams(tmp_path)),
            "--steps", str(4 * per), "--seed", "5", "--out", str(out)]
    assert main(argv) == 130
    state = json.loads((out / "state.json").read_text())
    assert state["iterations"] == 2 and state["segments"][0]["interrupted"] is True
    assert (out / "best_policy.mappo.zip").is_file() and (out / "checkpoint.mappo.pt").is_file()
    assert not (out / "final_policy.mappo.zip").exists()
    ckpt = torch.load(out / "checkpoint.mappo.pt", weights_only=True)
    assert ckpt["iteration"] == 2
    steps_before = state["agent_steps"]

    monkeypatch.setattr(mappo_run, "evaluate", original)
    assert main(["train", "--resume", str(out), "--seed", "1"]) == 2  # its own settings only
    assert main(["train", "--resume", str(out)]) == 0
    state = json.loads((out / "state.json").read_text())
    assert state["iterations"] == 4 and len(state["segments"]) == 2
    assert state["segments"][1]["start_iteration"] == 2
    assert state["segments"][1]["interrupted"] is False
    assert state["agent_steps"] > steps_before
    with (out / "evaluations.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    assert (out / "final_policy.mappo.zip").is_file()
    # --steps raises the total; without it a finished run has nothing left to do
    assert main(["train", "--resume", str(out)]) == 0
    assert json.loads((out / "state.json").read_text())["iterations"] == 4
    (out / "checkpoint.mappo.pt").write_bytes(b"not a checkpoint")
    assert main(["train", "--resume", str(out), "--steps", str(6 * per)]) == 2


def test_the_engine_flies_the_actor_as_training_evaluates_it() -> None:
    """The MAPPO controller on the batched engine and training's own evaluation on the TorchRL
    env: same encounters (seeds 10^9 + k), same returns, aircraft by aircraft."""
    trainer = MappoTrainer("cooperative_pair", SMALL, seed=0, dt=0.1)
    with torch.no_grad():  # a policy that turns: not the near-zero actions of a fresh actor
        for p in trainer.actor.parameters():
            p.add_(0.5 * torch.randn_like(p))
    ev = mappo_run.evaluate(trainer, 32)
    sc = trainer.env.scenario
    ctrl = MappoController(trainer.actor, trainer.arch)
    res = run_batched(sc, mappo_run.EVAL_SEED + np.arange(32), policy_controllers(sc, ctrl),
                      rewards=True)
    ret = res.acc[:, :, ACCUMULATOR_FIELDS.index("return")]
    assert float(ret.mean()) == pytest.approx(ev["mean_return"], rel=1e-5, abs=1e-4)
    assert float(res.nmac.mean()) == ev["any_collision"]


def test_policy_files_are_found_and_checked(tmp_path: Path) -> None:
    from acas_marl.errors import UserError
    from acas_marl.policy_file import is_mappo_policy
    from acas_marl.run_record import RunDirectory, resolve_policy
    from acas_marl.training.mappo import save_policy

    trainer = MappoTrainer("cooperative_pair", SMALL, seed=0, dt=0.1,
                           observation={"heading_encoding": "sincos"})
    (tmp_path / "config.json").write_text("{}")
    f = save_policy(tmp_path / "best_policy.mappo.zip", trainer.arch, trainer.actor,
                    trainer.critic)
    assert is_mappo_policy(f) and RunDirectory(tmp_path).policy() == f
    assert resolve_policy(str(tmp_path)).path == f
    (tmp_path / "x.zip").write_bytes(b"PK")
    assert not is_mappo_policy(tmp_path / "x.zip")
    from acas_marl.sim.scenario_io import resolve_scenario

    with pytest.raises(UserError, match="expects observations of size 10"):
        load_mappo_controller(f, resolve_scenario("cooperative_pair"))  # paper encoding
    arch, _, _ = load_policy(f)
    assert load_mappo_controller(f).obs_dim == arch["obs_dim"] == 10


@pytest.mark.parametrize("name", ["mappo-pair", "mappo-four", "mappo-eight"])
def test_shipped_mappo_policies_bring_every_aircraft_home(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """``acas-marl evaluate --policy mappo-pair|mappo-four|mappo-eight`` on 200 encounters (the
    first 200 of the 2,000 of its record): every aircraft at its goal in at least 99 %, no NMAC; its
    record lies beside it."""
    from acas_marl import pretrained

    assert name in pretrained.available()
    meta = pretrained.metadata(name)
    assert meta["algo"] == "mappo" and meta["hyperparams"]["critic_share_params"] is False
    assert meta["evaluation_2000"]["p_all_goal"] >= 0.99 and meta["evaluation_2000"]["nmac"] == 0
    assert main(["evaluate", "--policy", name, "--episodes", "200", "--workers", "1",
                 "--no-progress"]) == 0
    out = capsys.readouterr().out
    line = next(s for s in out.splitlines() if "every aircraft at its goal" in s)
    assert float(line.split()[5]) >= 99.0, line
    assert "P(NMAC) per encounter        0.0 %" in out


def test_init_policy_starts_the_run_from_a_policy_file(tmp_path: Path) -> None:
    from acas_marl.training.mappo import save_policy

    donor = MappoTrainer("cooperative_pair", SMALL, seed=11, dt=0.1,
                         observation={"heading_encoding": "sincos"})
    save_policy(tmp_path / "init-s5.mappo.zip", donor.arch, donor.actor, donor.critic)
    fresh = MappoTrainer("cooperative_pair", SMALL, seed=12, dt=0.1,
                         observation={"heading_encoding": "sincos"})
    mappo_run.warm_start(fresh, tmp_path / "init-s5.mappo.zip")
    for a, b in zip(donor.actor.parameters(), fresh.actor.parameters(), strict=True):
        assert torch.equal(a, b)
    for a, b in zip(donor.critic.parameters(), fresh.critic.parameters(), strict=True):
        assert torch.equal(a, b)
    hp = _hyperparams(tmp_path)
    hp.write_text(hp.read_text() + f"init_policy: {tmp_path}/init-s{{seed}}.mappo.zip\n")
    out = tmp_path / "run"
    assert main(["train", "--algo", "mappo", "--hyperparams", str(hp), "--steps", "128",
                 "--seed", "5", "--out", str(out)]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["init_policy"] == f"{tmp_path}/init-s5.mappo.zip"
    assert main(["train", "--algo", "mappo", "--hyperparams", str(hp), "--steps", "128",
                 "--seed", "6", "--out", str(tmp_path / "run6")]) == 2  # no init-s6 file


def test_the_best_policy_is_kept_safety_first() -> None:
    """Every agent home first, then the fewest encounters with a collision, then the return:
    of two evaluations with no encounter all home, the one without collisions is kept even
    with a lower return."""
    score = mappo_run.selection_score
    safe = {"all_goal": 0.0, "any_collision": 0.0, "mean_return": 100.0}
    risky = {"all_goal": 0.0, "any_collision": 0.01, "mean_return": 500.0}
    home = {"all_goal": 0.5, "any_collision": 0.2, "mean_return": -50.0}
    assert score(safe) > score(risky)
    assert score(home) > score(safe)
    # state.json's best record (iteration and the evaluation's keys) scores the same
    assert score({"iteration": 5, **safe}) == score(safe)


@pytest.mark.parametrize("name", ["mappo", "mappo_ghost", "mappo_curriculum", "mappo_four",
                                  "mappo_eight"])
def test_the_shipped_mappo_files_load(name: str) -> None:
    """Each shipped MAPPO hyperparameter file gives a valid configuration and scenario."""
    from acas_marl.sim.scenario_io import resolve_scenario
    from acas_marl.training.mappo import config_from_mapping

    hp = mappo_run.load_mappo_hyperparams(Path(name))
    run = {k: hp.pop(k) for k in mappo_run.RUN_KEYS if k in hp}
    config_from_mapping(hp)
    resolve_scenario(run.get("scenario", "cooperative_pair"), run.get("env_kwargs") or {})


def test_the_eight_starts_from_the_fours_actor(tmp_path: Path) -> None:
    """mappo_eight.yaml's curriculum: its eight aircraft observe three intruders each, so the
    shipped four's actor loads into it unchanged (the critic, over eight aircraft, does not)."""
    from acas_marl import pretrained
    from acas_marl.sim.scenario_io import resolve_scenario

    hp = mappo_run.load_mappo_hyperparams(Path("mappo_eight"))
    assert "{seed}" in hp["init_policy"]
    sc = resolve_scenario(hp["scenario"], hp["env_kwargs"])
    assert len(sc.aircraft) == 8 and sc.observation.n_intruders == 3
    small = MappoConfig(num_envs=2, rollout_steps=4, iterations=1, epochs=1, minibatches=1,
                        critic_share_params=False)
    trainer = MappoTrainer(sc, small, seed=0)
    critic_before = [p.clone() for p in trainer.critic.parameters()]
    four = pretrained.path("mappo-four")
    mappo_run.warm_start(trainer, four)
    _, actor, _ = load_policy(four)
    for a, b in zip(trainer.actor.parameters(), actor.parameters(), strict=True):
        assert torch.equal(a, b)
    for a, b in zip(trainer.critic.parameters(), critic_before, strict=True):
        assert torch.equal(a, b)
