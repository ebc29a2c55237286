"""Time z3 and the exact checker on subset obligations of realistic size.

Writes ``benchmarks/results/verify_speed.json``. Run: ``python benchmarks/verify_speed.py``.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spectrl.regions import Polytope, Region, hull
from verify import checker, decide_subset, subset_certificate

OUT = Path(__file__).parent / "results" / "verify_speed.json"


def timed(fn: Any, repeats: int = 5) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def case(name: str, P: Region | Polytope, Q: Region | Polytope, note: str) -> dict[str, Any]:
    t_z3, res = timed(lambda: decide_subset(P, Q))
    t_cert, doc = timed(lambda: subset_certificate(P, Q), repeats=3)
    row = {
        "obligation": name,
        "note": note,
        "rows_P": Region.lift(P).n_rows,
        "pieces_P": len(Region.lift(P).pieces),
        "rows_Q": Region.lift(Q).n_rows,
        "verdict": res.verdict,
        "z3_ms": round(1000 * t_z3, 2),
        "certify_ms": round(1000 * t_cert, 2),
    }
    if doc is not None:
        text = json.dumps(doc)
        t_chk, _ = timed(lambda: checker.check_export(json.loads(text)))
        row["checker_ms"] = round(1000 * t_chk, 2)
        row["certificate_kind"] = (
            "row-map"
            if all("map" in e for p in doc["proof"] if "cover" in p for e in p["rows"])
            else "farkas"
        )
    print(f"{name:48s} {row}")
    return row


def main() -> None:
    rng = np.random.default_rng(0)
    rows = []
    for d, method in ((2, "auto"), (4, "auto"), (6, "auto"), (6, "qhull")):
        X = rng.normal(5.0, 2.0, size=(1000, d))
        t_h, H = timed(lambda X=X, m=method: hull(X, method=m), repeats=1)  # type: ignore[misc]
        box = Polytope.box([3.0] * d, [7.0] * d)
        P = box.intersect(H.polytope)
        note = f"hull of 1000 points: {H.method}, {H.polytope.n_rows} rows, built in {t_h:.2f} s"
        rows.append(case(f"{d}-D box ∩ hull ⊆ box ({method})", P, box, note))
        rows.append(case(f"{d}-D box ∩ hull ⊆ hull ({method})", P, H.polytope, note))
        big = Polytope.box([0.0] * d, [10.0] * d)
        rows.append(case(f"{d}-D box ⊆ box ∩ hull ({method}, false)", big, P, note))
    for d in (2, 4):
        X = rng.normal(5.0, 1.0, size=(1000, d))
        H = hull(X, method="template" if d > 2 else "auto").polytope
        safe = Polytope.box([0.0] * d, [10.0] * d)
        D = Region.lift(safe).difference(H)
        # pad to 50 pieces with a few more obstacles if the hull has fewer facets
        k = 0
        while len(D.pieces) < 50 and k < 20:
            c = np.round(rng.uniform(1, 9, size=d), 3)
            D = D.difference(Polytope.box(list(c - 0.3), list(c + 0.3)))
            k += 1
        rows.append(
            case(
                f"{d}-D difference ({len(D.pieces)} pieces) ⊆ safe",
                D,
                safe,
                "safe box minus a hull and small boxes",
            )
        )
    OUT.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "machine": platform.platform(),
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
    }
    tmp = OUT.with_suffix(".tmp")
    tmp.write_text(json.dumps({"meta": meta, "results": rows}, indent=2, ensure_ascii=False))
    os.replace(tmp, OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
