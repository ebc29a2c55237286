"""Proof obligations, their z3 back end, certificates, and the exact stand-alone checker.

The names below are imported on first use, so that ``python -m verify.checker`` and
``python -m refine --verify`` run where only the standard library is installed (z3, numpy and
scipy are needed to *make* certificates, never to check them).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from verify.certificates import CertifyResult, certify_subset, subset_certificate
    from verify.z3backend import SubsetResult, decide_empty, decide_subset

_WHERE = {
    "CertifyResult": "verify.certificates",
    "certify_subset": "verify.certificates",
    "subset_certificate": "verify.certificates",
    "SubsetResult": "verify.z3backend",
    "decide_empty": "verify.z3backend",
    "decide_subset": "verify.z3backend",
}

__all__ = [
    "CertifyResult",
    "SubsetResult",
    "certify_subset",
    "decide_empty",
    "decide_subset",
    "subset_certificate",
]


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'verify' has no attribute {name!r}")
