"""Scripted collision avoiders: geometric and table-based baselines for the learned policy.

Each is a :class:`acas_marl.sim.policies.Policy` (a :class:`~acas_marl.sim.policies.FlyToGoal`:
it flies to its goal when nothing threatens) that acts on a whole batch at once through one
numba kernel, and sees every other aircraft through the traffic fields of
:meth:`acas_marl.sim.core.Core.policy_input` (:data:`acas_marl.sim.core.TRAFFIC_FIELDS`):

- :mod:`~acas_marl.sim.avoiders.mvp`: Modified Voltage Potential, BlueSky's horizontal
  state-based conflict detection and resolution, heading only (``control: mvp``);
- :mod:`~acas_marl.sim.avoiders.vo`: velocity obstacle, the free heading nearest the goal
  bearing (``control: vo``);
- :mod:`~acas_marl.sim.avoiders.mdp`: an ACAS Xu / HorizontalCAS-style logic, advisories from
  a cost table solved by value iteration (:mod:`~acas_marl.sim.avoiders.mdp_table`)
  (``control: mdp``).

docs/baselines.md describes them, their defaults, and how they compare with the learned policy.
"""
