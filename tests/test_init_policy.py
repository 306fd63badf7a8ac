"""``init_policy:``: a PPO run that starts from a policy file (acas_marl.training.init_policy)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from acas_marl import pretrained
from acas_marl.cli import main
from acas_marl.errors import UserError
from acas_marl.sim.scenario_io import resolve_scenario
from acas_marl.training.init_policy import load_init_policy, resolve_init_policy


def test_a_shipped_name_a_path_and_the_seed_placeholder_resolve(tmp_path: Path) -> None:
    assert resolve_init_policy(None, 0, "w") is None
    assert resolve_init_policy("general", 0, "w") == str(pretrained.path("general"))
    (tmp_path / "run-s3").mkdir()
    (tmp_path / "run-s3" / "best_model.zip").write_bytes(b"")
    assert resolve_init_policy(str(tmp_path / "run-s{seed}" / "best_model"), 3, "w") == str(
        tmp_path / "run-s3" / "best_model.zip")


@pytest.mark.parametrize(("value", "message"), [
    (5, "init_policy must be a shipped policy's name"),
    ("", "init_policy must be a shipped policy's name"),
    ("nowhere/model.zip", "init_policy 'nowhere/model.zip': no such policy file"),
    ("mvp", "init_policy 'mvp' is a scripted policy"),
    ("runs/{run}.zip", "the only placeholder a path may hold is {seed}"),
])
def test_bad_values_are_one_line_errors(value: object, message: str) -> None:
    with pytest.raises(UserError, match=r"^--hyperparams h\.yaml: ") as err:
        resolve_init_policy(value, 0, "--hyperparams h.yaml")
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_policy_for_other_observations_is_refused() -> None:
    general = str(pretrained.path("general"))
    assert load_init_policy(general, resolve_scenario("general_train")) is not None
    with pytest.raises(UserError, match=r"observations of shape \(31,\), the run's are"):
        load_init_policy(general, resolve_scenario("paper"))


def test_a_refused_init_policy_makes_no_run_directory(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    hp = tmp_path / "h.yaml"
    hp.write_text("scenario: paper\ninit_policy: general\n")
    out = tmp_path / "run"
    assert main(["train", "--hyperparams", str(hp), "--out", str(out), "--no-progress"]) == 2
    assert "observations of shape" in capsys.readouterr().err
    assert not out.exists()


def test_training_starts_from_the_policy_and_records_it(tmp_path: Path) -> None:
    from acas_marl.policy_file import load_safe

    hp = tmp_path / "h.yaml"
    hp.write_text("scenario: general_train\ninit_policy: general\nvec: batched\nn_envs: 4\n"
                  "n_steps: 8\nbatch_size: 32\nn_epochs: 1\nlearning_rate: 1.0e-12\n")
    out = tmp_path / "run"
    assert main(["train", "--hyperparams", str(hp), "--steps", "32", "--eval-freq", "1000000",
                 "--no-progress", "--out", str(out)]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["init_policy"] == str(pretrained.path("general"))
    ours = load_safe(out / "final_model.zip").policy.state_dict()
    theirs = load_safe(pretrained.path("general")).policy.state_dict()
    assert ours.keys() == theirs.keys()
    for k in theirs:  # one update at a learning rate of 1e-12 moves nothing visibly
        np.testing.assert_allclose(ours[k].numpy(), theirs[k].numpy(), atol=1e-6, err_msg=k)
