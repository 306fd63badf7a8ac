# The study of docs/cooperative.md: scenarios/cooperative_pair.yaml with both aircraft learning
# and independent rewards (each aircraft its own reward). Same encounters as cooperative_pair.
version: 1
name: cooperative_pair_independent
description: cooperative_pair with independent rewards (each aircraft its own).
aircraft:
  - name: ownship_0
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: 9.6
      y: 9.6
      psi: {uniform: [-3.0, 3.0]}
      psi_relative_to_goal: true
    goal: {x: 310.4, y: 190.4, radius: 28.8}
  - name: ownship_1
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: 9.6
      y: 190.4
      psi: {uniform: [-3.0, 3.0]}
      psi_relative_to_goal: true
    goal: {x: 310.4, y: 9.6, radius: 28.8}
reward_mode: independent
