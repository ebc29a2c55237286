"""One exception hierarchy for the whole toolkit.

Every error a user can trigger derives from :class:`AutoSpecError`, so callers catch one class;
the subclasses say which layer rejected the input.
"""

from __future__ import annotations


class AutoSpecError(Exception):
    """Root of every error raised by spectrl, verify, envs and refine."""


class RegionError(AutoSpecError, ValueError):
    """A region is malformed or an operation on it is impossible."""


class InvalidCoefficientError(RegionError):
    """A coefficient is NaN, infinite, or too large to be a short rational."""


class RegionTooLargeError(RegionError):
    """A region operation would make more pieces than its cap (nested complements explode)."""


class DimensionMismatchError(RegionError):
    """Two operands live in spaces of different dimension."""


class EmptyInputError(RegionError):
    """An operation that needs data (points, pieces) received none."""


class UnboundedRegionError(RegionError):
    """A bounded region was needed (bounding box, sampling) but the region is unbounded."""


class DegenerateHullError(RegionError):
    """A convex hull could not be formed from the given points."""


class EmptyRegionError(RegionError):
    """A non-empty region was needed (sampling, centre) but the region is empty."""


class SpecError(AutoSpecError, ValueError):
    """A specification (formula, spec file) is malformed."""


class GraphError(AutoSpecError, ValueError):
    """An abstract graph is malformed."""


class VerificationError(AutoSpecError):
    """A proof obligation could not be discharged or a certificate is invalid."""


class FormatError(AutoSpecError, ValueError):
    """A JSON document (region, certificate, export) does not have the expected shape."""


class LearnError(AutoSpecError, ValueError):
    """A learner was misconfigured or cannot proceed (bad budget, unknown edge, bad policy file)."""
