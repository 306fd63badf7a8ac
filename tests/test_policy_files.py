"""Policy files are read without unpickling (issue 11): a crafted SB3 zip runs nothing under
``evaluate``, ``render`` or ``train --resume``, and the safe loader flies exactly the policy
``PPO.load`` gives."""

from __future__ import annotations

import base64
import io
import json
import os
import pickle
import re
import shlex
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from acas_marl import pretrained
from acas_marl.cli import build_parser, main
from acas_marl.errors import UserError
from acas_marl.evaluation import SB3Controller, load_policy
from acas_marl.policy_file import describe, load_safe
from acas_marl.sim.scenario import paper
from acas_marl.sim.scenario_io import load_scenario


class _Payload:
    """Unpickling this appends a line to ``marker`` through ``os.system`` (issue 11's
    attack); the pickle names only ``posix.system`` and the command."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Callable[..., Any], tuple[str]]:
        return os.system, (f"echo unpickled >> {shlex.quote(str(self.marker))}",)


def _rewrite(src: Path, dst: Path, edit: Callable[[str, bytes], bytes | None]) -> Path:
    """Copy the zip ``src`` to ``dst``, each entry through ``edit(name, bytes)`` (None drops
    the entry)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            new = edit(item.filename, zin.read(item))
            if new is not None:
                zout.writestr(item.filename, new)
    return dst


def _edit_data(src: Path, dst: Path, change: Callable[[dict[str, Any]], None]) -> Path:
    def edit(name: str, raw: bytes) -> bytes:
        if name != "data":
            return raw
        data = json.loads(raw)
        change(data)
        return json.dumps(data, indent=4).encode()

    return _rewrite(src, dst, edit)


def _poison(src: Path, dst: Path, field: str, marker: Path) -> Path:
    """``src`` with the cloudpickled ``field`` of its ``data`` replaced by :class:`_Payload`."""
    blob = base64.b64encode(pickle.dumps(_Payload(marker))).decode()

    def change(data: dict[str, Any]) -> None:
        assert ":serialized:" in data[field], field
        data[field] = {":type:": data[field][":type:"], ":serialized:": blob}

    return _edit_data(src, dst, change)


def _marker_lines(marker: Path) -> int:
    return len(marker.read_text().splitlines()) if marker.exists() else 0


def _one_error_line(err: str, command: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"acas-marl {command}: error: "), err


@pytest.fixture
def evil_paper(tmp_path: Path) -> Callable[[str], tuple[Path, Path]]:
    """The shipped policy with one poisoned field, beside a copy of its scenario."""

    def make(field: str) -> tuple[Path, Path]:
        marker = tmp_path / "marker.txt"
        evil = _poison(pretrained.path(), tmp_path / "evil.zip", field, marker)
        shutil.copy(pretrained.path().with_suffix(".yaml"), evil.with_suffix(".yaml"))
        return evil, marker

    return make


