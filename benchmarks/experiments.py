"""Every experiment of the AutoSpec paper, one command each, through the library's run API.

    python benchmarks/experiments.py nine       # reach9, avoid9, add9, past9, or9
    python benchmarks/experiments.py hundred    # hand-made 100 rooms: DiRL and LSTS, +/- AutoSpec
    python benchmarks/experiments.py random100  # randomized 100 rooms, layouts = generator seeds
    python benchmarks/experiments.py panda      # the Panda arm behind an invisible wall
    python benchmarks/experiments.py dirl       # DiRL's own 9/16-rooms specs, 150 and 21 steps
    python benchmarks/experiments.py table      # the README tables: where each scenario stands
    python benchmarks/experiments.py table --all  # ... and every row, oldest first

Options: ``--seeds 0-4``, ``--layouts 0-4`` (random100), ``--budgets 80000,100000,120000``
(timesteps per edge; a run is trained from scratch at each budget, as the paper's curves),
``--n-eval`` (paper: 1000), ``--max-refinements``, ``--quick`` (tiny budgets, for the tests).
A run starts from its scenario's recommended options (``refine.config.RECOMMENDED``; random100
and hundred: ``--branches 4 --unstick 5 --unstick-steps 5 --max-refinements 20``), the flags
given on top (``--quick``: RunConfig's defaults).
Each run is one ``refine.app.run_target`` call: DiRL (or LSTS) learns the coarse spec, then
the verified refinement loop runs (``--baseline``: no refinement, the learner alone). Per run
the JSON row has the initial and final product of edge estimates along the best path and the
measured end-to-end success, each with its 95% interval, the accepted procedures, PPO
timesteps, wall-clock seconds and the load average. A run whose graph has no path with
positive estimates reports "not measured" instead of 0.000 [0.000, 1.000].

``--workers N`` runs N of the runs at once (``--backend process`` on this machine, or ``ray``
with ``--address`` to join a cluster); rows are saved as runs finish, in any order.

``--collect`` adds the runs that were stopped before they finished, from their last
checkpoint (rows with ``"finished": false``).

Results: ``benchmarks/results/experiments_<name>.json`` (rows are added as runs finish, so a
long sweep can be interrupted and continued with the same command) and a PNG per experiment.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout
RESULTS = ROOT / "benchmarks" / "results"

NINE = ("reach9", "avoid9", "add9", "past9", "or9")
INTENDED = {
    "reach9": "seq_refine",
    "avoid9": "seq_refine",
    "add9": "add_refine",
    "past9": "past_refine",
    "or9": "or_refine",
}
DIRL = [f"dirl9:spec{k}" for k in (3, 4, 5)] + ["dirl16:spec3"]
EXPERIMENTS = ("nine", "hundred", "random100", "panda", "dirl")


def _range(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


#: the levels of end-to-end success whose first time a row records (the paper's ≈0.6 first)
LEVELS = (0.6, 0.8, 0.9)


def reached(history: list[dict[str, Any]]) -> dict[str, float | None]:
    """The run's seconds at the first history point whose end-to-end success is at least each
    of :data:`LEVELS` (None: never); nothing for a history from before its points had their
    seconds."""
    if not history or any("seconds" not in h for h in history):
        return {}
    out: dict[str, float | None] = {}
    for level in LEVELS:
        hit = (h["seconds"] for h in history if (h.get("end_to_end") or 0.0) >= level)
        out[f"{level:g}"] = next(hit, None)
    return out


def _estimate(result: Any) -> dict[str, Any]:
    if result.best_path is None:
        return {"measured": False, "note": "not measured: no path with positive estimates"}
    e2e = result.end_to_end
    return {
        "measured": True,
        "best_path": list(result.best_path),
        "product": round(result.product, 4),
        "product_ci": [round(v, 4) for v in result.product_ci],
        "end_to_end": None if e2e is None else round(e2e.p_hat, 4),
        "end_to_end_ci": [round(v, 4) for v in result.end_to_end_ci],
        "end_to_end_n": 0 if e2e is None else e2e.n,
    }


def run_one(target: str, out: Path, config: Any, tag: dict[str, Any]) -> dict[str, Any]:
    """One AutoSpec run of ``target`` into ``out``; its row."""
    import shutil

    from refine.app import run_target

    if out.exists():  # an earlier try of this job (its worker lost); _run_dir names new ones
        shutil.rmtree(out)
    load0 = os.getloadavg()
    commit = _commit()
    t0 = time.perf_counter()
    run = run_target(target, config, out, progress=False)
    seconds = time.perf_counter() - t0
    steps = sum(a.timesteps for a in run.attempts) + run.initial.total_timesteps
    return {
        **tag,
        "target": target,
        "config": config.to_json(),
        "initial": _estimate(run.initial),
        "final": _estimate(run.result),
        "accepted": [s.procedure for s in run.steps],
        "rejected_by_verification": sum(not a.verified for a in run.attempts),
        "stop_reason": run.stop_reason,
        "timesteps": steps,
        "seconds": round(seconds, 1),
        "seconds_to": reached(json.loads((out / "summary.json").read_text())["history"]),
        "load_average": [round(v, 2) for v in (*load0, *os.getloadavg())],
        "run_dir": str(out),
        "commit": commit,
    }


@functools.cache
def _commit() -> str:
    """The commit of the code this process runs (rows of different code are told apart), with
    ``+`` when tracked files had changes; '' outside git. Read once per process, at its first
    run: the modules are imported then, and the checkout may move on during a sweep."""
    import subprocess

    def git(*args: str) -> str:
        out = subprocess.run(["git", *args], cwd=ROOT, capture_output=True)
        return out.stdout.decode().strip() if out.returncode == 0 else ""

    head = git("rev-parse", "--short", "HEAD")
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return head + ("+" if head and dirty else "")


def plan(args: argparse.Namespace) -> list[tuple[str, dict[str, Any], dict[str, Any]]]:
    """(target, RunConfig overrides, row tag) for every run of the experiment."""
    seeds = _range(args.seeds)
    budgets = [int(b) for b in args.budgets.split(",")]
    runs: list[tuple[str, dict[str, Any], dict[str, Any]]] = []
    base: dict[str, Any] = {"n_eval": args.n_eval}
    if args.max_refinements is not None:
        base["max_refinements"] = args.max_refinements
    # a stop is confirmed with as many rollouts as an estimate has
    base["confirm"] = args.n_eval if args.confirm is None else args.confirm
    opts = ("restarts", "stop_at", "unstick", "unstick_steps", "branches", "hop_horizon")
    for key in (*opts, "hop_stop", "hop_keep", "route_first", "deterministic"):
        if getattr(args, key) is not None:
            base[key] = getattr(args, key)
    # where a run's jobs run (its results do not depend on it): --run-workers, not the
    # recommended worker per core, which runs side by side (--workers) would oversubscribe
    base.update(workers=args.run_workers, backend=args.backend, address=args.address)
    if args.baseline:
        base["max_refinements"] = 0
    if args.quick:
        base["timesteps"] = budgets[0]
    if args.experiment == "nine":
        for name in NINE:
            for s in seeds:
                runs.append((name, {**base, "seed": s}, {"intended": INTENDED[name]}))
    elif args.experiment in ("hundred", "panda"):
        target = "hundred" if args.experiment == "hundred" else "panda_wall"
        # the paper's Panda run: ReachRefine on the first edge, PastRefine on the second
        tag = {"intended": "past_refine"} if target == "panda_wall" else {}
        for b in budgets:
            for s in seeds:
                runs.append(
                    (target, {**base, "seed": s, "timesteps": b, "learner": args.learner}, tag)
                )
    elif args.experiment == "random100":
        for layout in _range(args.layouts):
            for b in budgets:
                for s in seeds:
                    over = {**base, "seed": s, "layout": layout, "timesteps": b}
                    runs.append(("random100", over, {"layout": layout}))
    elif args.experiment == "dirl":
        for spec in DIRL:
            for horizon in _range(args.horizons):
                for s in seeds:
                    runs.append(
                        (
                            _dirl_file(spec),
                            {**base, "seed": s, "edge_horizon": horizon},
                            {"spec": spec, "edge_horizon": horizon or "environment's"},
                        )
                    )
    return runs


def _key(target: str, config: dict[str, Any]) -> str:
    """A run's identity: its target and the options its results depend on."""
    from refine.config import RunConfig

    # a row written before an option existed ran as RunConfig.from_json says (LEGACY)
    options = RunConfig.from_json(config).result_options()
    return json.dumps([target, options], sort_keys=True)


