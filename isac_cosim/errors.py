"""User-facing errors.

Anything the user can fix (a bad file, key, value or argument) is raised as a :class:`UserError`. The CLI
prints its message as one line, without a traceback, and exits with code 2. The message names the file,
the key or the value, and what was expected.
"""

from __future__ import annotations


class UserError(Exception):
    """An error caused by user input; printed as one line by the CLI (exit code 2)."""


class ConfigError(UserError):
    """A configuration file or override is invalid (unknown key, wrong type, out-of-range value)."""


class ScenarioError(UserError):
    """A SUMO scenario (``.sumocfg``, network, demand or additional file) is unusable."""


class NumericalError(RuntimeError):
    """A computed quantity became NaN or infinite. The message names the vehicle id and the slot."""
