"""Warm starts: ``init_policy:`` in a hyperparameter file starts PPO from a policy file.

The policy to start from is named as ``--policy`` names one: a shipped policy's name
(``general``, ``paper``, ...), an SB3 ``.zip`` or a run directory (its best model); ``{seed}``
in it stands for the run's seed, so three seeds of a fine-tuning run can each start from their
own earlier run. It is read by the safe loader
(:func:`acas_marl.policy_file.load_safe`: nothing in the file is unpickled or run), and its
whole policy (actor, critic and action noise) replaces the freshly built one's before the
first rollout; the optimizer starts fresh. Its observations and actions must have the run's
shapes and its network the run's ``net_arch``; anything else is refused in one line. A resumed
run continues from its checkpoint, so the initial policy is read only at the start.

    acas_marl/Acas2D-v0:
      init_policy: general          # or runs/my-run/best_model.zip
      learning_rate: 0.0003
"""

from __future__ import annotations

from typing import Any

from acas_marl import pretrained
from acas_marl.errors import UserError
from acas_marl.run_record import resolve_policy


def resolve_init_policy(value: Any, seed: int, where: str) -> str | None:
    """The file ``init_policy: value`` names, or None when the setting is absent. ``value`` is
    what ``--policy`` takes (:func:`acas_marl.run_record.resolve_policy`: a shipped policy's
    name, a ``.zip``, a run directory for its best model) less the scripted policies, with
    ``{seed}`` replaced by the run's seed.

    Raises:
        UserError: not a string, another placeholder, no such file, or a scripted policy.
    """
    if value is None:
        return None
    if not isinstance(value, str) or not value.strip():
        raise UserError(f"{where}: init_policy must be a shipped policy's name "
                        f"({', '.join(pretrained.available())}), a policy .zip or a run "
                        f"directory, got {value!r}")
    try:
        name = value.format(seed=seed)
    except (KeyError, IndexError, ValueError):
        raise UserError(f"{where}: init_policy {value!r}: the only placeholder a path may "
                        "hold is {seed}") from None
    try:
        policy = resolve_policy(name)
    except UserError:
        raise UserError(f"{where}: init_policy {name!r}: no such policy file or run "
                        "directory") from None
    if policy.path is None:
        raise UserError(f"{where}: init_policy {name!r} is a scripted policy; give a policy "
                        "file to start from")
    return str(policy.path)


def load_init_policy(path: str, scenario: Any) -> Any:
    """The policy file ``path`` read by the safe loader, its spaces checked against what
    ``scenario`` gives a learner (before the run directory is made).

    Raises:
        UserError: not a policy the safe loader reads, or spaces that do not fit.
    """
    from acas_marl.policy_file import load_safe
    from acas_marl.sim.observation import observation_size

    src = load_safe(path)
    for name, ours in (("observation", (observation_size(scenario),)), ("action", (1,))):
        theirs = tuple(getattr(src, f"{name}_space").shape)
        if theirs != ours:
            raise UserError(f"init_policy {path}: {name}s of shape {theirs}, the run's are "
                            f"{ours} (another scenario or observation setting)")
    return src


def warm_start(model: Any, src: Any, path: str) -> None:
    """Replace ``model``'s policy weights with those of ``src`` (:func:`load_init_policy`).

    Raises:
        UserError: its network does not fit the run's.
    """
    try:
        model.policy.load_state_dict(src.policy.state_dict())
    except RuntimeError as exc:
        raise UserError(f"init_policy {path}: its network does not fit the run's "
                        f"(policy_kwargs net_arch?): {str(exc).splitlines()[0]}") from None
