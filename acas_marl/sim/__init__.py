"""The simulation: physics, the compiled core, scenarios and the scripted policies.

Nothing here knows of Gymnasium, PettingZoo or SB3. :mod:`~acas_marl.sim.physics` holds the
scalar kinematics and geometry (eqs. 1-15), :mod:`~acas_marl.sim.core` steps encounters in
batches (outcomes, reward, cost, observation), :mod:`~acas_marl.sim.observation` describes the
observation vector, :mod:`~acas_marl.sim.outcome` names the outcomes, and the ``scenario*``
modules define, read, validate and write scenarios. :mod:`~acas_marl.sim.policies` holds the
scripted controllers a scenario can name for an aircraft.
"""
