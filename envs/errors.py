"""Errors raised by the environments package, rooted in the toolkit's one exception class."""

from __future__ import annotations

from spectrl.errors import AutoSpecError


class EnvError(AutoSpecError, ValueError):
    """Bad input to an environment: NaN or out-of-map states/actions, malformed layouts, etc."""


class LayoutError(EnvError):
    """A rooms layout (grid, doors, regions) is malformed."""


class UnknownEnvError(LayoutError):
    """A name that is no shipped scenario or env id (the message lists the closest)."""