# --- the attack -------------------------------------------------------------------------------
@pytest.mark.parametrize("field", ["ep_info_buffer", "policy_class"])
def test_malicious_zip_runs_nothing(
    evil_paper: Callable[[str], tuple[Path, Path]], tmp_path: Path, field: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A payload in a field the policy does not need: evaluate and render work; in the policy
    class: they refuse in one line. Neither runs it; --trust-policy does, once."""
    evil, marker = evil_paper(field)
    rc = main(["evaluate", "--policy", str(evil), "--episodes", "5", "--no-progress"])
    out, err = capsys.readouterr()
    assert not marker.exists()
    if field == "ep_info_buffer":
        assert rc == 0, err
        assert re.search(r"^\s*GOAL\s+5 \(\s*100\.00 %\)", out, re.MULTILINE), out
    else:
        assert rc == 2
        _one_error_line(err, "evaluate")
        assert "evil.zip" in err and "policy class" in err

    gif = tmp_path / "e.gif"
    rc = main(["render", "--policy", str(evil), "--out", str(gif), "--width", "64",
               "--frame-every", "16"])
    _, err = capsys.readouterr()
    assert not marker.exists()
    if field == "ep_info_buffer":
        assert rc == 0, err
        assert gif.stat().st_size > 0
    else:
        assert rc == 2
        _one_error_line(err, "render")

    # the payload is real: SB3's loader runs it, and only once (only the file's algorithm)
    rc = main(["evaluate", "--policy", str(evil), "--episodes", "5", "--no-progress",
               "--trust-policy"])
    _, err = capsys.readouterr()
    assert _marker_lines(marker) == 1
    if field == "ep_info_buffer":
        assert rc == 0, err
    else:
        assert rc == 2
        _one_error_line(err, "evaluate")
        assert "not a loadable Stable-Baselines3 PPO model" in err


def test_trust_policy_option() -> None:
    parser = build_parser()
    for command in ("evaluate", "render"):
        assert parser.parse_args([command, "--policy", "x"]).trust_policy is False
        assert parser.parse_args([command, "--policy", "x", "--trust-policy"]).trust_policy


def test_weights_are_not_unpickled(tmp_path: Path) -> None:
    """policy.pth holding a pickled object: torch.load(weights_only=True) refuses it."""
    import torch

    marker = tmp_path / "marker.txt"
    buf = io.BytesIO()
    torch.save({"mlp_extractor.policy_net.0.weight": _Payload(marker)}, buf)
    evil = _rewrite(pretrained.path(), tmp_path / "evil.zip",
                    lambda name, raw: buf.getvalue() if name == "policy.pth" else raw)
    with pytest.raises(UserError, match=r"policy\.pth is not plain tensors") as exc:
        load_policy(evil)
    assert "\n" not in str(exc.value)
    assert not marker.exists()


# --- the safe loader flies the same policy ------------------------------------------------------
def test_shipped_policy_bit_identical() -> None:
    """200 random observations: the safe loader's actions equal PPO.load's bit for bit, through
    predict and through the batched controller's fused path."""
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    path = pretrained.path()
    safe, ref = load_safe(path), PPO.load(path, device="cpu")
    assert safe.observation_space == ref.observation_space
    assert safe.action_space == ref.action_space
    assert safe.num_timesteps == ref.num_timesteps == 2031616
    rng = np.random.default_rng(0)
    space = ref.observation_space
    obs = rng.uniform(space.low, space.high, (200, *space.shape)).astype(np.float32)
    a, _ = safe.predict(obs, deterministic=True)
    b, _ = ref.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a, b)
    for i in range(0, 200, 40):  # one observation at a time, as the one-encounter path
        np.testing.assert_array_equal(safe.predict(obs[i], deterministic=True)[0],
                                      ref.predict(obs[i], deterministic=True)[0])
    fast, slow = SB3Controller(safe), SB3Controller(ref)
    assert fast._plan is not None
    np.testing.assert_array_equal(fast.act(obs), slow.act(obs))
    sc = load_scenario(path.with_suffix(".yaml"))
    np.testing.assert_array_equal(load_policy(path, sc).act(obs), slow.act(obs))


def _sb3_model(kind: str) -> Any:
    import gymnasium
    import torch
    from stable_baselines3 import A2C, PPO, SAC

    torch.set_num_threads(1)
    env = gymnasium.make("acas_marl/Acas2D-v0", scenario="paper")
    if kind == "ppo_relu":
        return PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=1, device="cpu",
                   policy_kwargs={"net_arch": {"pi": [32, 16], "vf": [8]},
                                  "activation_fn": torch.nn.ReLU, "log_std_init": -0.5})
    if kind == "ppo_sde":
        return PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=2, device="cpu",
                   use_sde=True, policy_kwargs={"net_arch": [16]})
    if kind == "a2c":
        return A2C("MlpPolicy", env, n_steps=8, seed=3, device="cpu")
    assert kind == "sac"
    return SAC("MlpPolicy", env, buffer_size=100, seed=4, device="cpu")


