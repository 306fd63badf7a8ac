"""Hand-built encounters of the avoider tests: the paper's ownship flying East on a collision
course with one straight intruder (head-on, a 90-degree crossing, a slow aircraft ahead)."""

from __future__ import annotations

import dataclasses

from acas_marl.sim.scenario import AircraftSpec, Goal, Scenario, StartState, paper


def encounter(name: str, intruder: AircraftSpec, cooperative: bool = False) -> Scenario:
    """A hand-built encounter: the paper's ownship flying East on a collision course."""
    own = AircraftSpec(
        name="ownship",
        control="learn",
        start=StartState(x=9.6, y=100.0, psi=0.0),
        goal=Goal(x=291.2, y=100.0, radius=28.8),
    )
    if cooperative:
        intruder = dataclasses.replace(intruder, control="learn")
    return dataclasses.replace(paper(), name=name, aircraft=(own, intruder))


HEAD_ON = AircraftSpec(
    name="traffic_0",
    control="straight",
    start=StartState(x=310.4, y=100.0, psi=180.0),
    goal=Goal(x=9.6, y=100.0, radius=28.8),
)
# crosses the ownship's track from the right, at right angles, where the ownship is then
CROSSING = AircraftSpec(
    name="traffic_0",
    control="straight",
    start=StartState(x=9.6 + 40.0 * 2.25, y=10.0, psi=90.0),
    goal=Goal(x=99.6, y=190.0, radius=28.8),
)
OVERTAKING = AircraftSpec(
    name="traffic_0", control="straight", speed=20.0, start=StartState(x=70.0, y=100.0, psi=0.0)
)
ENCOUNTERS = {"head_on": HEAD_ON, "crossing": CROSSING, "overtaking": OVERTAKING}
