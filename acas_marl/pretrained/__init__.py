"""Policies shipped with acas_marl, each produced by ``acas-marl train`` (see README.md here).

    >>> from acas_marl import pretrained
    >>> pretrained.path("paper")            # doctest: +SKIP
    PosixPath('.../acas_marl/pretrained/paper.zip')

Beside each ``NAME.zip`` (an SB3 PPO model) lies ``NAME.json``: the exact training command,
seed, scenario settings, package versions, wall time and the evaluation it was shipped with.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from acas_marl.errors import UserError

_HERE = Path(__file__).resolve().parent


def available() -> list[str]:
    """Names of the shipped policies."""
    return sorted(p.stem for p in _HERE.glob("*.zip"))


def path(name: str = "paper") -> Path:
    """The SB3 ``.zip`` of the shipped policy ``name``; UserError if there is none."""
    p = _HERE / f"{name}.zip"
    if not p.is_file():
        raise UserError(f"no pretrained policy {name!r}; shipped: {available() or 'none'}")
    return p


def metadata(name: str = "paper") -> dict[str, Any]:
    """The record of how the shipped policy ``name`` was trained (its ``.json``)."""
    p = _HERE / f"{name}.json"
    if not p.is_file():
        raise UserError(f"no record of pretrained policy {name!r} ({p.name} is missing)")
    data: dict[str, Any] = json.loads(p.read_text())
    return data
