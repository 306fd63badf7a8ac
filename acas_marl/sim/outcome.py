"""How an aircraft's episode ends, and the codes the core's status array uses.

    >>> from acas_marl.sim.outcome import Outcome
    >>> Outcome(2).label
    'collision'
    >>> Outcome.from_label("goal") is Outcome.GOAL
    True

The core checks, at the end of every step, collision (closer than the sum of two collision
radii at any time in the step: a near mid-air collision, NMAC), then goal, then timeout, so a
step in which both a collision and a goal happen is a collision.
"""

from __future__ import annotations

from enum import IntEnum


class Outcome(IntEnum):
    """Status of one aircraft in one encounter (the values of ``Core.status``)."""

    IDLE = -1  #: never reset
    ACTIVE = 0  #: still flying
    GOAL = 1  #: reached its goal circle
    COLLISION = 2  #: an NMAC with another aircraft
    TIMEOUT = 3  #: the episode's time ran out (or no aircraft with a goal flies any more)

    @property
    def label(self) -> str:
        """Lower-case name used in infos, reports and files (``"goal"``, ...)."""
        return self.name.lower()

    @property
    def final(self) -> bool:
        """Whether this status ends the aircraft's episode."""
        return self in FINAL

    @classmethod
    def from_label(cls, label: str) -> Outcome:
        try:
            return cls[label.upper()]
        except KeyError:
            raise ValueError(f"unknown outcome {label!r}; expected one of "
                             f"{[o.label for o in FINAL]}") from None


#: The outcomes that end an episode, in the order the reports list them.
FINAL: tuple[Outcome, ...] = (Outcome.GOAL, Outcome.COLLISION, Outcome.TIMEOUT)


def outcome_label(code: int) -> str | None:
    """The label of a final status code, None while the aircraft flies (or was never reset)."""
    o = Outcome(int(code))
    return o.label if o.final else None
