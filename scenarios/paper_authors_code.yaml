# paper_authors_code: the paper's scenario with the traffic headings of the authors' final code:
# +-15 deg (not Table 1's +-30 deg) around the centre headings 215 deg (from the North-East
# corner) and 145 deg (from the South-East corner); everything else as paper.yaml.
# Format: docs/scenarios.md.
version: 1
name: paper_authors_code
description: The paper's scenario with the authors' final-code traffic headings (215 and 145 deg +-15 deg).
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
