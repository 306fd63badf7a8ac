"""``acas-marl plot DIR``: the paper's figures from an evaluation or a training run directory.

From an evaluation directory (``acas-marl evaluate --out DIR``):

| File                          | Paper   | Content                                            |
|-------------------------------|---------|----------------------------------------------------|
| ``trajectories_policy.png``   | Fig. 7  | every recorded test trajectory of the policy       |
| ``trajectories_baseline.png`` | Fig. 2  | the same encounters flown by the baseline          |
| ``separation.png``            | Fig. 8  | (a) d_cpa over time, (b) minimum d_sep per episode |
| ``threat_time.png``           | Fig. 9  | time to safety (time with v_closing < 0)           |
| ``mission.png``               | Fig. 10 | path length and time, policy against baseline      |

From a training run directory (``acas-marl train``): ``training.png`` (Fig. 6) from
``evaluations.csv``. Always: ``reward_components.png`` (Figs. 4-5), the functional forms of
eqs. 27-30 as the core computes them, for the scenario of the run.

Matplotlib runs on its Agg backend: no display needed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.errors import UserError
from acas_marl.evaluation.engine import d_safe, primary_aircraft
from acas_marl.evaluation.files import number_column, read_csv, read_episodes
from acas_marl.run_record import SCENARIO, RunDirectory, scenario_for
from acas_marl.sim.core import r_d_cpa, r_d_dev, r_d_goal, r_phi_goal
from acas_marl.sim.outcome import FINAL, Outcome

_OUTCOME_COLOURS = {"goal": "tab:green", "collision": "tab:red", "timeout": "tab:orange"}




def _figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (7.0, 4.5),
            share: bool = False) -> Any:
    """A figure and its axes grid; ``share``: panels that compare runs share both axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=share, sharey=share)
    return fig, axes


def _one_line(exc: BaseException, limit: int = 120) -> str:
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_evaluations(path: Path) -> list[dict[str, str]]:
    """evaluations.csv of a training run, one dict per evaluation (numbers checked).

    Raises:
        UserError: not a complete evaluations.csv, or a number column holds something else.
    """
    needed = ("timesteps", "mean_reward", "std_reward", "mean_length")
    header, rows, lines = read_csv(path, needed, "an evaluations.csv (acas-marl train)")
    for j, k in enumerate(header):
        if k in needed or k in _OUTCOME_COLOURS:
            number_column(path, k, [row[j] for row in rows], lines)
    return [dict(zip(header, row, strict=True)) for row in rows]


def read_trajectories(path: Path, n_aircraft: int) -> dict[str, np.ndarray]:
    """trajectories.npz as ``{key: array}``, checked against what the figures read.

    Args:
        path: the file.
        n_aircraft: the aircraft of the scenario the figures draw.

    Raises:
        UserError: not a readable .npz (cut short, garbage, pickled objects), or its arrays do
            not fit together or the scenario.
    """
    try:
        with np.load(path, allow_pickle=False) as npz:
            traj = {k: npz[k] for k in npz.files}
    except Exception as exc:  # numpy raises OSError, ValueError, BadZipFile, zlib.error, ...
        raise UserError(f"{path}: not a readable trajectories.npz ({_one_line(exc)})") from None
    bad = f"{path}: not a trajectories.npz of acas-marl evaluate"
    missing = [k for k in ("fields", "agents", "primary") if k not in traj]
    if missing:
        raise UserError(f"{bad} (no {missing[0]!r} array)")
    fields = [str(f) for f in np.atleast_1d(traj["fields"])]
    need = [f for f in ("t", "x", "y", "d_cpa", "v_closing") if f not in fields]
    if need:
        raise UserError(f"{bad} (no {need[0]!r} field)")
    for key in ("primary", "d_safe", "r_nmac"):
        if key in traj and (traj[key].shape != () or not np.issubdtype(traj[key].dtype,
                                                                        np.number)):
            raise UserError(f"{bad} ({key!r} is not a number)")
    for run in ("policy", "baseline"):
        if run not in traj:
            continue
        data, outcome = traj[run], traj.get(f"{run}_outcome")
        if data.ndim != 4 or not np.issubdtype(data.dtype, np.number) \
                or data.shape[3] != len(fields):
            raise UserError(f"{bad} ({run!r} is {data.dtype} {data.shape}, not "
                            f"(episodes, points, aircraft, {len(fields)}) numbers)")
        if outcome is None or outcome.shape != data.shape[:1] + data.shape[2:3] \
                or not np.issubdtype(outcome.dtype, np.integer):
            raise UserError(f"{bad} ({run}_outcome does not match {run!r})")
        if data.shape[2] != n_aircraft or len(np.atleast_1d(traj["agents"])) != n_aircraft:
            raise UserError(f"{path}: its tracks have {data.shape[2]} aircraft, the scenario "
                            f"{n_aircraft}; give the evaluation's scenario with --scenario")
    if not 0 <= int(traj["primary"]) < n_aircraft:
        raise UserError(f"{bad} (primary aircraft {int(traj['primary'])} of {n_aircraft})")
    return traj


