"""MAPPO / IPPO on the native TorchRL env: finished agents masked, the centralised critic
sees every aircraft, a short run trains (acas_marl.training.mappo)."""

from __future__ import annotations

import io
import math
import zipfile
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl", reason="needs acas_marl[torchrl]")

from tensordict import TensorDict  # noqa: E402

from acas_marl.errors import UserError  # noqa: E402
from acas_marl.training.mappo import (  # noqa: E402
    MappoConfig,
    MappoTrainer,
    advantages,
    build_actor,
    build_critic,
    build_loss,
    config_from_mapping,
    load_policy,
    masked_loss,
    save_policy,
)

N, D, T, END = 2, 8, 6, 2  # agents, obs features, steps; agent 0's last real step is END


def _episode(gen: torch.Generator, truncated: bool, actor: object) -> TensorDict:
    """One encounter (batch (1, T)), two agents: agent 1 flies all T steps, agent 0 finishes
    at step END (terminated, or truncated), as the env writes it: afterwards its mask is
    False, its reward 0 and its done flags stay set."""
    mask = torch.ones(1, T, N, dtype=torch.bool)
    mask[0, END + 1:, 0] = False
    nmask = mask.clone()
    nmask[0, END:, 0] = False
    done = torch.zeros(1, T, N, 1, dtype=torch.bool)
    done[0, END:, 0] = True
    term = done.clone() if not truncated else torch.zeros_like(done)
    trunc = done.clone() if truncated else torch.zeros_like(done)
    reward = torch.randn(1, T, N, 1, generator=gen)
    reward[0, END + 1:, 0] = 0.0
    td = TensorDict({
        "agents": TensorDict({"observation": torch.randn(1, T, N, D, generator=gen),
                              "mask": mask}, batch_size=(1, T, N)),
        "next": TensorDict({"agents": TensorDict({
            "observation": torch.randn(1, T, N, D, generator=gen), "mask": nmask,
            "reward": reward, "done": done, "terminated": term, "truncated": trunc},
            batch_size=(1, T, N))}, batch_size=(1, T)),
    }, batch_size=(1, T))
    with torch.no_grad():
        actor(td)  # type: ignore[operator]  # actions and their log-probabilities
    return td


def _loss_and_grads(algo: str, td: TensorDict) -> tuple[torch.Tensor, list[torch.Tensor]]:
    torch.manual_seed(0)
    cfg = MappoConfig(algo=algo)
    arch = cfg.architecture(N, D)
    actor, critic = build_actor(arch), build_critic(arch)
    loss = build_loss(actor, critic, cfg)
    data = advantages(loss, td.clone())
    total = masked_loss(loss, data.reshape(-1))["loss"]
    params = list(loss.parameters())
    grads = torch.autograd.grad(total, params, allow_unused=True)
    return total.detach(), [torch.zeros_like(p) if g is None else g
                            for p, g in zip(params, grads, strict=True)]


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
@pytest.mark.parametrize("truncated", [False, True])
def test_transitions_after_an_agents_end_do_not_enter_the_loss(algo: str,
                                                               truncated: bool) -> None:
    gen = torch.Generator().manual_seed(3)
    torch.manual_seed(0)
    actor = build_actor(MappoConfig(algo=algo).architecture(N, D))
    td = _episode(gen, truncated, actor)
    base_loss, base_grads = _loss_and_grads(algo, td)

    after = td.clone()  # agent 0's transitions after its end: everything replaced
    sl = (0, slice(END + 1, None), 0)
    for key in [("agents", "observation"), ("next", "agents", "observation"),
                ("agents", "action"), ("agents", "sample_log_prob")]:
        x = after.get(key)
        x[sl] = 50.0 * torch.randn(x[sl].shape, generator=gen) + 7.0
    after.get(("next", "agents", "reward"))[sl] = 1e4
    loss, grads = _loss_and_grads(algo, after)
    torch.testing.assert_close(loss, base_loss, rtol=0, atol=1e-6)
    for g, b in zip(grads, base_grads, strict=True):
        torch.testing.assert_close(g, b, rtol=0, atol=1e-6)

    before = td.clone()  # the control: agent 0's last real reward does count
    before.get(("next", "agents", "reward"))[0, END, 0] += 5.0
    assert not torch.allclose(_loss_and_grads(algo, before)[0], base_loss, atol=1e-4)


