"""Model selection by the worst encounter family: which model of a run is its best model.

By default a run keeps, as its best model, the one with the highest mean return in the periodic
evaluation on the training scenario. On a mixture of encounter families that average hides a
family the policy forgets (docs/generalisation.md, "Checkpoints, family by family"), so a
hyperparameter file may choose the best model by its *worst* family instead::

    select:
      scenarios: [random_encounters, two_intruders, crossing, overtaking, head_on, paper]
      episodes: 2000     # encounters of each scenario per selection
      every: 131072      # steps between selections

Every ``every`` steps the model flies ``episodes`` encounters of each scenario (each flown with
the training scenario's ``dt`` and observation settings, as ``acas-marl evaluate`` flies a
policy) and scores, per scenario, the NMAC rate of the primary aircraft. The model with the
smallest worst-scenario NMAC rate is kept as ``best_model.zip`` (ties: the higher mean GOAL
over the scenarios, then the earlier model); each selection is a row of ``selection.csv``.
The encounters are the same at every selection, drawn from seeds of the run's own range that
neither training, its periodic evaluation nor ``acas-marl evaluate --seed S`` use
(:func:`validation_seeds`), so that a model is chosen on other encounters than it is reported on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from acas_marl.errors import UserError
from acas_marl.evaluation.controllers import SB3Controller
from acas_marl.evaluation.engine import policy_controllers, primary_aircraft, run_batched
from acas_marl.run_record import flown_as
from acas_marl.seeding import EVAL_SEED_BASE, callback_seeds
from acas_marl.sim.outcome import Outcome
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import resolve_scenario

#: The keys of a ``select`` mapping.
SELECT_KEYS = ("scenarios", "episodes", "every")


@dataclass(frozen=True)
class Selection:
    """The ``select`` setting of a hyperparameter file (module docstring)."""

    scenarios: tuple[str, ...]
    episodes: int
    every: int


def parse_selection(value: Any, where: str) -> Selection | None:
    """The :class:`Selection` of a hyperparameter file's ``select`` value (None: absent).

    Raises:
        UserError: not a mapping of :data:`SELECT_KEYS`, an empty or non-string scenario list,
            a scenario that does not load, or a count that is not a positive integer.
    """
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise UserError(f"{where}: select must be a mapping with keys {list(SELECT_KEYS)}, "
                        f"got {type(value).__name__}")
    unknown = sorted(set(value) - set(SELECT_KEYS))
    if unknown:
        raise UserError(f"{where}: select: unknown key(s) {unknown}; known: {list(SELECT_KEYS)}")
    names = value.get("scenarios")
    if (not isinstance(names, list) or not names
            or not all(isinstance(n, str) and n for n in names)):
        raise UserError(f"{where}: select.scenarios must be a non-empty list of scenario names "
                        f"or YAML paths, got {names!r}")
    if len(set(names)) != len(names):
        raise UserError(f"{where}: select.scenarios names a scenario twice: {names}")
    counts = {}
    for key, default in (("episodes", 2000), ("every", 131072)):
        n = value.get(key, default)
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise UserError(f"{where}: select.{key} must be a positive integer, got {n!r}")
        counts[key] = n
    if counts["episodes"] > EVAL_SEED_BASE // 2:
        raise UserError(f"{where}: select.episodes must be at most {EVAL_SEED_BASE // 2}")
    for name in names:
        try:
            resolve_scenario(name)
        except UserError as exc:
            raise UserError(f"{where}: select.scenarios: {exc}") from None
        except (ValueError, TypeError, OSError) as exc:
            raise UserError(f"{where}: select.scenarios: {name}: {exc}") from None
    return Selection(tuple(names), counts["episodes"], counts["every"])


def family_scenarios(selection: Selection, trained_on: Scenario) -> dict[str, Scenario]:
    """Each scenario of ``selection`` flown with the ``dt`` and observation settings of the
    training scenario ``trained_on``, by name.

    Raises:
        UserError: a scenario with more other aircraft than the policy observes, or whose
            episode is not a whole number of the training ``dt``.
    """
    out = {}
    for name in selection.scenarios:
        sc, _ = flown_as(resolve_scenario(name), trained_on, "the trained policy",
                         f"the training scenario {trained_on.name!r}")
        out[name] = sc
    return out


def validation_seeds(seed: int, n: int) -> np.ndarray:
    """The ``n`` reset seeds of every selection of run ``seed``: the top of its callback range
    (:func:`acas_marl.seeding.callback_seeds`), which the periodic evaluation, counting up from
    its bottom, would reach only after ``10^9 - n`` episodes."""
    return callback_seeds(seed, n, EVAL_SEED_BASE - n)


def family_rates(model: Any, scenarios: Mapping[str, Scenario],
                 seeds: np.ndarray) -> dict[str, dict[str, float]]:
    """NMAC and GOAL rates of the primary aircraft, per scenario, of an SB3 model flying
    ``seeds`` in the batched engine (deterministic actions, no rewards)."""
    ctrl = SB3Controller(model)
    out = {}
    for name, sc in scenarios.items():
        r = run_batched(sc, seeds, policy_controllers(sc, ctrl))
        own = r.outcome[:, primary_aircraft(sc)]
        out[name] = {"nmac": float(np.mean(own == Outcome.COLLISION)),
                     "goal": float(np.mean(own == Outcome.GOAL))}
    return out


def score(rates: Mapping[str, Mapping[str, float]]) -> tuple[float, float]:
    """(worst-scenario NMAC rate, mean GOAL rate) of :func:`family_rates`' result."""
    return (max(v["nmac"] for v in rates.values()),
            float(np.mean([v["goal"] for v in rates.values()])))


def is_better(new: tuple[float, float], best: Any) -> bool:
    """Whether score ``new`` beats the best so far (``best``: a [worst, mean goal] pair, or
    None before the first selection): a smaller worst NMAC rate, or the same and more GOAL."""
    if best is None:
        return True
    worst, goal = float(best[0]), float(best[1])
    if math.isclose(new[0], worst, rel_tol=0.0, abs_tol=1e-12):
        return new[1] > goal + 1e-12
    return new[0] < worst
