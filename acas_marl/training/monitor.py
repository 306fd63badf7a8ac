"""The SB3 callback of a training run: periodic evaluation keeping the best model, checkpoints,
the progress bar and the stop flag that SIGINT/SIGTERM set."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.envs.single_agent import AcasGymEnv
from acas_marl.evaluation.controllers import SB3Controller
from acas_marl.evaluation.engine import policy_controllers, run_batched
from acas_marl.run_record import save_model_atomic, write_json_atomic
from acas_marl.seeding import callback_seeds
from acas_marl.sim.core import ACCUMULATOR_FIELDS
from acas_marl.sim.outcome import Outcome
from acas_marl.sim.scenario import Scenario
from acas_marl.training.selection import (
    Selection,
    family_rates,
    is_better,
    score,
)


# -- evaluation during training ---------------------------------------------------------------
def run_episodes(
    predict: Callable[[np.ndarray], np.ndarray], env: AcasGymEnv, seeds: Any
) -> dict[str, Any]:
    """Fly one episode per reset seed with ``predict(obs) -> action``; rewards and outcomes."""
    returns: list[float] = []
    lengths: list[int] = []
    outcomes = {"goal": 0, "collision": 0, "timeout": 0}
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        total, n, done = 0.0, 0, False
        info: dict[str, Any] = {}
        while not done:
            obs, r, term, trunc, info = env.step(predict(obs))
            total += r
            n += 1
            done = term or trunc
        returns.append(total)
        lengths.append(n)
        outcomes[str(info["outcome"])] += 1
    return {"returns": np.asarray(returns), "lengths": np.asarray(lengths), **outcomes}


def batched_episodes(model: Any, scenario: Scenario, seeds: np.ndarray) -> dict[str, Any]:
    """The same numbers as :func:`run_episodes` on the same seeds, from the batched engine:
    every episode at once, the policy's actor run on the whole batch (about a hundred times
    faster than one ``model.predict`` per step).

    With one learning aircraft: its return, the episode's steps and its outcome. With several
    (one shared policy): the sum of their returns, and the outcome as
    :class:`acas_marl.envs.shared_policy.JointEvalEnv` counts it (collision if any aircraft
    collided, goal if every learning aircraft with a goal reached it, else timeout).
    """
    res = run_batched(scenario, seeds, policy_controllers(scenario, SB3Controller(model)),
                      rewards=True)
    learners = [i for i, ac in enumerate(scenario.aircraft) if ac.control == "learn"]
    returns = res.acc[:, learners, ACCUMULATOR_FIELDS.index("return")].sum(axis=1)
    if len(learners) == 1:
        out = res.outcome[:, learners[0]]
        goal, coll = out == Outcome.GOAL, out == Outcome.COLLISION
    else:
        with_goal = [i for i in learners if scenario.aircraft[i].goal is not None]
        coll = np.any(res.outcome[:, learners] == Outcome.COLLISION, axis=1)
        goal = ~coll & np.all(res.outcome[:, with_goal] == Outcome.GOAL, axis=1)
    n_goal, n_coll = int(goal.sum()), int(coll.sum())
    return {"returns": returns, "lengths": res.steps.astype(np.float64), "goal": n_goal,
            "collision": n_coll, "timeout": res.n - n_goal - n_coll}


def model_predictor(model: Any) -> Callable[[np.ndarray], np.ndarray]:
    """Deterministic actions of an SB3 model, one observation at a time."""

    def predict(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(obs, deterministic=True)
        return np.asarray(action)

    return predict



EVAL_FIELDS = ("timesteps", "mean_reward", "std_reward", "mean_length", "goal", "collision",
               "timeout", "best")


# -- the callback -----------------------------------------------------------------------------
def make_monitor(
    run_dir: Path,
    scenario: Scenario,
    seed: int,
    eval_freq: int,
    eval_episodes: int,
    checkpoint_freq: int,
    total_steps: int,
    state: dict[str, Any],
    progress: bool,
    selection: tuple[Selection, dict[str, Scenario], np.ndarray] | None = None,
) -> Any:
    """The SB3 callback of a run: an evaluation of ``eval_episodes`` episodes of ``scenario``
    every ``eval_freq`` steps (:func:`batched_episodes`) keeping the best model, checkpoints,
    the progress bar, and the stop flag that SIGINT/SIGTERM set (SB3 is imported only here,
    when training).

    With ``selection`` (the ``select`` setting, its scenarios as flown and the validation
    seeds: :mod:`acas_marl.training.selection`) the best model is chosen by the worst scenario
    instead, every ``selection.every`` steps; the periodic evaluation is still run and logged.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class _Monitor(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.stop_requested = False
            self.reached_total = False
            self.state = state
            self.bar: Any = None

        def _on_training_start(self) -> None:
            t = self.num_timesteps
            self.next_eval = (t // eval_freq + 1) * eval_freq
            self.next_ckpt = (t // checkpoint_freq + 1) * checkpoint_freq
            if selection is not None:
                every = selection[0].every
                self.next_select = (t // every + 1) * every
            self.last_bar = t
            if progress:
                from tqdm import tqdm

                self.bar = tqdm(total=total_steps, initial=t, unit="step", dynamic_ncols=True,
                                desc="train", smoothing=0.05)

        def _on_step(self) -> bool:
            t = self.num_timesteps
            if self.bar is not None and t - self.last_bar >= 1024:
                self.bar.update(t - self.last_bar)
                self.last_bar = t
            if t >= self.next_eval:
                self.next_eval += eval_freq
                self.evaluate()
            if selection is not None and t >= self.next_select:
                self.next_select += selection[0].every
                self.select()
            if t >= self.next_ckpt:
                self.next_ckpt += checkpoint_freq
                self.checkpoint()
            rollout = int(getattr(self.model, "n_steps", 1))
            if t >= total_steps and self.locals.get("n_steps", 0) + 1 < rollout:
                # mid-rollout: SB3 would finish it past --steps. On a rollout's last step it
                # is left to finish, so that the rollout is learned from and learn() ends.
                self.reached_total = True
                return False
            return not self.stop_requested

        def evaluate(self) -> None:
            st = self.state
            seeds = callback_seeds(seed, eval_episodes, st["eval_episodes_done"])
            res = batched_episodes(self.model, scenario, seeds)
            st["eval_episodes_done"] += eval_episodes
            mean = float(res["returns"].mean())
            best = st["best_mean_reward"] is None or mean > st["best_mean_reward"]
            if best:
                st["best_mean_reward"] = mean
                if selection is None:  # else the selection chooses the best model
                    st["best_timesteps"] = self.num_timesteps
                    save_model_atomic(self.model, run_dir / "best_model.zip")
            row = {
                "timesteps": self.num_timesteps, "mean_reward": mean,
                "std_reward": float(res["returns"].std()),
                "mean_length": float(res["lengths"].mean()), "goal": res["goal"],
                "collision": res["collision"], "timeout": res["timeout"],
                # with a selection, the kept model is marked in selection.csv instead
                "best": int(best and selection is None),
            }
            path = run_dir / "evaluations.csv"
            new = not path.exists()
            with open(path, "a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=EVAL_FIELDS)
                if new:
                    w.writeheader()
                w.writerow(row)
            for key in ("mean_reward", "mean_length", "goal", "collision"):
                self.logger.record(f"eval/{key}", row[key])
            self.logger.dump(self.num_timesteps)
            st["timesteps"] = self.num_timesteps
            write_json_atomic(run_dir / "state.json", st)
            if self.bar is not None:
                self.bar.set_postfix(eval=f"{mean:.0f}", goal=f"{res['goal']}/{eval_episodes}",
                                     refresh=False)

        def select(self) -> None:
            assert selection is not None
            _, scenarios, seeds = selection
            st = self.state
            rates = family_rates(self.model, scenarios, seeds)
            new = score(rates)
            best = is_better(new, st.get("best_selection"))
            if best:
                st["best_selection"] = [new[0], new[1]]
                st["best_timesteps"] = self.num_timesteps
                save_model_atomic(self.model, run_dir / "best_model.zip")
            row: dict[str, Any] = {"timesteps": self.num_timesteps, "worst_nmac": new[0],
                                   "mean_goal": new[1], "best": int(best)}
            for name, v in rates.items():
                row[f"{name}:nmac"] = v["nmac"]
                row[f"{name}:goal"] = v["goal"]
            path = run_dir / "selection.csv"
            new_file = not path.exists()
            with open(path, "a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(row))
                if new_file:
                    w.writeheader()
                w.writerow(row)
            self.logger.record("select/worst_nmac", new[0])
            self.logger.record("select/mean_goal", new[1])
            self.logger.dump(self.num_timesteps)
            st["timesteps"] = self.num_timesteps
            write_json_atomic(run_dir / "state.json", st)

        def checkpoint(self) -> Path:
            ckpt_dir = run_dir / "checkpoints"
            ckpt_dir.mkdir(exist_ok=True)
            path = ckpt_dir / f"ckpt_{self.num_timesteps:09d}.zip"
            save_model_atomic(self.model, path)
            self.state["timesteps"] = self.num_timesteps
            self.state["last_checkpoint"] = str(path.relative_to(run_dir))
            write_json_atomic(run_dir / "state.json", self.state)
            return path

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.update(min(self.num_timesteps, total_steps) - self.last_bar)
                self.bar.close()

    return _Monitor()


