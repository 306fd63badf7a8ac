"""The version of acas_marl (one place; the package and its run records read it)."""

__version__ = "0.2.0"
