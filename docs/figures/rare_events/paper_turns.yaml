# paper_turns: the paper scenario with a manoeuvring intruder. The intruder's turn rate is drawn
# from U(-10, 10) deg/s for each 2 s of the episode (5 rates), from the encounter's seeded
# generator after its start, so each seed gives its own manoeuvre and the starts are the paper's
# (docs/scenarios.md, "Manoeuvres"; docs/rare_events.md uses it for acas-marl stress).
version: 1
name: paper_turns
description: The paper scenario; the intruder turns at rates within 10 deg/s, a new one every 2 s.
aircraft:
  - name: ownship
    control: learn
    start: {x: 9.6, y: 100.0, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 291.2, y: 100.0, radius: 28.8}
  - name: traffic_0
    control: turns
    turns: {max_rate: 10.0, interval: 2.0}
    start:
      choice:
        - {x: 310.4, y: 190.4, psi: {uniform: [185.0, 245.0]}}   # North-East corner
        - {x: 310.4, y: 9.6, psi: {uniform: [115.0, 175.0]}}     # South-East corner