@pytest.mark.parametrize("kind", ["ppo_relu", "ppo_sde", "a2c"])
def test_other_architectures_bit_identical(tmp_path: Path, kind: str) -> None:
    """policy_kwargs pickled because of a class (activation_fn, A2C's RMSprop), gSDE."""
    import torch
    from stable_baselines3 import A2C, PPO

    model = _sb3_model(kind)
    with torch.no_grad():  # move the action head away from its near-zero init
        model.policy.action_net.weight.mul_(20.0)
    path = tmp_path / f"{kind}.zip"
    model.save(path)
    ref = (A2C if kind == "a2c" else PPO).load(path, device="cpu")
    safe = load_safe(path)
    assert safe.algorithm == ("A2C" if kind == "a2c" else "PPO")
    obs = np.random.default_rng(5).uniform(-1, 1, (200, 8)).astype(np.float32)
    np.testing.assert_array_equal(safe.predict(obs, deterministic=True)[0],
                                  ref.predict(obs, deterministic=True)[0])
    np.testing.assert_array_equal(SB3Controller(safe).act(obs), SB3Controller(ref).act(obs))


# --- refusals -----------------------------------------------------------------------------------
def test_other_algorithms_need_trust(tmp_path: Path) -> None:
    path = tmp_path / "sac.zip"
    _sb3_model("sac").save(path)
    assert describe(path).algorithm == "SAC"
    with pytest.raises(UserError, match=r"is a SAC model; .*--trust-policy") as exc:
        load_policy(path, paper())
    assert "\n" not in str(exc.value) and "sac.zip" in str(exc.value)
    ctrl = load_policy(path, paper(), trust=True)
    assert ctrl.act(np.zeros((3, 8), np.float32)).shape == (3,)


def _ppo_zip(tmp_path: Path) -> Path:
    path = tmp_path / "ppo.zip"
    if not path.exists():
        _sb3_model("ppo_relu").save(path)
    return path


def _drop_attributes(data: dict[str, Any]) -> None:
    entry = data["observation_space"]
    data["observation_space"] = {k: entry[k] for k in (":type:", ":serialized:")}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["policy_kwargs"].update(activation_fn="<class 'evil.Payload'>"),
         "activation_fn .*evil.Payload.* is not supported"),
        (lambda d: d["policy_kwargs"].update(net_arch=[8, {"pi": [8]}]),
         "net_arch .* is not supported"),
        (lambda d: d["policy_kwargs"].update(features_extractor_class="<class 'x.Y'>"),
         "features_extractor_class .* is not supported"),
        (lambda d: d["policy_kwargs"].update(lr_schedule="<function f>"),
         r"policy_kwargs\.lr_schedule is not supported"),
        (lambda d: d["policy_kwargs"].update(net_arch={"pi": [64, 64], "vf": [8]}),
         "policy.pth does not fit"),
        (lambda d: [d.pop(k) for k in ("clip_range", "n_steps")], "unknown algorithm"),
        (_drop_attributes, r"cannot read its observation space \(Box\)"),
    ],
)
def test_refusals_are_one_line(
    tmp_path: Path, change: Callable[[dict[str, Any]], None], message: str
) -> None:
    bad = _edit_data(_ppo_zip(tmp_path), tmp_path / "bad.zip", change)
    with pytest.raises(UserError, match=message) as exc:
        load_safe(bad)
    assert "\n" not in str(exc.value) and "bad.zip" in str(exc.value)


def test_unreadable_space_falls_back_to_the_scenario(tmp_path: Path) -> None:
    """An old zip whose space is only a pickle: load_policy builds the policy for the
    scenario's observation space."""
    good = _ppo_zip(tmp_path)
    old = _edit_data(good, tmp_path / "old.zip", _drop_attributes)
    obs = np.random.default_rng(6).uniform(-1, 1, (50, 8)).astype(np.float32)
    np.testing.assert_array_equal(load_policy(old, paper()).act(obs),
                                  load_policy(good, paper()).act(obs))


