"""Result files of ``acas-marl evaluate --out``: ``episodes.csv`` (one row per episode and run)
and ``trajectories.npz`` (the recorded tracks), and the readers that ``acas-marl plot`` uses."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.evaluation.engine import TRAJECTORY_FIELDS, EpisodeResults, d_safe, primary_aircraft
from acas_marl.sim.core import (
    ACCUMULATOR_FIELDS,
)
from acas_marl.sim.outcome import Outcome
from acas_marl.sim.scenario import Scenario

CSV_FIELDS: tuple[str, ...] = (
    "run", "episode", "seed", "outcome", "nmac", "steps", "t_end", "path_length", "min_d_sep",
    "min_abs_d_cpa", "time_threat", "cost_sum", "return",
)
_PER_AIRCRAFT = ("outcome", "path_length", "min_d_sep", "min_abs_d_cpa", "time_threat",
                 "cost_sum", "return", "t_end")


def _extra_aircraft(scenario: Scenario) -> list[int]:
    """Aircraft with their own columns in episodes.csv: every other one that has a goal or
    learns (scripted traffic without a goal, like the paper's, adds nothing of its own)."""
    i0 = primary_aircraft(scenario)
    return [
        i for i, ac in enumerate(scenario.aircraft)
        if i != i0 and (ac.goal is not None or ac.control == "learn")
    ]


def csv_header(scenario: Scenario) -> list[str]:
    """Columns of episodes.csv: the primary aircraft's, then ``<agent>.<field>`` of the other
    aircraft with a goal or a learning controller (cooperative scenarios)."""
    cols = list(CSV_FIELDS)
    for i in _extra_aircraft(scenario):
        cols += [f"{scenario.aircraft[i].name}.{f}" for f in _PER_AIRCRAFT]
    return cols


def write_episodes_csv(path: Path, runs: Mapping[str, EpisodeResults]) -> None:
    """One row per episode per run (floats written exactly, ``repr``-style; inf as ``inf``)."""
    first = next(iter(runs.values()))
    sc = first.scenario
    i0 = primary_aircraft(sc)
    extra = _extra_aircraft(sc)
    fi = {f: ACCUMULATOR_FIELDS.index(f) for f in ACCUMULATOR_FIELDS}
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(csv_header(sc))
        for name, res in runs.items():
            n = res.n
            names = np.array([o.label for o in Outcome if o >= 0])  # indexed by the code
            outc = np.clip(res.outcome, 0, 3)
            cols: list[list[Any]] = [
                [name] * n, list(range(n)), res.seeds.tolist(), names[outc[:, i0]].tolist(),
                res.nmac.astype(int).tolist(), res.steps.tolist(),
            ]
            cols += [res.acc[:, i0, fi[k]].tolist() for k in CSV_FIELDS[6:]]
            for i in extra:
                cols.append(names[outc[:, i]].tolist())
                cols += [res.acc[:, i, fi[k]].tolist() for k in _PER_AIRCRAFT[1:]]
            w.writerows(zip(*cols, strict=True))


def write_trajectories(path: Path, runs: Mapping[str, EpisodeResults]) -> None:
    """The recorded per-step fields of each run in one compressed .npz.

    Keys: ``<run>`` (K, L, N, F) float32 (NaN after an episode ends), ``<run>_seeds``,
    ``<run>_outcome`` (K, N) status codes, ``fields``, ``agents``, ``stride``, ``dt``.
    """
    first = next(iter(runs.values()))
    sc = first.scenario
    arrays: dict[str, Any] = {
        "fields": np.array(TRAJECTORY_FIELDS),
        "agents": np.array(sc.agents),
        "stride": np.array(first.traj_stride),
        "dt": np.array(sc.dt),
        "primary": np.array(primary_aircraft(sc)),
        "d_safe": np.array(d_safe(sc, primary_aircraft(sc))),
        "r_nmac": np.array(sum(sorted(a.r_collision for a in sc.aircraft)[:2])),
    }
    for name, res in runs.items():
        if res.trajectories is None:
            continue
        K = res.trajectories.shape[0]
        arrays[name] = res.trajectories
        arrays[f"{name}_seeds"] = res.seeds[:K]
        arrays[f"{name}_outcome"] = res.outcome[:K]
    np.savez_compressed(path, **arrays)


