"""Wall time with 1 and 2 workers, side by side in one run: a randomized 100-rooms refinement
run (candidates of a weak edge trained at once) and a seed sweep (whole runs at once), each on
the serial path, a pool of worker processes and a local Ray; plus what a job moves.

    python benchmarks/scale.py            # the measurements (about 30 minutes here)
    python benchmarks/scale.py --part sweep   # one of them (run, sweep); the others are kept
    python benchmarks/scale.py --quick    # tiny budgets (the tests)

Every configuration must give the same certified export as the serial run (checked, and
recorded as ``same_export``); the speed-ups are ratios of wall times measured back to back, with
the load average before and after each. Results: ``benchmarks/results/scale.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import platform
import shutil
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results"
#: (backend, workers) in the order they are measured
SETUPS = (("process", 1), ("process", 2), ("ray", 2))


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def one_run(
    target: str, options: dict[str, Any], out: Path, backend: str, workers: int
) -> dict[str, Any]:
    """One refinement run with its candidates on ``workers`` workers."""
    from refine.app import run_target
    from refine.config import RunConfig

    shutil.rmtree(out, ignore_errors=True)
    config = RunConfig(**options, workers=workers, backend=backend)
    load0, t0 = _load(), time.perf_counter()
    run = run_target(target, config, out, progress=False)
    return {
        "backend": backend,
        "workers": workers,
        "seconds": round(time.perf_counter() - t0, 1),
        "load_average": [*load0, *_load()],
        "attempts": len(run.attempts),
        "steps": [s.procedure for s in run.steps],
        "end_to_end": round(run.result.end_to_end_p, 4),
        "export": (out / "certified.json").read_text(),
    }


def sweep_row(target: str, options: dict[str, Any], out: str) -> dict[str, Any]:
    """One run of a sweep (a job): its numbers and export."""
    from refine.app import run_target
    from refine.config import RunConfig

    shutil.rmtree(out, ignore_errors=True)
    run = run_target(target, RunConfig(**options), Path(out), progress=False)
    export = (Path(out) / "certified.json").read_text()
    return {"seed": options["seed"], "end_to_end": run.result.end_to_end_p, "export": export}


def sweep(
    target: str, options: dict[str, Any], seeds: list[int], out: Path, backend: str, workers: int
) -> dict[str, Any]:
    from refine.parallel import Job, JobFailed, get_executor

    shutil.rmtree(out, ignore_errors=True)
    jobs = [
        Job(f"seed {s}", sweep_row, (target, {**options, "seed": s}, str(out / f"seed{s}")))
        for s in seeds
    ]
    load0, t0 = _load(), time.perf_counter()
    with get_executor(backend, workers) as ex:
        rows = ex.map(jobs)
    failed = [str(r) for r in rows if isinstance(r, JobFailed)]
    return {
        "backend": backend,
        "workers": workers,
        "seconds": round(time.perf_counter() - t0, 1),
        "load_average": [*load0, *_load()],
        "failed": failed,
        "exports": [None if isinstance(r, JobFailed) else r["export"] for r in rows],
    }


def moved(target: str, run_dir: Path, layout: int, n_eval: int) -> dict[str, int]:
    """Bytes a candidate job sends (graph, factory, reused policies) and its result returns
    (policies and ``n_eval`` rollouts per edge)."""
    from refine.app import resolve
    from refine.learn import get_learner
    from refine.run import RunDir

    tgt = resolve(target, layout)
    ckpt = RunDir(run_dir).checkpoint()
    if ckpt is None:
        raise SystemExit(f"{run_dir} has no checkpoint")
    graph, policies = ckpt.chain.current, ckpt.policies
    learner = get_learner("dirl", n_eval=n_eval, n_path_eval=n_eval)
    job = learner.job(graph, tgt.factory, reuse=policies)
    result = learner.learn(graph, tgt.factory, reuse=policies)  # re-evaluation only
    return {
        "job_bytes": len(pickle.dumps(job)),
        "result_bytes": len(pickle.dumps(result)),
        "n_eval": n_eval,
        "factory_bytes": len(pickle.dumps(tgt.factory)),
        "policies_reused": len(policies),
        "policy_bytes_each": len(pickle.dumps(next(iter(policies.values())))),
        "run_dir_bytes": sum(f.stat().st_size for f in run_dir.rglob("*") if f.is_file()),
    }


def _strip(rows: list[dict[str, Any]], key: str) -> None:
    for r in rows:
        r.pop(key, None)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny budgets (tests)")
    ap.add_argument("--layout", type=int, default=7, help="random100 generator seed")
    ap.add_argument("--out", type=Path, default=RESULTS / "scale.json")
    ap.add_argument("--runs", type=Path, default=Path("runs/scale"))
    ap.add_argument("--part", choices=("run", "sweep"), default=None, help="measure only this")
    ap.add_argument(
        "--moved-only", action="store_true", help="measure only what a job moves, from --runs"
    )
    args = ap.parse_args(argv)
    if args.moved_only:
        doc = json.loads(args.out.read_text())
        n_eval = doc["random100_run"]["options"]["n_eval"]
        doc["moved"] = moved("random100", args.runs / "run-process1", args.layout, n_eval)
        from spectrl.atomic import atomic_write_text

        atomic_write_text(args.out, json.dumps(doc, indent=1) + "\n")
        print(json.dumps(doc["moved"], indent=1))
        return 0
    has_ray = _has_ray()
    setups = [s for s in SETUPS if s[0] != "ray" or has_ray]
    if args.quick:
        run_opts = {"timesteps": 1024, "n_eval": 16, "max_refinements": 1, "layout": args.layout}
        sweep_opts = {"timesteps": 1024, "n_eval": 16, "max_refinements": 1}
        seeds = [0, 1]
    else:
        run_opts = {"timesteps": 16_384, "n_eval": 200, "max_refinements": 2, "layout": args.layout}
        sweep_opts = {"timesteps": 40_000, "n_eval": 300, "max_refinements": 5}
        seeds = [0, 1, 2, 3]
    old = json.loads(args.out.read_text()) if args.part and args.out.exists() else {}
    doc: dict[str, Any] = {
        **old,
        "machine": platform.platform(),
        "cpus": os.cpu_count(),
        "quick": args.quick,
        "ray": has_ray,
    }
    ok = True
    if args.part in (None, "run"):
        doc["random100_run"] = part_run(run_opts, args, setups)
        n = run_opts["n_eval"]
        doc["moved"] = moved("random100", args.runs / "run-process1", args.layout, n)
        ok = ok and all(r["same_export"] for r in doc["random100_run"]["rows"])
    if args.part in (None, "sweep"):
        doc["seed_sweep"] = part_sweep(sweep_opts, seeds, args, setups)
        ok = ok and all(r["same_exports"] for r in doc["seed_sweep"]["rows"])
    from spectrl.atomic import atomic_write_text

    atomic_write_text(args.out, json.dumps(doc, indent=1) + "\n")
    print(json.dumps({k: doc.get(k) for k in ("random100_run", "seed_sweep", "moved")}, indent=1))
    return 0 if ok else 1


def part_run(
    opts: dict[str, Any], args: argparse.Namespace, setups: list[tuple[str, int]]
) -> dict[str, Any]:
    rows = []
    for backend, workers in setups:
        out = args.runs / f"run-{backend}{workers}"
        rows.append(one_run("random100", opts, out, backend, workers))
        print(f"random100 run, {workers} {backend}: {rows[-1]['seconds']} s", flush=True)
    for r in rows:
        r["same_export"] = r["export"] == rows[0]["export"]
        r["speedup"] = round(rows[0]["seconds"] / r["seconds"], 2)
    _strip(rows, "export")
    return {"target": "random100", "options": opts, "rows": rows}


def part_sweep(
    opts: dict[str, Any], seeds: list[int], args: argparse.Namespace, setups: list[tuple[str, int]]
) -> dict[str, Any]:
    rows = []
    for backend, workers in setups:
        out = args.runs / f"sweep-{backend}{workers}"
        rows.append(sweep("reach9", opts, seeds, out, backend, workers))
        print(f"sweep of {len(seeds)} seeds, {workers} {backend}: {rows[-1]['seconds']} s")
    for r in rows:
        r["same_exports"] = r["exports"] == rows[0]["exports"]
        r["speedup"] = round(rows[0]["seconds"] / r["seconds"], 2)
    _strip(rows, "exports")
    return {"target": "reach9", "options": opts, "seeds": seeds, "rows": rows}


def _has_ray() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


if __name__ == "__main__":
    sys.exit(main())
