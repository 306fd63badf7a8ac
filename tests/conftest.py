"""Shared fixtures and helpers for the test suite."""

from __future__ import annotations

import importlib.util
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def _mdp_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One temporary folder of MDP tables for the whole test session."""
    return tmp_path_factory.mktemp("acas_cache")


@pytest.fixture(scope="module")
def mdp_table_cache(_mdp_cache_dir: Path) -> Iterator[Path]:
    """A temporary cache of MDP tables (``ACAS_MARL_CACHE``) for one test module, so that the
    tables its avoiders solve go there and not to the user's cache; the modules that use it
    share it, so each table is solved once per session (a solve takes seconds)."""
    from acas_marl.sim.avoiders.mdp_table import CACHE_ENV

    mp = pytest.MonkeyPatch()
    mp.setenv(CACHE_ENV, str(_mdp_cache_dir))
    yield _mdp_cache_dir
    mp.undo()


def load_experiment(name: str) -> ModuleType:
    """A script of ``experiments/`` (outside the package) imported as a module."""
    path = Path(__file__).resolve().parents[1] / "experiments" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"experiments.{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