def _airspace(ax: Any, scenario: Any, colours: dict[int, str] | None = None) -> None:
    """The airspace and the goal circles (in each aircraft's colour when given)."""
    from matplotlib.patches import Circle, Rectangle

    a = scenario.airspace
    ax.add_patch(Rectangle((0, 0), a.width, a.height, fill=False, lw=1.0, ec="0.3"))
    for i, ac in enumerate(scenario.aircraft):
        if ac.goal is not None:
            ec = (colours or {}).get(i, "tab:blue")
            ax.add_patch(Circle((ac.goal.x, ac.goal.y), ac.goal.radius, fill=False, ls="--",
                                ec=ec))
    m = 0.05 * max(a.width, a.height)
    ax.set_xlim(-m, a.width + m)
    ax.set_ylim(-m, a.height + m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, East)")
    ax.set_ylabel("y (m, North)")


def plot_trajectories(traj: Any, run: str, scenario: Any, path: Path, dpi: int) -> Path:
    """Figs. 2 and 7: every recorded trajectory.

    With one learning aircraft, its tracks are coloured by outcome and the other aircraft's are
    grey. With several (cooperative scenarios), every aircraft with a goal has its own colour
    and an NMAC is marked with a red cross where it happened.
    """
    from matplotlib.lines import Line2D

    data = traj[run]
    fields = list(traj["fields"])
    ix, iy = fields.index("x"), fields.index("y")
    outcome = traj[f"{run}_outcome"]
    primary = int(traj["primary"])
    agents = [str(a) for a in traj["agents"]]
    fig, axes = _figure(size=(8.0, 5.4))
    ax = axes[0, 0]
    K, _, N, _ = data.shape
    movers = [i for i, ac in enumerate(scenario.aircraft) if ac.goal is not None][:N]
    palette = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink",
               "tab:olive", "tab:cyan")
    colours = {i: palette[n % len(palette)] for n, i in enumerate(movers)}
    _airspace(ax, scenario, colours if len(movers) > 1 else None)
    handles: list[Any] = []
    if len(movers) > 1:
        for i in movers:
            colour = colours[i]
            for k in range(K):
                x, y = data[k, :, i, ix], data[k, :, i, iy]
                ok = np.isfinite(x)
                ax.plot(x[ok], y[ok], color=colour, lw=0.5, alpha=0.35)
                if outcome[k, i] == Outcome.COLLISION and ok.any():
                    last = np.flatnonzero(ok)[-1]
                    ax.plot([x[last]], [y[last]], marker="x", color="tab:red", ms=4)
            n_goal = int(np.sum(outcome[:, i] == Outcome.GOAL))
            handles.append(Line2D([], [], color=colour, label=f"{agents[i]}: goal {n_goal}/{K}"))
        handles.append(Line2D([], [], color="tab:red", marker="x", ls="", label="NMAC"))
    else:
        for k in range(K):
            for i in range(N):
                if i != primary:
                    x, y = data[k, :, i, ix], data[k, :, i, iy]
                    ok = np.isfinite(x)
                    ax.plot(x[ok], y[ok], color="0.55", lw=0.4, alpha=0.25)
        # the rarer outcomes last, so that they stay visible
        for code in (Outcome.GOAL, Outcome.TIMEOUT, Outcome.COLLISION):
            for k in np.flatnonzero(outcome[:, primary] == code).tolist():
                x, y = data[k, :, primary, ix], data[k, :, primary, iy]
                ok = np.isfinite(x)
                ax.plot(x[ok], y[ok], color=_OUTCOME_COLOURS[code.label], lw=0.5,
                        alpha=0.35 if code == Outcome.GOAL else 0.8)
        counts = {o.label: int(np.sum(outcome[:, primary] == o)) for o in FINAL}
        handles = [Line2D([], [], color=_OUTCOME_COLOURS[n], label=f"{n} ({counts[n]})")
                   for n in ("goal", "collision", "timeout")]
        handles.append(Line2D([], [], color="0.55", label="other aircraft"))
    ax.legend(handles=handles, loc="upper left", fontsize=8)
    label = "trained policy" if run == "policy" else "baseline (straight flight)"
    ax.set_title(f"{label}: {K} test encounters")
    fig.savefig(path, dpi=dpi)
    return path


