"""Monte-Carlo safety evaluation: a policy and the baseline on the same encounters.

Layers, each importing only the ones before it:

* :mod:`~acas_marl.evaluation.stats`: exact intervals and tests (scipy.stats);
* :mod:`~acas_marl.evaluation.controllers`: what flies an aircraft (SB3 models on a batch);
* :mod:`~acas_marl.evaluation.engine`: the batched engine over one core;
  :mod:`~acas_marl.evaluation.workers`: the same over every core;
  :mod:`~acas_marl.evaluation.reference`: the one-encounter path the engine is tested against;
* :mod:`~acas_marl.evaluation.summary`, :mod:`~acas_marl.evaluation.multi_agent`: the numbers
  of a run (one aircraft, every aircraft);
* :mod:`~acas_marl.evaluation.files`, :mod:`~acas_marl.evaluation.report`: result files (and
  their readers) and the printed report.
"""

from acas_marl.evaluation.controllers import Controller, SB3Controller, load_policy
from acas_marl.evaluation.engine import (
    TRAJECTORY_FIELDS,
    EpisodeResults,
    baseline_controllers,
    encounters,
    policy_controllers,
    run_batched,
)
from acas_marl.evaluation.files import write_episodes_csv, write_trajectories
from acas_marl.evaluation.reference import run_reference
from acas_marl.evaluation.report import format_report
from acas_marl.evaluation.summary import compare, summarize

__all__ = [
    "TRAJECTORY_FIELDS",
    "Controller",
    "EpisodeResults",
    "SB3Controller",
    "baseline_controllers",
    "compare",
    "encounters",
    "format_report",
    "load_policy",
    "policy_controllers",
    "run_batched",
    "run_reference",
    "summarize",
    "write_episodes_csv",
    "write_trajectories",
]
