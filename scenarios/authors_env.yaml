# authors_env: the authors' own environment (Christos-14/gym-ACAS2D, its final version, the one
# their shipped model was trained in), reproduced step by step: the traffic headings of their
# code (+-15 deg around 215 deg from the North-East corner and 145 deg from the South-East one,
# not Table 1's +-30 deg) and every departure of their code from the paper's equations
# (authors_code, acas_marl/sim/authors_code.py: 98 deg/s turns, Euler steps, end-of-step tests,
# timeout first, their step counter, eq. 13 with arctan, closing speed one step ahead).
# tests/test_authors_code.py checks it against their env; train it with --timeout terminal
# (their env had no time limit wrapper). paper_authors_code.yaml has the headings only.
# Format: docs/scenarios.md.
version: 1
name: authors_env
description: The authors' environment (gym-ACAS2D) exactly; docs/replication.md.
airspace: {width: 320.0, height: 200.0}
dt: 0.01
t_episode: 10.0
aircraft:
  - name: ownship
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    r_collision: 9.6
    start:
      x: 9.6
      y: 100.0
      psi: {uniform: [-3.0, 3.0]}
      psi_relative_to_goal: true
    goal: {x: 291.2, y: 100.0, radius: 28.8}
  - name: traffic_0
    control: straight
    speed: 40.0
    a_lat_max_g: 4
    r_collision: 9.6
    start:
      choice:
        - {x: 310.4, y: 190.4, psi: {uniform: [200.0, 230.0]}}   # North-East corner, 215 +- 15
        - {x: 310.4, y: 9.6, psi: {uniform: [130.0, 160.0]}}     # South-East corner, 145 +- 15
authors_code:
  turn_rate: true
  euler: true
  end_of_step_tests: true
  timeout_first: true
  step_counter: true
  d_cpa_arctan: true
  v_closing_lookahead: true