def plot_separation(
    traj: Any | None, episodes: dict[str, dict[str, np.ndarray]], d_safe: float, r_nmac: float,
    path: Path, dpi: int,
) -> Path:
    """Fig. 8: (a) d_cpa of the primary aircraft over time, (b) per-episode minimum d_sep."""
    fig, axes = _figure(1, 2, size=(11.0, 4.2))
    ax = axes[0, 0]
    run = "policy" if "policy" in episodes else "baseline"
    if traj is not None and run in traj:
        fields = list(traj["fields"])
        it, ic, iv = fields.index("t"), fields.index("d_cpa"), fields.index("v_closing")
        data = traj[run]
        i0 = int(traj["primary"])
        for k in range(data.shape[0]):
            t, dc, vc = data[k, :, i0, it], data[k, :, i0, ic], data[k, :, i0, iv]
            ok = np.isfinite(t) & (vc <= 0)  # d_cpa while the intruder closes
            ax.plot(t[ok], dc[ok], color="tab:blue", lw=0.4, alpha=0.3)
        for s in (1, -1):
            ax.axhline(s * d_safe, color="tab:orange", ls="--", lw=1)
            ax.axhline(s * r_nmac, color="tab:red", ls="-", lw=1)
        ax.set_ylim(-4 * d_safe, 4 * d_safe)
        ax.set_title(f"(a) projected closest approach while closing ({run})")
    else:
        ax.text(0.5, 0.5, "no trajectories.npz", ha="center", transform=ax.transAxes)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("d_cpa (m)")
    ax = axes[0, 1]
    for name, colour in (("baseline", "0.6"), ("policy", "tab:blue")):
        if name in episodes:
            v = episodes[name]["min_d_sep"]
            ax.hist(v[np.isfinite(v)], bins=60, alpha=0.6, color=colour, label=name)
    ax.axvline(d_safe, color="tab:orange", ls="--", label=f"D_safe = {d_safe:.1f} m")
    ax.axvline(r_nmac, color="tab:red", label=f"NMAC = {r_nmac:.1f} m")
    ax.set_xlabel("minimum separation d_sep per episode (m)")
    ax.set_ylabel("episodes")
    ax.set_title("(b) minimum separation")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=dpi)
    return path


def plot_threat_time(episodes: dict[str, dict[str, np.ndarray]], path: Path, dpi: int) -> Path:
    """Fig. 9: time with v_closing < 0 (time to resolve the threat) per episode."""
    fig, axes = _figure()
    ax = axes[0, 0]
    for name, colour in (("baseline", "0.6"), ("policy", "tab:blue")):
        if name in episodes:
            v = episodes[name]["time_threat"]
            label = f"{name} (median {np.median(v):.2f} s)"
            ax.hist(v, bins=50, alpha=0.6, color=colour, label=label)
    ax.set_xlabel("time to safety: time with v_closing < 0 (s)")
    ax.set_ylabel("episodes")
    ax.set_title("Threat resolution time")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=dpi)
    return path


def plot_mission(episodes: dict[str, dict[str, np.ndarray]], path: Path, dpi: int) -> Path:
    """Fig. 10: path length against time of each episode, policy and baseline, by outcome."""
    runs = [name for name in ("baseline", "policy") if name in episodes]
    fig, axes = _figure(1, len(runs), size=(5.5 * len(runs), 4.2), share=True)
    for ax, name in zip(axes[0], runs, strict=True):
        e = episodes[name]
        for outcome, colour in _OUTCOME_COLOURS.items():
            m = e["outcome"] == outcome
            if m.any():
                ax.scatter(e["t_end"][m], e["path_length"][m], s=5, color=colour, alpha=0.5,
                           label=f"{outcome} ({int(m.sum())})")
        ax.set_xlabel("episode time (s)")
        ax.set_ylabel("path length (m)")
        ax.set_title(name)
        ax.legend(fontsize=8, markerscale=2)
    fig.savefig(path, dpi=dpi)
    return path


