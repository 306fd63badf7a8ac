"""Loading scenarios by name or path (YAML files: see docs/scenarios.md)."""

from __future__ import annotations

from acas_marl.scenario import BUILTIN, Scenario


def load_scenario(name_or_path: str) -> Scenario:
    """A scenario by built-in name (``"paper"``)."""
    if name_or_path in BUILTIN:
        return BUILTIN[name_or_path]()  # type: ignore[no-any-return]
    raise ValueError(f"unknown scenario {name_or_path!r}; built-in: {sorted(BUILTIN)}")
