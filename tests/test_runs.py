"""Runs a user can trust: one consistent checkpoint, kill -9 and SIGTERM, resume with the run's
own options to the same export, logs off a terminal, TensorBoard sub-runs, errors in one line.

One small run (``ARGS``) is made in this process and serves as the uninterrupted reference;
the same run is killed at a random instant in a subprocess and resumed here.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from refine.cli import main
from refine.config import RunConfig
from refine.learn.seeding import RngStreams, seeded
from refine.run import RunDir, RunDirError
from verify.export import CertifiedChain

ROOT = Path(__file__).resolve().parents[1]
#: a run with one accepted step, on a budget rounded up (1000 -> one PPO update of 1024)
ARGS = [
    "run",
    "reach9",
    "--timesteps",
    "1000",
    "--n-eval",
    "16",
    "-p",
    "0.3",
    "--max-refinements",
    "1",
    "--seed",
    "0",
]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, float]:
    """The uninterrupted run (in this process) and how long it took."""
    out = tmp_path_factory.mktemp("runs") / "reference"
    t0 = time.perf_counter()
    assert main([*ARGS, "--out", str(out), "--quiet", "--no-progress"]) == 0
    return out, time.perf_counter() - t0


def _cli(*args: str, **kw: Any) -> subprocess.Popen[bytes]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "refine", *args], cwd=ROOT, env=env, **kw)


#: what may differ between two runs that computed the same thing
WALL_CLOCK_AND_PLACEMENT = ("seconds", "verify_seconds", "workers", "backend", "address")


def _strip(x: Any) -> Any:
    """A summary without its wall-clock times and where its jobs ran."""
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in WALL_CLOCK_AND_PLACEMENT}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def _same_run(a: Path, b: Path) -> None:
    """The same certified export, summary numbers and policy parameters."""
    assert (a / "certified.json").read_text() == (b / "certified.json").read_text()
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert _strip(sa) == _strip(sb)
    from refine.learn import load_policies

    pa, pb = load_policies(a / "policies"), load_policies(b / "policies")
    assert sorted(pa) == sorted(pb)
    for e in pa:
        x, y = pa[e].model.policy.state_dict(), pb[e].model.policy.state_dict()
        assert all(torch.equal(x[k], y[k]) for k in x), e


def _no_carriage_returns(*files: Path) -> None:
    for f in files:
        assert b"\r" not in f.read_bytes(), f"{f} has carriage returns"


# ---------------------------------------------------------------------------- the run itself
def test_the_run_directory(reference: tuple[Path, float]) -> None:
    out, _ = reference
    for name in ("run.json", "spec.toml", "refinement.log", "success.png", "graph_final.png"):
        assert (out / name).is_file(), name
    assert (out / "regions_step1.png").is_file()
    for name in ("certified.json", "summary.json", "state.json", "policies"):
        assert (out / name).is_symlink() and (out / name).exists(), name
    assert os.readlink(out / "current").startswith("checkpoints/")
    assert [d.name for d in (out / "checkpoints").iterdir()] == [
        out.joinpath("current").resolve().name
    ]
    assert not list(out.rglob(".*.tmp"))
    assert main(["--verify", str(out / "certified.json")]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["target"] == "reach9" and run["options"]["timesteps"] == 1000
    summary = json.loads((out / "summary.json").read_text())
    # the budget as it is really spent: PPO trains whole updates of 1024 steps
    assert summary["budget"] == {
        "timesteps_option": 1000,
        "per_edge_at_most": 1024,
        "ppo_update": 1024,
        "check_every": 8192,
    }
    trained = summary["initial"]["timesteps"] + sum(
        a["timesteps"] for a in summary["refinements_tried"]
    )
    assert summary["timesteps_trained"] == trained and trained % 1024 == 0
    assert summary["stop_reason"] == "reached --max-refinements = 1"
    assert summary["refinements_accepted"] == 1
    # each point of the history says how far into the run it was reached
    at = [h["seconds"] for h in summary["history"]]
    assert len(at) == 2 and 0 < at[0] <= at[1] <= summary["seconds"]
    log = (out / "refinement.log").read_text()
    assert "--timesteps 1000 gives each edge at most 1024 timesteps" in log
    assert "done (stopped: reached --max-refinements = 1)" in log
    policies = json.loads((out / "policies" / "policies.json").read_text())["policies"]
    for p in policies:  # the file names the edge
        assert p["file"].startswith(f"{p['edge'][0]}-to-{p['edge'][1]}.")


def test_tensorboard_has_one_sub_run_per_learn_call_and_edge(reference: tuple[Path, float]) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tb = reference[0] / "tensorboard"
    state = json.loads((reference[0] / "state.json").read_text())
    calls = sorted(d.name for d in tb.iterdir() if d.name != "run")
    assert calls[0] == "coarse" and all(c.startswith("step1.") for c in calls[1:])
    assert len(calls) == 1 + sum(a["verified"] for a in state["attempts"])
    assert sorted(state["tensorboard"]) == calls
    edge = EventAccumulator(str(tb / "coarse" / "START-to-GOAL"))
    edge.Reload()
    tags = set(edge.Tags()["scalars"])
    assert {"edge/check", "edge/success", "train/value_loss", "time/fps"} <= tags  # SB3's own
    for call in calls[1:]:  # each candidate's edges in its own directory
        assert any((tb / call).glob("*-to-*/events*")), call
    run = EventAccumulator(str(tb / "run"))
    run.Reload()
    assert [e.step for e in run.Scalars("end_to_end/success")] == [0, 1]  # per accepted step


# ---------------------------------------------------------------------------- kill and resume
def test_kill_9_at_a_random_instant_then_resume_gives_the_same_run(
    reference: tuple[Path, float], tmp_path: Path
) -> None:
    ref, seconds = reference
    delay = random.Random().uniform(0.0, seconds)
    out = tmp_path / "killed"
    with open(tmp_path / "out.txt", "wb") as so, open(tmp_path / "err.txt", "wb") as se:
        proc = _cli(*ARGS, "--out", str(out), stdout=so, stderr=se)
        t0 = time.perf_counter()
        while not (out / "run.json").exists() and proc.poll() is None:
            assert time.perf_counter() - t0 < 300
            time.sleep(0.05)
        time.sleep(delay)  # somewhere in the run (or after it ended: resuming must agree too)
        proc.kill()
        proc.wait(60)
    _no_carriage_returns(tmp_path / "out.txt", tmp_path / "err.txt")
    args = [*ARGS, "--out", str(out), "--quiet", "--no-progress"]
    resume = ["--resume"] if (out / "run.json").exists() else []
    assert main([*args, *resume]) == 0, f"killed after {delay:.2f} s"
    _same_run(ref, out)
    assert not list(out.rglob(".*.tmp"))


def test_a_run_stopped_at_until_resumed_without_it_is_the_run_without_it(
    reference: tuple[Path, float], tmp_path: Path
) -> None:
    out, quiet = tmp_path / "bar", ["--quiet", "--no-progress"]
    assert main([*ARGS, "--out", str(out), "--until", "0.1", *quiet]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] == "end-to-end success 0.125 reached --until 0.1"
    assert summary["refinements_accepted"] == 0 and summary["options"]["until"] == 0.1
    assert main(["run", "--out", str(out), "--resume", "--until", "0", *quiet]) == 0
    _same_run(reference[0], out)


def test_ctrl_c_after_the_coarse_edge_then_resume_retrains_nothing_done(
    reference: tuple[Path, float],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Interrupted right after the coarse edge's checkpoint, the resumed run reuses that edge
    (it is re-evaluated, not retrained) and ends with the uninterrupted run's export."""
    out = tmp_path / "ctrlc"
    real = RunDir.commit

    def commit_then_interrupt(self: RunDir, *a: Any, **k: Any) -> Path:
        real(self, *a, **k)
        raise KeyboardInterrupt

    monkeypatch.setattr(RunDir, "commit", commit_then_interrupt)
    args = [*ARGS, "--out", str(out), "--quiet", "--no-progress"]
    assert main(args) == 130
    monkeypatch.undo()
    said = capsys.readouterr()
    assert said.out == ""  # --quiet
    err = said.err
    assert "interrupted (Ctrl-C)" in err and "the coarse learning, part way" in err
    assert f"run --out {out} --resume" in err
    assert main([*args, "--resume"]) == 0
    log = (out / "refinement.log").read_text()
    assert "resuming the coarse learning: 1 edge policies already trained" in log
    assert "edge START -> GOAL: reused, re-evaluated" in log
    _same_run(reference[0], out)


