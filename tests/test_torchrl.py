"""TorchRL: the PettingZoo env in TorchRL's wrapper, and the native batched env over the core."""

from __future__ import annotations

import numpy as np
import pytest

import acas_marl
from acas_marl.sim.outcome import Outcome

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl", reason="needs acas_marl[torchrl]")

from torchrl.envs.utils import check_env_specs  # noqa: E402

from acas_marl.torchrl import AcasTorchRLEnv, pettingzoo_env  # noqa: E402


def test_numeric_infos_carry_the_same_information() -> None:
    named = acas_marl.parallel_env("two_intruders")
    numeric = acas_marl.parallel_env("two_intruders", numeric_infos=True)
    _, i1 = named.reset(seed=5)
    _, i2 = numeric.reset(seed=5)
    names = named.possible_agents
    for _ in range(400):
        if not named.agents:
            break
        acts = {a: np.array([0.3]) for a in named.agents}
        _, _, _, _, i1 = named.step(acts)
        _, _, _, _, i2 = numeric.step(acts)
        for a in i1:
            assert all(isinstance(v, (int, float)) for v in i2[a].values())
            j = i2[a]["intruder"]
            assert i1[a]["intruder"] == (None if j < 0 else names[j])
            label = i1[a]["outcome"]
            assert i2[a]["outcome"] == (int(Outcome.ACTIVE) if label is None
                                        else int(Outcome.from_label(label)))
            rest = {k: v for k, v in i1[a].items() if k not in ("intruder", "outcome")}
            assert rest == {k: i2[a][k] for k in rest}


@pytest.mark.parametrize("scenario", ["paper", "cooperative_pair"])
def test_pettingzoo_wrapper_passes_check_env_specs(scenario: str) -> None:
    env = pettingzoo_env(scenario, seed=0)
    check_env_specs(env, seed=0)
    td = env.rollout(30)
    groups = {"paper": {"ownship", "traffic"}, "cooperative_pair": {"ownship"}}[scenario]
    assert set(env.group_map) == groups
    assert td["next", "ownship", "info", "outcome"].dtype.is_floating_point


@pytest.mark.parametrize("scenario", ["paper", "cooperative_pair", "cooperative_four",
                                      "cooperative_eight"])
def test_native_env_passes_check_env_specs(scenario: str) -> None:
    env = AcasTorchRLEnv(scenario, num_envs=16, seed=0)
    check_env_specs(env, seed=0)
    n = {"paper": 1, "cooperative_pair": 2, "cooperative_four": 4, "cooperative_eight": 8}[scenario]
    assert env.full_action_spec["agents", "action"].shape == (16, n, 1)


@pytest.mark.parametrize("scenario", ["paper", "cooperative_pair"])
def test_native_env_is_the_pettingzoo_env(scenario: str) -> None:
    """Row k after set_seed(s) flies AcasParallelEnv.reset(seed=s + k)'s encounter, step for
    step, with the same actions (scripted aircraft flown by ScriptedAgents)."""
    from acas_marl.envs.wrappers import ScriptedAgents

    E, s = 4, 11
    env = AcasTorchRLEnv(scenario, num_envs=E, seed=s)
    td = env.reset()
    rng = np.random.default_rng(0)
    refs = [ScriptedAgents(acas_marl.parallel_env(scenario)) for _ in range(E)]
    obs = [r.reset(seed=s + k)[0] for k, r in enumerate(refs)]
    agents = env.agents
    for k in range(E):
        np.testing.assert_array_equal(td["agents", "observation"][k].numpy(),
                                      np.stack([obs[k][a] for a in agents]))
    for _ in range(1200):
        a = rng.uniform(-1, 1, size=(E, len(agents), 1)).astype(np.float32)
        td["agents", "action"] = torch.from_numpy(a)
        out = env.step(td)["next"]
        for k, ref in enumerate(refs):
            live = [x for x in agents if x in ref.agents]
            if not live:
                continue
            o, r, term, trunc, _ = ref.step({x: a[k, agents.index(x)] for x in live})
            for x in live:
                j = agents.index(x)
                assert out["agents", "mask"][k, j]
                assert out["agents", "reward"][k, j, 0].item() == pytest.approx(r[x], rel=1e-6)
                assert bool(out["agents", "terminated"][k, j, 0]) == term[x]
                assert bool(out["agents", "truncated"][k, j, 0]) == trunc[x]
                np.testing.assert_array_equal(out["agents", "observation"][k, j].numpy(), o[x])
        td = out
        if out["done"].all():
            break
    assert out["done"].all()  # every encounter ended within the step limit


def test_native_env_masks_finished_agents_and_resets_finished_encounters() -> None:
    env = AcasTorchRLEnv("cooperative_four", num_envs=64, seed=3)
    td = env.reset()
    rng = np.random.default_rng(1)
    seen_partial = resets = 0
    for _ in range(1500):
        td["agents", "action"] = torch.from_numpy(
            rng.uniform(-1, 1, size=(64, 4, 1)).astype(np.float32))
        stepped, td = env.step_and_maybe_reset(td)
        nxt = stepped["next"]
        g = nxt["agents"]
        assert torch.equal(g["done"], g["terminated"] | g["truncated"])
        assert torch.equal(nxt["done"][:, 0], g["done"][..., 0].all(-1))
        # a finished agent is masked out, earns nothing and stays done
        was = stepped["agents", "mask"]
        assert not g["mask"][~was].any()
        assert (g["reward"][~g["mask"]] == 0).all()
        assert g["done"][~g["mask"]].all()
        seen_partial += int((g["done"][..., 0].any(-1) & ~nxt["done"][:, 0]).sum())
        ended = nxt["done"][:, 0]
        resets += int(ended.sum())
        # ... and the encounters that ended start afresh in the returned root
        assert td["agents", "mask"][ended].all() and not td["done"][ended].any()
    assert seen_partial > 0 and resets > 64  # agents finish apart; encounters restart


def test_native_env_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        AcasTorchRLEnv("paper", num_envs=0)
    env = AcasTorchRLEnv("paper", num_envs=2, seed=0)
    td = env.reset()
    td["agents", "action"] = torch.full((2, 1, 1), float("nan"))
    with pytest.raises(ValueError, match="not finite"):
        env.step(td)


def test_quick_benchmark_prints_its_table(capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_torchrl.py"
    spec = importlib.util.spec_from_file_location("bench_torchrl", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert bench.main(["--quick", "--scenarios", "cooperative_pair"]) == 0
    out = capsys.readouterr().out
    row = next(ln for ln in out.splitlines() if ln.startswith("| cooperative_pair |"))
    assert row.count("|") == 7 and "load average" in out