@pytest.mark.parametrize("share", [True, False])
def test_centralised_critic_sees_every_aircraft_and_ippos_does_not(share: bool) -> None:
    gen = torch.Generator().manual_seed(0)
    n = 4
    obs = torch.randn(5, n, D, generator=gen)
    td = TensorDict({"agents": TensorDict({"observation": obs,
                                           "critic_mask": torch.ones(5, n, dtype=torch.bool)},
                                          batch_size=(5, n))}, batch_size=(5,))
    other = td.clone()
    other["agents", "observation"][:, 3] += 1.0  # only agent 3's observation moves
    for algo, sees in (("mappo", True), ("ippo", False)):
        torch.manual_seed(1)
        critic = build_critic(MappoConfig(algo=algo, critic_share_params=share)
                              .architecture(n, D))
        with torch.no_grad():
            v0 = critic(td.clone())["agents", "state_value"][:, 0]
            v1 = critic(other.clone())["agents", "state_value"][:, 0]
            v3 = critic(td.clone())["agents", "state_value"][:, 3]
            v3b = critic(other.clone())["agents", "state_value"][:, 3]
        assert bool((v0 - v1).abs().min() > 1e-7) is sees, algo  # agent 0's value
        assert (v3 - v3b).abs().min() > 1e-7  # agent 3's own value always moves
    # a finished agent's observation is zeroed in the centralised critic's input
    critic = build_critic(MappoConfig(algo="mappo").architecture(n, D))
    for x in (td, other):
        x["agents", "critic_mask"][:, 3] = False
    with torch.no_grad():
        torch.testing.assert_close(critic(td.clone())["agents", "state_value"],
                                   critic(other.clone())["agents", "state_value"])


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_short_training_run_on_cooperative_pair(algo: str) -> None:
    cfg = MappoConfig(algo=algo, num_envs=32, rollout_steps=40, iterations=3, epochs=2,
                      minibatches=2)
    tr = MappoTrainer("cooperative_pair", cfg, seed=0, dt=0.1)  # 100-step episodes
    before = [p.detach().clone() for p in tr.actor.parameters()]
    stats = tr.train()
    assert [s.iteration for s in stats] == [0, 1, 2]
    assert all(math.isfinite(x) for s in stats
               for x in (s.loss, s.loss_objective, s.loss_critic))
    assert sum(s.episodes for s in stats) > 0  # agents finished and their returns counted
    assert all(0 < s.agent_steps <= 32 * 40 * 2 for s in stats)
    assert any(not torch.equal(a, b) for a, b in zip(before, tr.actor.parameters(),
                                                     strict=True))


def test_config_refuses_bad_values() -> None:
    with pytest.raises(ValueError, match="algo"):
        MappoConfig(algo="ppo")
    with pytest.raises(ValueError, match="num_envs"):
        MappoConfig(num_envs=0)
    with pytest.raises(ValueError, match="unknown MAPPO hyperparameter"):
        config_from_mapping({"lr": 1e-3})
    assert config_from_mapping({"hidden": [32]}).hidden == (32,)


def test_policy_file_round_trip_and_refusals(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                             ) -> None:
    arch = MappoConfig(algo="mappo", hidden=(16, 16)).architecture(2, D)
    torch.manual_seed(5)
    actor, critic = build_actor(arch), build_critic(arch)
    f = save_policy(tmp_path / "p.zip", arch, actor, critic)
    arch2, actor2, critic2 = load_policy(f)
    assert arch2 == arch
    for a, b in ((actor, actor2), (critic, critic2)):
        sa, sb = a.state_dict(), b.state_dict()
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)

    class Evil:  # a pickle that calls print when unpickled
        def __reduce__(self) -> tuple[object, tuple[str]]:
            return (print, ("unpickled: ran code",))

    buf = io.BytesIO()
    torch.save({"x": Evil()}, buf)
    evil = tmp_path / "evil.zip"
    with zipfile.ZipFile(f) as z, zipfile.ZipFile(evil, "w") as out:
        for n in z.namelist():
            out.writestr(n, buf.getvalue() if n == "actor.pt" else z.read(n))
    with pytest.raises(UserError, match="cannot load the MAPPO policy"):
        load_policy(evil)
    assert "ran code" not in capsys.readouterr().out
    with zipfile.ZipFile(tmp_path / "empty.zip", "w"):
        pass
    with pytest.raises(UserError, match="not a MAPPO policy file"):
        load_policy(tmp_path / "empty.zip")
    (tmp_path / "text.zip").write_text("hello")
    with pytest.raises(UserError, match="cannot read"):
        load_policy(tmp_path / "text.zip")


