"""``python -m verify.upgrade OLD.json NEW.json``: a version 1 certified export as version 2.

Version 1 keyed certificates by strings such as ``"edge x->y in a=>b"``, which are ambiguous when a
vertex name contains ``->``. Version 2 names each obligation by its items (``{"edge": [x, y],
"onto": [a, b]}``). The conversion re-derives the obligations with the checker and looks up the
old key of each; it proves nothing, so check the result (an obligation whose certificate is not
found is left out, and the checker then refutes the step).
"""

from __future__ import annotations

import json
import sys
from typing import Any

from verify import checker


def upgrade(doc: dict[str, Any]) -> dict[str, Any]:
    if doc.get("format") != checker.FORMAT or doc.get("version") != 1:
        raise ValueError("not a version 1 certified export")
    graphs = [
        {
            "V": dict.fromkeys(g["vertices"]),
            "E": {(e[0], e[1]): None for e in g["edges"]},
            "source": g["source"],
            "finals": set(g["finals"]),
        }
        for g in doc["graphs"]
    ]
    steps = []
    for i, step in enumerate(doc["steps"]):
        h, old = step["witness"], step["certificates"]
        pre: dict[Any, list[str]] = {}
        for v, t in h.items():
            pre.setdefault(t, []).append(v)
        new = []
        for kind, r, t in checker.derive(graphs[i], graphs[i + 1], h)[1]:
            if kind == "vertex":
                keys = [f"vertex {r}"]
                entry: dict[str, Any] = {"vertex": r, "onto": t}
            else:
                keys = [f"edge {r[0]}->{r[1]} in {a}=>{b}" for a in pre[t[0]] for b in pre[t[1]]]
                entry = {"edge": list(r), "onto": list(t)}
            proof = next((old[k] for k in keys if k in old), None)
            if proof is not None:
                new.append({**entry, "proof": proof})
        steps.append({**step, "certificates": new})
    return {**doc, "version": checker.VERSION, "steps": steps}


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m verify.upgrade OLD.json NEW.json", file=sys.stderr)
        return 2
    with open(args[0], encoding="utf-8") as f:
        doc = upgrade(json.load(f))
    with open(args[1], "w", encoding="utf-8") as f:
        json.dump(doc, f, separators=(",", ":"))
    print(f"{args[1]}: version {checker.VERSION}; check it with python -m refine --verify")
    return 0


if __name__ == "__main__":
    sys.exit(main())
