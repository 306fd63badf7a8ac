# cooperative_eight: eight learning aircraft on a ring of radius 140 m around the centre of a
# 320 m x 320 m airspace, each flying to the point opposite its start (so all eight tracks
# cross the centre, about 3.5 s in, flown straight). Each start is jittered by up to 10 m in x
# and y and its heading by up to 5 deg from its goal bearing, so arrival times at the centre
# differ by a few tenths of a second and no two encounters are alike. Each observes all seven
# others (observation.n_intruders: 7, so 5 + 3 * 7 = 26 features), ordered by threat.
# reward_mode: shared, so each receives the mean reward of the aircraft still flying.
# Format: docs/scenarios.md.
version: 1
name: cooperative_eight
description: Eight learning aircraft on a ring, each crossing the centre to the opposite point, with a shared reward.
airspace: {width: 320.0, height: 320.0}
aircraft:
  - name: ownship_0
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: {uniform: [290.0, 310.0]}
      y: {uniform: [150.0, 170.0]}
      psi: {uniform: [-5.0, 5.0]}
      psi_relative_to_goal: true
    goal: {x: 20.0, y: 160.0, radius: 28.8}
  - name: ownship_1
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: {uniform: [249.0, 269.0]}
      y: {uniform: [249.0, 269.0]}
      psi: {uniform: [-5.0, 5.0]}
      psi_relative_to_goal: true
    goal: {x: 61.0, y: 61.0, radius: 28.8}
  - name: ownship_2
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: {uniform: [150.0, 170.0]}
      y: {uniform: [290.0, 310.0]}
      psi: {uniform: [-5.0, 5.0]}
      psi_relative_to_goal: true
    goal: {x: 160.0, y: 20.0, radius: 28.8}
  - name: ownship_3
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: {uniform: [51.0, 71.0]}
      y: {uniform: [249.0, 269.0]}
      psi: {uniform: [-5.0, 5.0]}
      psi_relative_to_goal: true
    goal: {x: 259.0, y: 61.0, radius: 28.8}
  - name: ownship_4
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: {uniform: [10.0, 30.0]}
      y: {uniform: [150.0, 170.0]}
      psi: {uniform: [-5.0, 5.0]}
      psi_relative_to_goal: true
    goal: {x: 300.0, y: 160.0, radius: 28.8}
  - name: ownship_5
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: {uniform: [51.0, 71.0]}
      y: {uniform: [51.0, 71.0]}
      psi: {uniform: [-5.0, 5.0]}
      psi_relative_to_goal: true
    goal: {x: 259.0, y: 259.0, radius: 28.8}
  - name: ownship_6
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: {uniform: [150.0, 170.0]}
      y: {uniform: [10.0, 30.0]}
      psi: {uniform: [-5.0, 5.0]}
      psi_relative_to_goal: true
    goal: {x: 160.0, y: 300.0, radius: 28.8}
  - name: ownship_7
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: {uniform: [249.0, 269.0]}
      y: {uniform: [51.0, 71.0]}
      psi: {uniform: [-5.0, 5.0]}
      psi_relative_to_goal: true
    goal: {x: 61.0, y: 259.0, radius: 28.8}
observation:
  n_intruders: 7
reward_mode: shared
