"""Hardening of the result files (issue 11): evaluate's --out is written whole or not at all
(concurrent runs, a kill -9, an existing or unwritable directory, stale files), its memory is
bounded before the run, and plot and train --resume answer corrupt inputs with one line and
exit status 2 (a truncated newest checkpoint: --resume falls back to the one before)."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from acas_marl.cli import main

ROOT = Path(__file__).resolve().parents[1]
TINY_HP = Path(__file__).with_name("tiny_ppo.yaml")
#: a fast evaluation: the baseline needs no torch
QUICK = ["evaluate", "--policy", "baseline", "--no-progress", "--batch", "256"]


def _one_line_error(err: str, command: str, *texts: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"acas-marl {command}: error: "), err
    for text in texts:
        assert text in lines[0], err
    return lines[0]


def _rows(path: Path) -> dict[str, int]:
    with open(path, newline="") as f:
        runs: dict[str, int] = {}
        for row in csv.DictReader(f):
            runs[row["run"]] = runs.get(row["run"], 0) + 1
    return runs


def _consistent(out: Path) -> dict[str, object]:
    """One complete result set: the summary's episode count is every run's number of rows;
    no staging folder or lock is left beside it once the run is over."""
    summary = json.loads((out / "summary.json").read_text())
    assert _rows(out / "episodes.csv") == {"baseline": summary["episodes"]}
    for run in ("baseline",):
        assert sum(summary[run]["outcomes"].values()) == summary["episodes"]
    return summary


def _evaluate(out: Path, *extra: str, episodes: int = 20, seed: int = 0) -> int:
    return main([*QUICK, "--episodes", str(episodes), "--seed", str(seed), "--out", str(out),
                 *extra])


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


def _spawn(out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "acas_marl.cli", *QUICK, "--out", str(out), *extra],
        cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


# --- evaluate --out ----------------------------------------------------------------------------
def test_existing_out_refused_then_overwritten_without_stale_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ev"
    assert _evaluate(out, "--trajectories", "5") == 0
    assert "wrote " in capsys.readouterr().out
    assert (out / "trajectories.npz").is_file()
    (out / "mission.png").write_bytes(b"an old figure")  # as acas-marl plot leaves it
    before = (out / "summary.json").read_bytes()
    assert _evaluate(out, "--trajectories", "0", episodes=10) == 2
    captured = capsys.readouterr()
    _one_line_error(captured.err, "evaluate", "already holds evaluation results", "--overwrite")
    assert "P(NMAC)" not in captured.out  # refused before the run
    assert (out / "summary.json").read_bytes() == before
    assert _evaluate(out, "--trajectories", "0", "--overwrite", episodes=10) == 0
    said = capsys.readouterr().out.strip().splitlines()[-1]
    assert said.startswith(f"wrote {out}: episodes.csv, summary.json")
    assert "trajectories.npz" in said and "mission.png" in said  # what is gone
    assert sorted(p.name for p in out.iterdir()) == ["episodes.csv", "summary.json"]
    assert _consistent(out)["episodes"] == 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ev"]  # no staging, no lock left


def test_directory_with_other_files_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert _evaluate(out, "--overwrite") == 2
    _one_line_error(capsys.readouterr().err, "evaluate", "not evaluation results", "notes.txt")
    assert (out / "notes.txt").read_text() == "keep me"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _evaluate(empty, "--trajectories", "0") == 0  # an empty directory is fine
    _consistent(empty)


def test_unwritable_out_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cases = [Path(os.devnull) / "x"]  # under a file: unwritable even for root
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if not os.access(ro, os.W_OK):  # chmod binds (not root)
            cases += [ro, ro / "sub"]
        for out in cases:
            t0 = time.perf_counter()
            assert _evaluate(out, episodes=100000) == 2, out
            captured = capsys.readouterr()
            _one_line_error(captured.err, "evaluate", f"--out {out}")
            assert captured.out == ""  # nothing ran
            assert time.perf_counter() - t0 < 5.0
    finally:
        ro.chmod(0o755)


@pytest.mark.slow  # two evaluate processes (~8 s)
def test_concurrent_evaluates_leave_one_consistent_result(tmp_path: Path) -> None:
    """Two runs started together into one new --out, both allowed to overwrite: one complete
    set in the end, never files of both; the other refused (the lock) or run after the first."""
    out = tmp_path / "ev"
    runs = ((600, 1), (400, 2))
    procs = [_spawn(out, "--episodes", str(n), "--seed", str(s), "--trajectories", "0",
                    "--overwrite") for n, s in runs]
    results = [(p.wait(timeout=120), *p.communicate()) for p in procs]
    codes = [rc for rc, _, _ in results]
    assert set(codes) <= {0, 2} and 0 in codes, results
    for rc, _, err in results:
        if rc == 2:
            _one_line_error(err, "evaluate", f"--out {out}", "another acas-marl evaluate")
    summary = _consistent(out)
    finished = [(n, s) for (rc, _, _), (n, s) in zip(results, runs, strict=True) if rc == 0]
    assert (summary["episodes"], summary["seed"]) in finished
    assert sorted(p.name for p in out.iterdir()) == ["episodes.csv", "summary.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ev"]


def test_a_run_holding_the_directory_refuses_another(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from acas_marl.evaluation.files import ResultDirectory

    out = tmp_path / "ev"
    with ResultDirectory(out) as held:  # as a running evaluate holds it
        assert held.staging is not None and held.staging.parent == tmp_path
        assert _evaluate(out, "--overwrite") == 2
        _one_line_error(capsys.readouterr().err, "evaluate", "another acas-marl evaluate",
                        f"(pid {os.getpid()})")
    assert not out.exists() and not list(tmp_path.iterdir())  # nothing committed: nothing left
    assert _evaluate(out, "--trajectories", "0") == 0  # released
    _consistent(out)


@pytest.mark.parametrize(
    "moment", ["run", pytest.param("write", marks=pytest.mark.slow)]  # write: ~7 s
)
def test_killed_evaluate_leaves_old_or_new_complete_results(
    tmp_path: Path, moment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ev"
    assert _evaluate(out, "--trajectories", "3", episodes=30, seed=1) == 0
    old = (out / "summary.json").read_bytes()
    proc = _spawn(out, "--overwrite", "--episodes", "1500", "--seed", "2", "--trajectories",
                  "1500", "--trajectory-stride", "1")
    deadline = time.monotonic() + 90
    killed = False
    while time.monotonic() < deadline and proc.poll() is None:
        staging = list(tmp_path.glob(".ev.evaluate-new-*"))
        if staging and (moment == "run" or (staging[0] / "episodes.csv").exists()):
            time.sleep(0.3 if moment == "run" else 0.05)
            proc.send_signal(signal.SIGKILL)
            killed = True
            break
        time.sleep(0.01)
    proc.wait(timeout=30)
    proc.communicate()
    assert killed, "the run ended before it could be killed"
    summary = _consistent(out)  # the old set or the new one, complete
    if summary["episodes"] == 30:
        assert (out / "summary.json").read_bytes() == old
        assert np.load(out / "trajectories.npz")["baseline"].shape[0] == 3
    else:
        assert summary["episodes"] == 1500
    # the next run clears what the killed one left beside the directory
    assert list(tmp_path.glob(".ev.evaluate*"))
    capsys.readouterr()
    assert _evaluate(out, "--overwrite", "--trajectories", "0", episodes=5) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ev"]
    assert _consistent(out)["episodes"] == 5


def test_trajectory_memory_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from acas_marl.sim.scenario import paper
    from acas_marl.sim.scenario_io import save_scenario

    long = tmp_path / "long.yaml"
    save_scenario(paper().with_overrides(t_episode=10000.0), long)  # episodes still end at ~6 s
    out = tmp_path / "ev"
    t0 = time.perf_counter()
    assert main([*QUICK, "--scenario", str(long), "--episodes", "1000", "--out", str(out)]) == 2
    line = _one_line_error(capsys.readouterr().err, "evaluate", "GiB", "--trajectories",
                           "--trajectory-stride")
    assert "2 GiB" in line
    assert time.perf_counter() - t0 < 5.0 and not out.exists()
    assert main([*QUICK, "--scenario", str(long), "--episodes", "50", "--trajectories", "0",
                 "--out", str(out)]) == 0
    _consistent(out)


# --- plot on corrupt inputs --------------------------------------------------------------------
@pytest.fixture(scope="module")
def result_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("res") / "ev"
    assert _evaluate(out, "--trajectories", "4", episodes=12) == 0
    return out


def _junk(n: int) -> bytes:
    return np.random.default_rng(n).bytes(n)


def _cut(path: Path, fraction: float) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


def _cut_rows(path: Path) -> None:
    """Drop the last rows at a line boundary: a well-formed file that lacks episodes."""
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:-3]))


def _bad_npz(path: Path) -> None:
    np.savez(path, fields=np.array(["t", "x", "y", "d_cpa", "v_closing"]),
             agents=np.array(["a", "b"]), primary=np.array(0), baseline=np.zeros((3, 4)))


CORRUPT = {
    "episodes.csv cut mid-row": ("episodes.csv", lambda p: _cut(p, 0.6), "line"),
    "episodes.csv short": ("episodes.csv", _cut_rows, "summary.json counts 12"),
    "episodes.csv garbage": ("episodes.csv", lambda p: p.write_bytes(_junk(3000)), "episodes"),
    "episodes.csv empty": ("episodes.csv", lambda p: p.write_bytes(b""), "is empty"),
    "episodes.csv other": ("episodes.csv", lambda p: p.write_text("a,b\n1,2\n"), "no 'run' column"),
    "episodes.csv word": ("episodes.csv",
                          lambda p: p.write_text(p.read_text().replace("baseline,3,",
                                                                       "baseline,three,", 1)),
                          "episode = 'three' is not a number"),
    "summary.json cut": ("summary.json", lambda p: _cut(p, 0.5), "summary.json"),
    "summary.json garbage": ("summary.json", lambda p: p.write_bytes(_junk(500)),
                             "summary.json"),
    "summary.json list": ("summary.json", lambda p: p.write_text("[1, 2]"), "not a JSON object"),
    "trajectories.npz cut": ("trajectories.npz", lambda p: _cut(p, 0.5), "trajectories.npz"),
    "trajectories.npz garbage": ("trajectories.npz", lambda p: p.write_bytes(_junk(4000)),
                                 "trajectories.npz"),
    "trajectories.npz shapes": ("trajectories.npz", _bad_npz, "trajectories.npz"),
}


@pytest.mark.parametrize("case", sorted(CORRUPT))
def test_plot_corrupt_evaluation_inputs(
    tmp_path: Path, result_dir: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    name, corrupt, text = CORRUPT[case]
    d = tmp_path / "ev"
    shutil.copytree(result_dir, d)
    corrupt(d / name)
    capsys.readouterr()
    assert main(["plot", str(d)]) == 2
    _one_line_error(capsys.readouterr().err, "plot", text)
    assert not list(d.glob("*.png"))  # every input is checked before the first figure


EVALS = "timesteps,mean_reward,std_reward,mean_length,goal,collision,timeout,best\n" \
        "256,10.0,1.0,600,1,0,0,1\n512,12.0,1.0,601,1,0,0,1\n"


@pytest.mark.parametrize(("text", "message"), [
    (EVALS[:-12], "line 3"),  # cut short while a row was written
    ("\x00\xff\xfe garbage", "evaluations.csv"),
    (EVALS.replace("12.0", "twelve"), "mean_reward = 'twelve' is not a number"),
    ("step,reward\n1,2\n", "no 'timesteps' column"),
])
def test_plot_corrupt_evaluations_csv(
    tmp_path: Path, text: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "evaluations.csv").write_text(text, encoding="latin-1")
    assert main(["plot", str(tmp_path)]) == 2
    _one_line_error(capsys.readouterr().err, "plot", message)
    assert not list(tmp_path.glob("*.png"))


# --- train --resume ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("train") / "run"
    assert main(["train", "--steps", "512", "--eval-freq", "256", "--eval-episodes", "1",
                 "--checkpoint-freq", "256", "--no-progress", "--hyperparams", str(TINY_HP),
                 "--out", str(run)]) == 0
    assert [p.name for p in sorted((run / "checkpoints").iterdir())] == [
        "ckpt_000000256.zip", "ckpt_000000512.zip"]
    return run


def test_resume_falls_back_from_a_truncated_newest_checkpoint(
    tmp_path: Path, tiny_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    newest = run / "checkpoints" / "ckpt_000000512.zip"
    _cut(newest, 0.5)  # a crash while it was written (before writes were atomic)
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--steps", "768", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "skipping checkpoints/ckpt_000000512.zip, it does not load: " in err, err
    assert "from ckpt_000000256.zip at 256 steps" in err, err
    state = json.loads((run / "state.json").read_text())
    assert state["resumed_from"] == "checkpoints/ckpt_000000256.zip"
    assert state["timesteps"] == 768
    with zipfile.ZipFile(run / "checkpoints" / "ckpt_000000768.zip") as z:
        assert "policy.pth" in z.namelist()


def test_resume_with_no_readable_checkpoint(
    tmp_path: Path, tiny_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    for ckpt in (run / "checkpoints").iterdir():
        ckpt.write_bytes(b"PK\x03\x04 cut")
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--steps", "768", "--no-progress"]) == 2
    _one_line_error(capsys.readouterr().err, "train", "no checkpoint loads (2 tried)",
                    "ckpt_000000512.zip")


def _edit_json(path: Path, **changes: object) -> None:
    data = json.loads(path.read_text())
    data.update(changes)
    path.write_text(json.dumps(data))


RECORDS = {
    "config cut": ("config.json", lambda p: _cut(p, 0.5), "config.json: not valid JSON"),
    "config garbage": ("config.json", lambda p: p.write_bytes(_junk(300)), "config.json"),
    "config list": ("config.json", lambda p: p.write_text("[]"), "expected a JSON object"),
    "config eval_freq": ("config.json", lambda p: _edit_json(p, eval_freq="x"), "eval_freq"),
    "config seed": ("config.json", lambda p: _edit_json(p, seed=-1), "seed"),
    "config n_envs": ("config.json", lambda p: _edit_json(p, n_envs=None), "n_envs"),
    "config hyperparams": ("config.json", lambda p: _edit_json(p, hyperparams=[1]), "hyperparams"),
    "config vec": ("config.json", lambda p: _edit_json(p, vec="subproc"), "vec"),
    "state cut": ("state.json", lambda p: _cut(p, 0.5), "state.json: not valid JSON"),
    "state missing": ("state.json", lambda p: p.unlink(), "state.json: cannot read it"),
    "state garbage": ("state.json", lambda p: p.write_bytes(_junk(300)), "state.json"),
    "state segments": ("state.json", lambda p: _edit_json(p, segments={"a": 1}), "segments"),
    "state best": ("state.json", lambda p: _edit_json(p, best_mean_reward="high"),
                   "best_mean_reward"),
}


@pytest.mark.parametrize("case", sorted(RECORDS))
def test_resume_corrupt_run_record(
    tmp_path: Path, tiny_run: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    name, corrupt, text = RECORDS[case]
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    corrupt(run / name)
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--steps", "768", "--no-progress"]) == 2
    _one_line_error(capsys.readouterr().err, "train", text)
