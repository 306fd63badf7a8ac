"""Environments over the core: the PettingZoo parallel env (every aircraft an agent), the
single-agent Gymnasium env of the paper, the batched SB3 ``VecEnv``, the shared-policy adapter
for several learning aircraft, the wrapper that flies scripted aircraft, and rendering."""