def plot_training(evals: Path, path: Path, dpi: int) -> Path:
    """Fig. 6: the periodic evaluation of a training run (evaluations.csv)."""
    rows = read_evaluations(evals)
    if not rows:
        raise UserError(f"{evals} has no evaluations yet")
    t = np.array([float(r["timesteps"]) for r in rows])
    mean = np.array([float(r["mean_reward"]) for r in rows])
    std = np.array([float(r["std_reward"]) for r in rows])
    length = np.array([float(r["mean_length"]) for r in rows])
    fig, axes = _figure(1, 3, size=(13.0, 3.8))
    ax = axes[0, 0]
    ax.plot(t, mean, color="tab:blue")
    ax.fill_between(t, mean - std, mean + std, color="tab:blue", alpha=0.2)
    best = [r.get("best") == "1" for r in rows]
    if any(best):
        ax.scatter(t[best], mean[best], color="tab:green", s=12, zorder=3, label="best so far")
        ax.legend(fontsize=8)
    ax.set_xlabel("timesteps")
    ax.set_ylabel("evaluation return (mean ± std)")
    ax = axes[0, 1]
    ax.plot(t, length, color="tab:purple")
    ax.set_xlabel("timesteps")
    ax.set_ylabel("mean episode length (steps)")
    ax = axes[0, 2]
    total = None
    for key in ("goal", "collision", "timeout"):
        if key in rows[0]:
            v = np.array([float(r[key]) for r in rows])
            total = v if total is None else total + v
    for key in ("goal", "collision", "timeout"):
        if key in rows[0] and total is not None:
            v = np.array([float(r[key]) for r in rows])
            ax.plot(t, 100 * v / np.maximum(total, 1), color=_OUTCOME_COLOURS[key], label=key)
    ax.set_xlabel("timesteps")
    ax.set_ylabel("evaluation outcomes (%)")
    ax.legend(fontsize=8)
    for ax in axes.flat:
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    fig.suptitle("Training (periodic evaluation)")
    fig.savefig(path, dpi=dpi)
    return path


def plot_reward_components(scenario: Any, path: Path, dpi: int) -> Path:
    """Figs. 4-5: R_phi_goal, R_d_cpa, R_d_dev and R_d_goal (eqs. 27-30 as intended)."""

    r = scenario.reward
    ac = next((a for a in scenario.aircraft if a.goal is not None), scenario.aircraft[0])
    d_safe = r.d_safe_factor * ac.r_collision
    if ac.goal is not None:
        st = ac.start
        start = st.options[0] if hasattr(st, "options") else st
        sx = start.x.low if hasattr(start.x, "low") else float(start.x)
        sy = start.y.low if hasattr(start.y, "low") else float(start.y)
        d0 = float(np.hypot(ac.goal.x - sx, ac.goal.y - sy))
    else:
        d0 = scenario.airspace.diagonal
    d_devmax = r.d_devmax if r.d_devmax is not None else 0.5 * d0
    d_goalmax = d0 + ac.speed_max * scenario.t_episode
    fig, axes = _figure(2, 2, size=(10.0, 7.0))
    dphi = np.linspace(0.0, 180.0, 361)
    axes[0, 0].plot(dphi, [r_phi_goal(x, r.k_phi_goal) for x in dphi])
    axes[0, 0].set_xlabel("Δφ_goal (deg)")
    axes[0, 0].set_title(f"(4a) R_φgoal = (1 - Δφ/180)^{r.k_phi_goal:g}")
    dc = np.linspace(-3 * d_safe, 3 * d_safe, 601)
    axes[0, 1].plot(dc, [r_d_cpa(x, d_safe, r.k_d_cpa) for x in dc])
    axes[0, 1].axvline(d_safe, color="tab:orange", ls="--", lw=1)
    axes[0, 1].axvline(-d_safe, color="tab:orange", ls="--", lw=1, label=f"±D_safe = {d_safe:g} m")
    axes[0, 1].legend(fontsize=8)
    axes[0, 1].set_xlabel("d_cpa (m)")
    axes[0, 1].set_title(f"(4b) R_dcpa = min(1, (|d_cpa|/D_safe)^{r.k_d_cpa:g})")
    dd = np.linspace(-1.2 * d_devmax, 1.2 * d_devmax, 601)
    axes[1, 0].plot(dd, [r_d_dev(x, d_devmax, r.k_d_dev) for x in dd])
    axes[1, 0].set_xlabel("d_dev (m)")
    axes[1, 0].set_title(f"(5a) R_ddev, D_devmax = {d_devmax:.1f} m")
    dg = np.linspace(0.0, d_goalmax, 601)
    axes[1, 1].plot(dg, [r_d_goal(x, d_goalmax, r.k_d_goal) for x in dg])
    axes[1, 1].axvline(d0, color="0.5", ls=":", lw=1, label=f"d_goal(0) = {d0:.1f} m")
    axes[1, 1].legend(fontsize=8)
    axes[1, 1].set_xlabel("d_goal (m)")
    axes[1, 1].set_title(f"(5b) R_dgoal, d_goalmax = {d_goalmax:.1f} m")
    for ax in axes.flat:
        ax.set_ylabel("step reward component")
        ax.set_ylim(-0.05, 1.05)
    fig.savefig(path, dpi=dpi)
    return path


