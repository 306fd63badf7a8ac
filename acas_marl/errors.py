"""Errors a user can fix: the CLI prints their message and exits with status 2."""

from __future__ import annotations


class UserError(Exception):
    """Bad input from a user (file, option, path): the message says what to fix."""


class ScenarioError(UserError, ValueError):
    """A scenario file or object is invalid. The message names the file, the key path, what
    was found and what was expected."""