def test_cli_train_mappo_writes_a_run_directory(tmp_path: Path) -> None:
    import json

    from acas_marl.cli import main

    out = tmp_path / "run"
    assert main(["train", "--algo", "ippo", "--steps", "2000", "--n-envs", "16",
                 "--eval-episodes", "8", "--out", str(out)]) == 0
    for name in ("config.json", "scenario.yaml", "state.json", "evaluations.csv",
                 "best_policy.mappo.zip", "final_policy.mappo.zip"):
        assert (out / name).is_file(), name
    assert any((out / "tb").iterdir())  # TensorBoard events
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == "ippo" and config["hyperparams"]["num_envs"] == 16
    state = json.loads((out / "state.json").read_text())
    assert state["best"] is not None and state["iterations"] >= 1
    arch, _, _ = load_policy(out / "best_policy.mappo.zip")
    assert arch["algo"] == "ippo" and arch["n_agents"] == 2
    assert main(["train", "--algo", "ippo", "--steps", "2000", "--out", str(out)]) == 2


def _two_agent_episode(late_reward: float) -> TensorDict:
    """One encounter of T steps: agent 0 reaches its goal at step END, agent 1 flies on and
    earns ``late_reward`` at step T - 2 and ends at T - 1 (all three done flags as the env
    writes them, the root's done when both have finished)."""
    gen = torch.Generator().manual_seed(7)
    mask = torch.ones(1, T, N, dtype=torch.bool)
    mask[0, END + 1:, 0] = False
    done = torch.zeros(1, T, N, 1, dtype=torch.bool)
    done[0, END:, 0] = True
    done[0, T - 1, 1] = True
    reward = torch.zeros(1, T, N, 1)
    reward[0, END, 0] = 1.0
    reward[0, T - 2, 1] = late_reward
    root = torch.zeros(1, T, 1, dtype=torch.bool)
    root[0, T - 1] = True
    return TensorDict({
        "agents": TensorDict({"observation": torch.randn(1, T, N, D, generator=gen),
                              "mask": mask}, batch_size=(1, T, N)),
        "next": TensorDict({
            "agents": TensorDict({"observation": torch.randn(1, T, N, D, generator=gen),
                                  "mask": mask.clone(), "reward": reward, "done": done,
                                  "terminated": done.clone(),
                                  "truncated": torch.zeros_like(done)}, batch_size=(1, T, N)),
            "done": root, "terminated": root.clone(), "truncated": torch.zeros_like(root)},
            batch_size=(1, T)),
    }, batch_size=(1, T))


@pytest.mark.parametrize("credit", ["agent", "team"])
def test_team_credit_gives_a_finished_agent_its_partners_later_reward(credit: str) -> None:
    """With ``credit="team"`` agent 0's value target at step 0 (before it finished) moves with
    agent 1's reward after agent 0's end; with ``"agent"`` it does not."""
    cfg = MappoConfig(credit=credit, critic_share_params=True)
    arch = cfg.architecture(N, D)
    torch.manual_seed(0)
    loss = build_loss(build_actor(arch), build_critic(arch), cfg)
    targets = []
    for late in (0.0, 10.0):
        td = advantages(loss, _two_agent_episode(late), timeout="terminal", credit=credit)
        targets.append(td.get(("agents", "value_target"))[0, 0, 0, 0].item())
    moved = abs(targets[1] - targets[0]) > 1e-3
    assert moved == (credit == "team"), targets