def test_not_a_policy_file(tmp_path: Path) -> None:
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"not a zip")
    with pytest.raises(UserError, match="not a loadable"):
        load_policy(junk)
    empty = _rewrite(pretrained.path(), tmp_path / "empty.zip",
                     lambda name, raw: None if name == "data" else raw)
    with pytest.raises(UserError, match="no 'data' entry"):
        load_policy(empty)
    with pytest.raises(UserError, match="no 'data' entry"):
        load_policy(empty, trust=True)


# --- train --resume -------------------------------------------------------------------------
TINY_HP = Path(__file__).with_name("tiny_ppo.yaml")


def _train(argv: list[str]) -> int:
    import argparse

    from acas_marl.cli import train as train_cli
    from acas_marl.training import trainer

    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)
    return trainer.run(parser.parse_args(argv))


def _same(a: Any, b: Any) -> bool:
    """Equal nested state dicts: same structure, tensors equal element by element."""
    import torch

    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    return bool(a == b)


def _weights(path: Path, entry: str) -> Any:
    import torch

    with zipfile.ZipFile(path) as z:
        return torch.load(io.BytesIO(z.read(entry)), weights_only=True)


def test_resume_does_not_unpickle_and_matches_ppo_load(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run resumed from a poisoned checkpoint runs nothing and trains exactly as one resumed
    through PPO.load from the clean checkpoint: same weights, optimizer state and counters."""
    from stable_baselines3 import PPO

    import acas_marl.policy_zip as policy_file
    import acas_marl.training.trainer as trainer

    safe_run, ref_run = tmp_path / "safe", tmp_path / "ref"
    assert _train(["--steps", "256", "--eval-freq", "256", "--eval-episodes", "1",
                   "--checkpoint-freq", "256", "--no-progress", "--hyperparams", str(TINY_HP),
                   "--out", str(safe_run)]) == 0
    shutil.copytree(safe_run, ref_run)
    marker = tmp_path / "marker.txt"
    ckpt = sorted((safe_run / "checkpoints").glob("ckpt_*.zip"))[-1]
    clean = tmp_path / "clean.zip"
    shutil.copy(ckpt, clean)
    _poison(clean, ckpt, "ep_info_buffer", marker)
    resume = ["--steps", "512", "--no-progress", "--resume"]
    assert _train([*resume, str(safe_run)]) == 0
    assert not marker.exists()
    monkeypatch.setattr(trainer, "load_checkpoint",
                        lambda path, env, config, run_dir: PPO.load(path, env=env, device="cpu"))
    assert _train([*resume, str(ref_run)]) == 0
    for entry in ("policy.pth", "policy.optimizer.pth"):
        assert _same(_weights(safe_run / "final_model.zip", entry),
                     _weights(ref_run / "final_model.zip", entry)), entry
    for run in (safe_run, ref_run):
        data = policy_file.read_data(run / "final_model.zip")
        assert data["num_timesteps"] == 512
    assert (policy_file.read_data(safe_run / "final_model.zip")["_n_updates"]
            == policy_file.read_data(ref_run / "final_model.zip")["_n_updates"])


def test_resume_refuses_a_checkpoint_that_does_not_fit(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert _train(["--steps", "128", "--eval-freq", "128", "--eval-episodes", "1",
                   "--checkpoint-freq", "128", "--no-progress", "--hyperparams", str(TINY_HP),
                   "--out", str(run)]) == 0
    ckpt = sorted((run / "checkpoints").glob("ckpt_*.zip"))[-1]
    shutil.copy(_ppo_zip(tmp_path), ckpt)  # another architecture (ReLU, 32-16 / 8)
    with pytest.raises(UserError, match="does not fit the run's policy"):
        _train(["--steps", "256", "--no-progress", "--resume", str(run)])