def _run_dir(parent: Path, target: str, config: Any, taken: set[Path]) -> Path:
    """``<spec>[-layout<L>]-<budget>k[-h<steps>]-seed<S>`` under ``parent``: named by what the
    run is, and never one that exists (an earlier run's directory, e.g. a stopped one that was
    collected, is kept; ``.2``, ``.3``, ... are added)."""
    parts = [Path(target).stem]
    if config.layout >= 0:
        parts.append(f"layout{config.layout}")
    parts.append(f"{config.timesteps // 1000}k")
    if config.edge_horizon > 0:
        parts.append(f"h{config.edge_horizon}")
    if config.deterministic:
        parts.append("det")
    parts.append(f"seed{config.seed}")
    base = parent / "-".join(parts)
    path, k = base, 1
    while path.exists() or path in taken:
        k += 1
        path = base.with_name(f"{base.name}.{k}")
    return path


def _dirl_file(spec: str) -> str:
    from envs.scenarios import get_scenario

    name, key = spec.split(":")
    return str(get_scenario(name).spec_paths[key])


def parser() -> argparse.ArgumentParser:
    """The command line of the experiments (``main`` parses it)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "experiment", choices=("nine", "hundred", "random100", "panda", "dirl", "table")
    )
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--layouts", default="0-4")
    ap.add_argument(
        "--horizons",
        default="0,21",
        help="dirl: steps per edge (0: the environment's horizon; 21: the original's)",
    )
    ap.add_argument("--budgets", default="80000,100000,120000")
    ap.add_argument("--learner", default="dirl", choices=("dirl", "lsts"))
    ap.add_argument("--n-eval", type=int, default=1000)
    ap.add_argument(
        "--max-refinements",
        type=int,
        default=None,
        help="most steps per run (default: the scenario's recommended, else 10)",
    )
    ap.add_argument("--baseline", action="store_true", help="the learner alone, no refinement")
    ap.add_argument(
        "--restarts", type=int, default=None, help="retrain a weak edge from new seeds (RunConfig)"
    )
    ap.add_argument(
        "--unstick", type=int, default=None, help="random actions once a state is stuck (RunConfig)"
    )
    ap.add_argument("--unstick-steps", type=int, default=None, help="(RunConfig)")
    ap.add_argument(
        "--branches", type=int, default=None, help="RouteRefine's chains per edge (RunConfig)"
    )
    ap.add_argument("--stop-at", type=float, default=None, help="an edge's early stop (RunConfig)")
    ap.add_argument(
        "--hop-horizon", type=float, default=None, help="RouteRefine hops' horizon (RunConfig)"
    )
    ap.add_argument("--hop-stop", type=float, default=None, help="a hop's early stop (RunConfig)")
    ap.add_argument(
        "--hop-keep", type=float, default=None, help="a confirmed hop kept (RunConfig, 0: off)"
    )
    ap.add_argument(
        "--route-first", type=float, default=None, help="a route first below this (RunConfig)"
    )
    ap.add_argument(
        "--deterministic",
        action="store_true",
        default=None,
        help="evaluate with the policies' mean actions, as DiRL's own (ARS) policies act",
    )
    ap.add_argument(
        "--confirm", type=int, default=None, help="rollouts confirming a stop (default: --n-eval)"
    )
    ap.add_argument("--quick", action="store_true", help="tiny budgets (tests)")
    ap.add_argument("--all", action="store_true", help="table: every row, oldest first")
    ap.add_argument("--only", nargs="*", default=None, help="only these targets (nine, dirl)")
    ap.add_argument(
        "--collect",
        action="store_true",
        help="add the runs that did not finish (killed at a time limit) from their checkpoints",
    )
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--runs", type=Path, default=Path("runs/experiments"))
    ap.add_argument(
        "--workers", type=int, default=1, help="runs at once, one process each (0: one per core)"
    )
    ap.add_argument(
        "--run-workers", type=int, default=1, help="workers inside each run (RunConfig.workers)"
    )
    ap.add_argument("--backend", default="process", choices=("process", "ray"))
    ap.add_argument("--address", default="", help="a Ray cluster to join (with --backend ray)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.experiment == "table":
        import standing

        print(standing.history() if args.all else standing.standing())
        return 0
    if args.quick:
        args.budgets, args.n_eval, args.max_refinements = "4096", 16, 1
    from refine.config import RunConfig, recommended
    from refine.parallel import Job, JobFailed, get_executor
    from spectrl.atomic import atomic_write_text

    name = (
        args.experiment
        + ("_baseline" if args.baseline else "")
        + (f"_{args.learner}" if args.learner != "dirl" else "")
    )
    out = args.out or RESULTS / f"experiments_{name}.json"
    doc = json.loads(out.read_text()) if out.exists() and not args.quick else {"rows": []}
    # a run stopped before it finished (collected) is run again, and its row replaced
    done = {_key(r["target"], r["config"]) for r in doc["rows"] if r.get("finished", True)}
    if args.collect:
        known = {r["run_dir"] for r in doc["rows"]}
        for d in sorted((args.runs / name).glob("*/summary.json")):
            if str(d.parent) not in known:
                doc["rows"].append(collect(d.parent))
        doc.update(experiment=name, machine=platform.platform(), cpus=os.cpu_count())
        atomic_write_text(out, json.dumps(doc, indent=1) + "\n")
        return 0
    todo = []
    for target, over, tag in plan(args):
        if args.only and not any(o in target for o in args.only):
            continue
        # the scenario's recommended options (refine.config.RECOMMENDED), the flags on top;
        # --quick keeps RunConfig's defaults (random100's 4 chains per route: 4x the hops)
        rec = {} if args.quick else recommended(target)
        config = RunConfig(**({"max_refinements": 10} | rec | over))
        if _key(target, config.to_json()) in done:
            continue
        run_dir = _run_dir(args.runs / name, target, config, {j.args[1] for j in todo})
        label = f"{Path(target).stem} {tag} seed {config.seed}"
        todo.append(Job(label, run_one, (target, run_dir, config, tag)))

    def save(i: int, row: Any) -> None:
        if isinstance(row, JobFailed):
            print(f"{todo[i].name}: {row}", flush=True)
            return
        key = _key(row["target"], row["config"])
        old = [r for r in doc["rows"] if _key(r["target"], r["config"]) == key]
        doc.setdefault("superseded", []).extend(old)  # kept: earlier code's numbers
        doc["rows"] = [r for r in doc["rows"] if r not in old]
        doc["rows"].append(row)
        doc.update(experiment=name, machine=platform.platform(), cpus=os.cpu_count())
        atomic_write_text(out, json.dumps(doc, indent=1) + "\n")
        fin = row["final"]
        print(
            f"{todo[i].name}: final end-to-end "
            f"{fin.get('end_to_end', 'not measured')} in {row['seconds']} s",
            flush=True,
        )

    with get_executor(args.backend, args.workers, args.address) as ex:
        ex.map(todo, on_done=save)
    _plot(doc, out.with_suffix(".png"))
    return 0


def _plot(doc: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = doc["rows"]
    if not rows:
        return
    rows = sorted(rows, key=lambda r: (r["target"], r["config"]["timesteps"], r["config"]["seed"]))
    labels = [
        f"{Path(r['target']).stem}\n{r['config']['timesteps'] // 1000}k seed {r['config']['seed']}"
        for r in rows
    ]
    before = [r["initial"].get("end_to_end") or 0.0 for r in rows]
    after = [r["final"].get("end_to_end") or 0.0 for r in rows]
    fig, ax = plt.subplots(figsize=(max(6, 0.5 * len(rows)), 3.5))
    x = range(len(rows))
    ax.bar([i - 0.2 for i in x], before, 0.4, label="coarse spec (learner alone)")
    ax.bar([i + 0.2 for i in x], after, 0.4, label="after AutoSpec")
    ax.set_xticks(list(x), labels, fontsize=6)
    ax.set_ylabel("end-to-end success")
    ax.set_ylim(0, 1)
    ax.set_title(doc.get("experiment", ""))
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def collect(run_dir: Path) -> dict[str, Any]:
    """The row of a run that did not finish (stopped at a time limit), from its last
    checkpoint's summary.json: the estimates after the last accepted step."""
    summary = json.loads((run_dir / "summary.json").read_text())
    options = json.loads((run_dir / "run.json").read_text())

    def est(part: dict[str, Any]) -> dict[str, Any]:
        if part.get("best_path") is None:
            return {"measured": False, "note": "not measured: no path with positive estimates"}
        keys = ("best_path", "product", "product_ci", "end_to_end", "end_to_end_ci")
        return {"measured": True, **{k: part[k] for k in keys}}

    steps = [h["label"].split(": ", 1)[1] for h in summary["history"][1:]]
    return {
        "target": options["target"],
        "config": summary["options"],
        "finished": False,
        "initial": est(summary["initial"]),
        "final": est(summary["final"]),
        "accepted": steps,
        "timesteps": summary["timesteps_trained"],
        "seconds": summary["seconds"],
        "seconds_to": reached(summary["history"]),
        "edges_after": summary["final"]["edges"],
        "run_dir": str(run_dir),
    }


if __name__ == "__main__":
    raise SystemExit(main())