def _read_summary(directory: Path) -> dict[str, Any] | None:
    """The directory's summary.json, or None when there is none.

    Raises:
        UserError: it is there but not a JSON object.
    """
    summary = directory / "summary.json"
    if not summary.is_file():
        return None
    try:
        data = json.loads(summary.read_text())
    except (OSError, ValueError, RecursionError) as exc:  # UnicodeDecodeError: a ValueError
        raise UserError(f"{summary}: not a readable evaluation summary "
                        f"({_one_line(exc)})") from None
    if not isinstance(data, dict):
        raise UserError(f"{summary}: not an evaluation summary (not a JSON object)")
    return data


def _scenario_for(directory: Path, arg: str | None, summary: dict[str, Any] | None) -> Any:
    """The scenario of an evaluation or run directory: ``--scenario`` when given, else the one
    its ``summary.json`` names, else the run's own (:class:`acas_marl.run_record.RunDirectory`),
    else the paper's."""
    if arg is not None:
        return scenario_for(arg)[0]
    named = summary.get("scenario_arg") if summary is not None else None
    if isinstance(named, str):
        return scenario_for(named)[0]
    record = RunDirectory(directory)
    if record.is_run or record.file(SCENARIO).is_file():
        return record.scenario()
    return scenario_for(None)[0]


def _check_counts(path: Path, episodes: dict[str, dict[str, np.ndarray]],
                  summary: dict[str, Any] | None) -> None:
    """Every run of episodes.csv has the episodes summary.json counts: files of one result."""
    if not episodes:
        raise UserError(f"{path} has no episodes")
    n = summary.get("episodes") if summary is not None else None
    if not isinstance(n, int) or isinstance(n, bool):
        return
    for run, cols in episodes.items():
        if len(cols["run"]) != n:
            raise UserError(f"{path} has {len(cols['run'])} episodes of run {run!r} where "
                            f"summary.json counts {n}: the files are not of one evaluation "
                            "(cut short, or mixed from two)")


def make_plots(directory: Path, out: Path, scenario_arg: str | None = None,
               dpi: int = 120) -> list[Path]:
    """Every figure the files in ``directory`` allow; returns the PNGs written.

    Raises:
        UserError: nothing to plot, an input file that is corrupt or does not fit the others,
            or an ``out`` that cannot be written.
    """
    written: list[Path] = []
    episodes_csv = directory / "episodes.csv"
    traj_npz = directory / "trajectories.npz"
    evals = directory / "evaluations.csv"
    if not (episodes_csv.is_file() or evals.is_file()):
        raise UserError(
            f"{directory}: neither episodes.csv (acas-marl evaluate --out) nor evaluations.csv "
            "(acas-marl train) is there; nothing to plot"
        )
    summary = _read_summary(directory)
    scenario = _scenario_for(directory, scenario_arg, summary)
    episodes = None
    if episodes_csv.is_file():  # every input read and checked before the first figure
        episodes = read_episodes(episodes_csv)
        _check_counts(episodes_csv, episodes, summary)
    traj = read_trajectories(traj_npz, len(scenario.aircraft)) if traj_npz.is_file() else None
    if evals.is_file():
        read_evaluations(evals)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create it ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise UserError(f"--out {out}: the directory is not writable")
    if traj is not None:
        for run in ("policy", "baseline"):
            if run in traj:
                png = out / f"trajectories_{run}.png"
                written.append(plot_trajectories(traj, run, scenario, png, dpi))
    if episodes is not None:
        i0 = primary_aircraft(scenario)
        ds = d_safe(scenario, i0)
        r_nmac = sum(sorted(a.r_collision for a in scenario.aircraft)[:2])
        if traj is not None:
            ds = float(traj.get("d_safe", ds))
            r_nmac = float(traj.get("r_nmac", r_nmac))
        written.append(plot_separation(traj, episodes, ds, r_nmac, out / "separation.png", dpi))
        written.append(plot_threat_time(episodes, out / "threat_time.png", dpi))
        written.append(plot_mission(episodes, out / "mission.png", dpi))
    if evals.is_file():
        written.append(plot_training(evals, out / "training.png", dpi))
    written.append(plot_reward_components(scenario, out / "reward_components.png", dpi))
    return written