def test_sigterm_stops_with_the_resume_command(tmp_path: Path) -> None:
    out = tmp_path / "term"
    with open(tmp_path / "out.txt", "wb") as so, open(tmp_path / "err.txt", "wb") as se:
        proc = _cli(*ARGS, "--out", str(out), stdout=so, stderr=se)
        t0 = time.perf_counter()
        while not (out / "current").is_symlink() and proc.poll() is None:
            assert time.perf_counter() - t0 < 300
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(120)
    err = (tmp_path / "err.txt").read_text()
    if rc == 0:  # it finished before the signal arrived: nothing to check but the output
        pytest.skip("the run ended before SIGTERM")
    assert rc == 143, err
    assert "Traceback" not in err
    assert f"interrupted (SIGTERM); {out} holds the run" in err
    assert f"run --out {out} --resume" in err
    assert RunDir.open(out).checkpoint() is not None  # resumable
    assert "interrupted (SIGTERM); resume with" in (out / "refinement.log").read_text()
    _no_carriage_returns(tmp_path / "out.txt", tmp_path / "err.txt")
    log = (tmp_path / "out.txt").read_text()
    assert log.startswith("AutoSpec on reach9") and "learning the coarse specification" in log


# ---------------------------------------------------------------------------- refusals
def test_resume_refuses_changed_options_and_bad_directories(
    reference: tuple[Path, float], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ref = reference[0]
    out = tmp_path / "copy"
    shutil.copytree(ref, out, symlinks=True)
    quiet = ["--quiet", "--no-progress"]
    assert main(["run", "--out", str(out), "--resume", "--timesteps", "2048", *quiet]) == 2
    err = capsys.readouterr().err
    assert "started with --timesteps 1000" in err and "--timesteps 2048 is refused" in err
    assert main(["run", "avoid9", "--out", str(out), "--resume", *quiet]) == 2
    assert "is a run of 'reach9', not 'avoid9'" in capsys.readouterr().err
    assert main(["run", "--out", str(tmp_path / "nothing"), "--resume", *quiet]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["run", "--out", str(tmp_path / "empty"), "--resume", *quiet]) == 2
    assert "is empty" in capsys.readouterr().err
    assert main([*ARGS, "--out", str(out), *quiet]) == 2  # a run is there: nothing overwritten
    assert "already holds a run" in capsys.readouterr().err
    # --max-refinements may change: the log names it, run.json records it; a finished run
    # resumed re-evaluates its policies to the checkpoint's numbers and stops
    again = ["--max-refinements", "0", "--until", "0.9"]  # a stop condition: resumable too
    assert main(["run", "--out", str(out), "--resume", *again, *quiet]) == 0
    log = (out / "refinement.log").read_text()
    assert "resuming with --max-refinements 0 (the run started with 1)" in log
    assert "resuming with --until 0.9 (the run started with 0.0)" in log
    assert "[resumed]" in log and "re-evaluation gives" not in log
    assert json.loads((out / "run.json").read_text())["options"]["max_refinements"] == 0
    assert _strip(json.loads((out / "summary.json").read_text())["history"]) == _strip(
        json.loads((ref / "summary.json").read_text())["history"]
    )
    # files that disagree with the checkpoint's manifest are refused, never restarted over
    state = out / "current" / "state.json"
    doc = json.loads(state.read_text())
    doc["tried"] = []
    state.write_text(json.dumps(doc))
    assert main(["run", "--out", str(out), "--resume", *quiet]) == 2
    assert "does not match the checkpoint's manifest" in capsys.readouterr().err
    # a forged checkpoint (a consistent edit, manifest updated) must still start from the spec
    shutil.rmtree(out)
    shutil.copytree(ref, out, symlinks=True)
    cert = out / "current" / "certified.json"
    doc = json.loads(cert.read_text())
    doc["rows"][0][-1] = str(Fraction(doc["rows"][0][-1]) + 1)  # START's box, in every graph
    cert.write_text(json.dumps(doc))
    manifest = out / "current" / "checkpoint.json"
    m = json.loads(manifest.read_text())
    m["files"]["certified.json"] = hashlib.sha256(cert.read_bytes()).hexdigest()
    manifest.write_text(json.dumps(m))
    assert main(["run", "--out", str(out), "--resume", *quiet]) == 2
    assert "differs from the recorded specification" in capsys.readouterr().err
    # a directory in the old layout (files, no committed checkpoint) is refused
    old = tmp_path / "old"
    old.mkdir()
    shutil.copy(ref / "run.json", old / "run.json")
    shutil.copy(ref / "certified.json", old / "certified.json")
    assert main(["run", "--out", str(old), "--resume", *quiet]) == 2
    assert "no committed checkpoint" in capsys.readouterr().err


def test_run_directory_os_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "file").write_text("x")
    assert main([*ARGS, "--out", str(tmp_path / "file" / "run"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Not a directory" in err


def test_a_kill_inside_a_commit_leaves_the_old_or_the_new_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A crash at every rename of a commit: opening the directory afterwards finds one whole
    checkpoint (the old one or the new one) and nothing left over."""
    from envs.scenarios import spec_for

    spec = spec_for("reach9")
    chain = CertifiedChain(spec.compile())
    meta = {"target": "reach9", **RunConfig().to_json(), "spec_toml": spec.to_toml()}

    def commit(run: RunDir, k: int) -> None:
        state = {"phase": "coarse", "tried": [], "attempts": [], "history": [], "k": k}
        run.commit(chain, meta, {}, state, {"k": k})

    real = os.replace
    for crash_at in range(1, 20):
        out = tmp_path / f"c{crash_at}"
        run = RunDir.create(out, "reach9", RunConfig(), spec.to_toml())
        commit(run, 1)
        monkeypatch.setattr(os, "replace", _crashing(real, crash_at))
        try:
            commit(run, 2)
            done = True
        except KeyboardInterrupt:
            done = False
        monkeypatch.setattr(os, "replace", real)
        run.unlock()  # the process is gone
        ckpt = RunDir.open(out).checkpoint()
        assert ckpt is not None and ckpt.state["k"] in (1, 2)
        assert json.loads((out / "summary.json").read_text())["k"] == ckpt.state["k"]
        assert not list(out.rglob(".*.tmp"))
        assert len(list((out / "checkpoints").iterdir())) == 1
        if done:
            assert ckpt.state["k"] == 2
            break
    else:
        raise AssertionError("the commit never completed")
    with pytest.raises(RunDirError, match="in use by another process"):
        held = RunDir.open(out)
        RunDir.open(out)
    held.unlock()
    with pytest.raises(RunDirError, match="manifest"):
        (out / "certified.json").write_text("{}")
        RunDir.open(out).checkpoint()


def _crashing(real: Any, at: int) -> Any:
    """``os.replace`` that dies (as a kill would) at its ``at``-th call."""
    calls = [0]

    def replace(a: Any, b: Any) -> None:
        calls[0] += 1
        if calls[0] == at:
            raise KeyboardInterrupt
        real(a, b)

    return replace


# ---------------------------------------------------------------------------- the CLI's manners
def test_closed_pipe_gives_no_traceback() -> None:
    proc = _cli("scenarios", stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # the reader is gone before the first line (`| head -0`)
    err = proc.stderr.read().decode()
    assert proc.wait(120) == 141, err  # the write failed, and said nothing
    assert "Traceback" not in err and "BrokenPipeError" not in err, err


def test_help_names_the_program_and_shows_defaults(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sys, "argv", ["/usr/local/bin/autospec", "run", "--help"])
    with pytest.raises(SystemExit) as ex:
        main()
    assert ex.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: autospec run")
    for flag, default in (("--learner", "dirl"), ("--max-refinements", "5"), ("--seed", "0")):
        assert flag in out and f"(default: {default})" in out
    assert main(["scenarios"]) == 0
    listing = capsys.readouterr().out
    assert "panda_wall" in listing and "autospec/PandaWall-v0" in listing
    assert "autospec/ReachRefine9-v0" in listing


def test_checker_help() -> None:
    from verify import checker

    assert checker.main(["--help"]) == 0
    assert checker.main([]) == 2


# ---------------------------------------------------------------------------- seeding
def test_evaluations_do_not_depend_on_what_ran_before(tmp_path: Path) -> None:
    """An evaluation draws from its own seed, whatever the process's torch state, and a
    trainer's streams are its own however trainers interleave."""

    def draws() -> list[float]:
        with seeded(7):
            return [float(torch.rand(1)), float(np.random.rand())]

    torch.manual_seed(1)
    a = draws()
    torch.manual_seed(2)
    np.random.seed(5)
    after = float(torch.rand(1))
    assert draws() == a
    torch.manual_seed(2)
    np.random.seed(5)
    with seeded(3):
        torch.rand(10)
    assert float(torch.rand(1)) == after  # the process's own stream is untouched
    s1, s2, s_alone = RngStreams(1), RngStreams(2), RngStreams(1)
    alone = []
    for _ in range(3):
        with s_alone.active():
            alone.append(float(torch.rand(1)))
    mixed = []
    for _ in range(3):
        with s1.active():
            mixed.append(float(torch.rand(1)))
        with s2.active():
            torch.rand(5)
    assert mixed == alone


def test_a_spec_of_the_wrong_dimension_for_its_env_is_refused_and_leaves_no_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (ROOT / "envs" / "specs" / "reach9.toml").read_text(encoding="utf-8")
    text = text.replace("dim = 2", "dim = 3").replace('["x", "y"]', '["x", "y", "z"]')
    text = text.replace("], hi = [", ", 0], hi = [").replace("] }", ", 1] }")
    spec = tmp_path / "bad.toml"
    spec.write_text(text, encoding="utf-8")
    out = tmp_path / "run"
    assert main(["run", str(spec), "--out", str(out), "--quiet", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: env 'autospec/ReachRefine9-v0' does not fit this spec" in err
    assert "dimension 3" in err and not out.exists()


def test_the_tried_edges_of_a_checkpoint_are_read_with_their_estimates() -> None:
    from refine.book import RunBook
    from refine.run import RunDirError

    state = {"tried": [["u", "v", 0.5], ["v", "w"]]}
    assert RunBook.tried(state) == {("u", "v"): 0.5, ("v", "w"): None}
    for bad in ([["u"]], [["u", "v", "x"]], [["u", 2]], [["u", "v", True]], {"u": "v"}):
        with pytest.raises(RunDirError, match="field 'tried'"):
            RunBook.tried({"tried": bad})


def test_a_checkpoint_keeps_the_retry_rounds_its_loop_began() -> None:
    from refine.book import RunBook
    from refine.run import RunDirError

    assert RunBook.retried({}) == 0  # a checkpoint older than retry rounds
    book = RunBook.__new__(RunBook)
    book.prior_attempts, book.history, book.seconds_before = [], [], 0.0
    state = book.state("refine", {("u", "v"): 0.5}, (), (), 1.0, retried=1)
    assert RunBook.retried(state) == 1 and RunBook.tried(state) == {("u", "v"): 0.5}
    for bad in (-1, 1.5, True, "1"):
        with pytest.raises(RunDirError, match="field 'retried'"):
            RunBook.retried({"retried": bad})


def test_a_run_stopped_just_after_a_step_checkpoint_keeps_its_picture(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The step's picture is drawn before its checkpoint: a run stopped between the two redoes
    the step on resume, and one stopped after the checkpoint has the picture already (it
    drew it after, and never again: resumed steps are not redrawn)."""
    import refine.app as app

    real = app._Run.commit

    def commit_then_stop(self: Any, kind: str, *args: Any, **kw: Any) -> Any:
        where = real(self, kind, *args, **kw)
        if kind == "refine" and args[0].steps:  # the checkpoint of an accepted step
            raise KeyboardInterrupt
        return where

    monkeypatch.setattr(app._Run, "commit", commit_then_stop)
    out = tmp_path / "stopped"
    assert main([*ARGS, "--out", str(out), "--quiet", "--no-progress"]) == 130
    assert RunDir.open(out).checkpoint() is not None
    assert (out / "regions_step1.png").exists()


def test_a_spec_naming_a_misspelt_shipped_env_gets_the_closest_ids(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (ROOT / "envs" / "specs" / "reach9.toml").read_text(encoding="utf-8")
    assert 'env = "autospec/ReachRefine9-v0"' in text
    spec = tmp_path / "typo.toml"
    spec.write_text(text.replace("ReachRefine9", "ReachRefin9"), encoding="utf-8")
    assert main(["run", str(spec), "--out", str(tmp_path / "run"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: env: unknown scenario or env id 'autospec/ReachRefin9-v0'" in err
    assert "did you mean 'autospec/ReachRefine9-v0'" in err and "does not fit" not in err
