"""Can the general policy's network represent a safe avoider? DAgger with the MDP logic as the
expert (docs/generalisation.md, "Imitating the MDP logic").

PPO leaves the shipped ``general`` policy at 2-7 % NMAC on ``random_encounters`` whatever was
tried; the MDP logic, flown with the same dt, has 0.4 %. This experiment separates the network
from the training: it fits the actor of ``general`` (64 x 64 tanh, its observation; starting
from its weights) to an expert's actions by DAgger (Ross, Gordon and Bagnell, 2011):

1. fly the expert (iteration 0) or the current actor on the fixed-speed shipped scenarios, each
   flown with ``general``'s settings (dt 0.1 s, its observation); the expert runs beside it on
   every step and labels every state the ownship flies in;
2. fit the actor's mean action to the labels by mean squared error, on the states of the last
   ``--window`` iterations;
3. repeat; each iteration's actor is saved as ``OUT/dagger_K.zip`` (with ``general``'s
   scenario beside it, so ``acas-marl evaluate --policy OUT/dagger_K.zip`` flies it as it
   flies ``general``).

Two experts (``--expert``): ``mdp``, the MDP logic (its advisory memory its own, as if it
flew), and ``shield``, the shipped ``general`` shielded by the MDP logic: general's action
while the logic advises clear of conflict, the logic's while it alerts. The rollouts draw their
encounters from the callback range of ``--seed`` (:func:`acas_marl.seeding.callback_seeds`),
which ``acas-marl evaluate`` never uses.

    python experiments/dagger_mdp.py runs/dagger-shield --expert shield   # ~6 min on 2 cores
    acas-marl evaluate --policy runs/dagger-shield/dagger_10.zip --scenario random_encounters

The drawn speeds of ``general_train`` are not in the mix: the MDP logic's tables are solved
for fixed speeds (its ``bind`` refuses drawn ones).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: Scenario -> relative share of each iteration's encounters.
MIX = {"random_encounters": 4, "crossing": 1, "overtaking": 1, "head_on": 1, "paper": 1,
       "two_intruders": 2}


class Shadowed:
    """The actor (or, with ``expert_flies=True``, the expert) flies; the expert labels every
    state of a flying ownship. The expert is the MDP logic, or with ``shield`` that policy
    while the logic advises clear of conflict; all read the same observations and info."""

    uses_obs = True
    uses_info = True

    def __init__(self, mdp: Any, actor: Any, expert_flies: bool, shield: Any = None) -> None:
        self.mdp, self.actor, self.expert_flies, self.shield = mdp, actor, expert_flies, shield
        self.obs: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []

    def grow(self, n: int) -> None:
        self.mdp.grow(n)

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        from acas_marl.sim.avoiders.mdp_table import COC
        from acas_marl.sim.core import ACTIVE

        a_mdp, advisory = self.mdp.advise(info)
        if self.shield is not None:  # the shielded policy: its action unless the MDP alerts
            a_mdp = np.where(advisory == COC, self.shield.act(obs, info), a_mdp)
        flying = self.mdp.traffic(info)[3][:, self.mdp.index] == ACTIVE
        self.obs.append(np.asarray(obs[flying], np.float32))
        self.labels.append(np.asarray(a_mdp[flying], np.float32))
        return np.asarray(a_mdp if self.expert_flies else self.actor.act(obs, info))


def rollouts(model: Any, scenarios: Mapping[str, Any], it: int, per_unit: int, seed: int,
             expert_flies: bool, shield: Any = None
             ) -> tuple[np.ndarray, np.ndarray, dict[str, tuple[float, float]]]:
    """One iteration's labelled states, and each scenario's (NMAC, GOAL) rate of the flier."""
    from acas_marl.evaluation.controllers import SB3Controller
    from acas_marl.evaluation.engine import run_batched, scripted_controllers
    from acas_marl.seeding import callback_seeds
    from acas_marl.sim.core import COLLISION, GOAL

    actor = SB3Controller(model)
    obs, labels, rates = [], [], {}
    for k, (name, sc) in enumerate(scenarios.items()):
        ((i0, mdp),) = scripted_controllers(sc, "mdp").items()
        flier = Shadowed(mdp, actor, expert_flies, shield)
        n = per_unit * MIX[name]
        seeds = callback_seeds(seed, n, start=10**8 + (it * len(MIX) + k) * 10**6)
        res = run_batched(sc, seeds, {i0: flier}, batch=4096)
        rates[name] = (float(np.mean(res.outcome[:, i0] == COLLISION)),
                       float(np.mean(res.outcome[:, i0] == GOAL)))
        obs += flier.obs
        labels += flier.labels
    return np.concatenate(obs), np.concatenate(labels), rates


def fit(model: Any, obs: np.ndarray, labels: np.ndarray, epochs: int, seed: int) -> float:
    """Fit the actor's mean action (clipped to [-1, 1]) to ``labels`` by MSE (Adam, 3e-4,
    minibatches of 4096); the last epoch's mean loss."""
    import torch

    p = model.policy
    params = [*p.mlp_extractor.policy_net.parameters(), *p.action_net.parameters()]
    opt = torch.optim.Adam(params, lr=3e-4)
    x, y = torch.from_numpy(obs), torch.from_numpy(labels).unsqueeze(1)
    gen = torch.Generator().manual_seed(seed)
    p.set_training_mode(True)
    loss_sum = 0.0
    for _ in range(epochs):
        perm = torch.randperm(x.shape[0], generator=gen)
        loss_sum = 0.0
        for s in range(0, x.shape[0], 4096):
            idx = perm[s:s + 4096]
            mu = p.action_net(p.mlp_extractor.forward_actor(
                p.extract_features(x[idx], p.pi_features_extractor)))
            # clipped as flown; the small hinge keeps the mean from running far past +-1
            loss = ((mu.clamp(-1, 1) - y[idx]) ** 2).mean() \
                + 0.01 * (torch.relu(mu.abs() - 1.5) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum += float(loss.detach()) * idx.shape[0]
    p.set_training_mode(False)
    return loss_sum / x.shape[0]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--encounters", type=int, default=2000,
                    help="encounters per share of MIX per iteration (random_encounters: 4x)")
    ap.add_argument("--window", type=int, default=4, help="iterations of data fitted on")
    ap.add_argument("--epochs", type=int, default=8, help="epochs per fit (the first: 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--expert", choices=("mdp", "shield"), default="mdp",
                    help="shield: the shipped general's action unless the MDP logic alerts "
                         "(then the MDP's)")
    args = ap.parse_args(argv)

    import torch
    from stable_baselines3 import PPO

    from acas_marl.pretrained import path as pretrained_path
    from acas_marl.run_record import apply_policy_settings, resolve_policy
    from acas_marl.sim.scenario_io import resolve_scenario

    torch.manual_seed(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    general = resolve_policy("general")
    scenarios = {n: apply_policy_settings(resolve_scenario(n), general)[0] for n in MIX}
    src = pretrained_path("general")
    model = PPO.load(src, device="cpu")  # our own shipped file
    shield = None
    if args.expert == "shield":
        from acas_marl.evaluation.controllers import SB3Controller

        shield = SB3Controller(PPO.load(src, device="cpu"))
    data: list[tuple[np.ndarray, np.ndarray]] = []
    for it in range(args.iterations + 1):
        t0 = time.perf_counter()
        obs, labels, rates = rollouts(model, scenarios, it, args.encounters, args.seed,
                                      expert_flies=it == 0, shield=shield)
        who = f"the expert ({args.expert})" if it == 0 else f"dagger_{it}"
        print(f"iteration {it}, {who} flies: {obs.shape[0]:,} states, "
              f"{time.perf_counter() - t0:.0f} s; "
              + ", ".join(f"{k} NMAC {c:.2%} GOAL {g:.1%}" for k, (c, g) in rates.items()),
              flush=True)
        if it == args.iterations:
            break
        data = [*data, (obs, labels)][-args.window:]
        t0 = time.perf_counter()
        mse = fit(model, np.concatenate([d[0] for d in data]),
                  np.concatenate([d[1] for d in data]), 20 if it == 0 else args.epochs,
                  args.seed + it)
        model.save(args.out / f"dagger_{it + 1}.zip")
        shutil.copy(src.with_suffix(".yaml"), args.out / f"dagger_{it + 1}.yaml")
        print(f"  fit: mse {mse:.4f}, {time.perf_counter() - t0:.0f} s -> "
              f"{args.out / f'dagger_{it + 1}.zip'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
