"""The trusted path under hostile input (issue #14): every file of ``tests/corpus`` gets its exit
code and a one-line message naming the field, from both ``verify.checker`` and ``refine --verify``;
and both run where z3, numpy and scipy are not installed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from refine import cli
from verify import checker

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "corpus"
EXAMPLE = ROOT / "tests" / "corpus" / "reach9_export.json"  # a reach9 run with 3 steps
EXPECTED = json.loads((CORPUS / "expected.json").read_text(encoding="utf-8"))
TOOLS: dict[str, Callable[[str], int]] = {
    "checker": lambda path: checker.main([path]),
    "verify": lambda path: cli.main(["--verify", path]),
}


def _one_verdict(rc: int, code: int, needle: str, out: pytest.CaptureResult[str]) -> None:
    text = out.out + out.err
    assert rc == code, text
    assert needle in text, text
    assert text.count("\n") == 1 and len(text) < 400, text  # one line, never a thousand digits
    if code:
        assert "certified (" not in text  # never "certified" before a refusal


@pytest.mark.parametrize("name", sorted(EXPECTED["exports"]))
@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_export_corpus(name: str, tool: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, needle = EXPECTED["exports"][name][tool]
    rc = TOOLS[tool](str(CORPUS / "exports" / name))
    _one_verdict(rc, code, needle, capsys.readouterr())


@pytest.mark.parametrize("name", sorted(EXPECTED["specs"]))
def test_spec_corpus(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, needle = EXPECTED["specs"][name]["verify"]
    rc = cli.main(["--verify", str(EXAMPLE), "--spec", str(CORPUS / "specs" / name)])
    _one_verdict(rc, code, needle, capsys.readouterr())


def test_the_corpus_is_what_the_script_writes(tmp_path: Path) -> None:
    sys.path.insert(0, str(CORPUS))
    try:
        import make_corpus
    finally:
        sys.path.remove(str(CORPUS))
    make_corpus.main(tmp_path)
    for f in tmp_path.rglob("*"):
        if f.is_file():
            rel = f.relative_to(tmp_path)
            assert f.read_bytes() == (CORPUS / rel).read_bytes(), f"{rel}: run make_corpus.py"


def test_a_file_past_the_size_cap_is_refused_unread(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads(EXAMPLE.read_text())
    doc["meta"]["padding"] = " " * checker.MAX_BYTES
    big = tmp_path / "big.json"
    big.write_text(json.dumps(doc))
    for tool in TOOLS.values():
        _one_verdict(tool(str(big)), 2, "bytes", capsys.readouterr())


BLOCKER = """
import importlib.abc, sys

class _Blocked(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("z3", "numpy", "scipy"):
            raise ImportError(f"No module named {name!r} (blocked)", name=name)
        return None

sys.meta_path.insert(0, _Blocked())
"""


@pytest.mark.parametrize(
    ("args", "code", "needle"),
    [
        (["-m", "verify.checker", "tests/corpus/reach9_export.json"], 0, "chain certified (14"),
        (
            ["-m", "refine", "--verify", "tests/corpus/reach9_export.json"],
            0,
            "spec anchor NOT checked (compiling the specification needs numpy",
        ),
        (["-m", "verify.checker", "tests/corpus/exports/wrong_multiplier.json"], 1, "REFUTED"),
        (["-m", "refine", "--verify", "tests/corpus/exports/row_nan.json"], 2, "rows[37][0]"),
    ],
)
def test_the_checker_needs_only_the_standard_library(
    tmp_path: Path, args: list[str], code: int, needle: str
) -> None:
    (tmp_path / "sitecustomize.py").write_text(BLOCKER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    probe = subprocess.run(
        [sys.executable, "-c", "import numpy"], env=env, capture_output=True, text=True, cwd=ROOT
    )
    assert probe.returncode != 0 and "blocked" in probe.stderr, "the blocker must work"
    run = subprocess.run(
        [sys.executable, *args], env=env, capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert run.returncode == code, run.stdout + run.stderr
    assert needle in run.stdout + run.stderr
    assert "Traceback" not in run.stderr


def test_runs_that_expand_past_the_cap_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads(EXAMPLE.read_text())
    n = len(doc["rows"])
    doc["graphs"][0]["vertices"]["START"] = [[[0, n]] * (checker.MAX_REFS // n + 1)]
    f = tmp_path / "runs.json"
    f.write_text(json.dumps(doc))
    for tool in TOOLS.values():
        _one_verdict(tool(str(f)), 2, "row references in all", capsys.readouterr())


@pytest.mark.parametrize(
    "argv",
    [
        ["-m", "verify.checker", "{fifo}"],
        ["-m", "refine", "--verify", "{fifo}"],
        ["-m", "refine", "--verify", str(EXAMPLE), "--spec", "{fifo}"],
        ["-m", "refine", "run", "{fifo}", "--out", "{out}"],
    ],
)
def test_a_fifo_is_refused_not_waited_on(tmp_path: Path, argv: list[str]) -> None:
    """Opening a FIFO with no writer blocks until one comes: it is refused unopened."""
    fifo = tmp_path / "x.toml"
    os.mkfifo(fifo)
    args = [a.format(fifo=fifo, out=tmp_path / "run") for a in argv]
    done = subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2, done.stdout + done.stderr
    assert "not a regular file" in done.stdout + done.stderr


def test_brackets_in_strings_and_comments_do_not_nest() -> None:
    from spectrl.tomltext import nesting as _nesting

    cases = {
        "a = [1, [2, {b = 3}]]": 3,
        'x = "[[[" # [[[[\ny = [1]': 1,
        "x = '''\n[[[\n'''\ny = [[1]]": 2,
        'x = """a\\"""[[[""" \nz = [[[1]]]': 3,
        'x = "unclosed [[[\ny = [1]': 1,
        "s = 'literal [[['": 0,
        'x = "' + '\\"' * 1000: 0,  # an unclosed string of escaped quotes: scanned once
    }
    for text, depth in cases.items():
        assert _nesting(text) == depth, text


def test_an_intersection_of_too_many_constraints_is_refused() -> None:
    from spectrl.errors import SpecError
    from spectrl.specfile import MAX_ROWS, loads_spec

    parts = ", ".join(
        f"{{ box = {{ lo = [0, {i % 50}], hi = [9, 99] }} }}" for i in range(MAX_ROWS)
    )
    text = (
        'name = "x"\ndim = 2\ninitial = "S"\nformula = "achieve G"\n\n'
        "[regions.S]\nbox = { lo = [0, 0], hi = [1, 1] }\n\n"
        f"[regions.G]\nintersection = [{parts}]\n"
    )
    with pytest.raises(SpecError, match=f"more than {MAX_ROWS} constraints; intersect fewer"):
        loads_spec(text, "big.toml")


def test_proofs_that_would_cost_minutes_to_check_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Each row of this proof is a cheap ``map`` that is not the row itself, so each costs a
    Farkas check in 64 coordinates: 40,000 of them are over the cap on what checking can cost
    (a file of 15 MB such rows took about ten minutes)."""
    d, n = 64, 40_000
    row = [f"{2147483629 - i}/{2147483587 - i}" for i in range(d)] + ["<=", "1"]

    def graph(v: Any) -> dict[str, Any]:
        return {"format": "autospec.graph", "version": 1, "dim": d, "source": "A",
                "finals": ["A"], "vertices": {"A": v}, "edges": []}  # fmt: skip

    proof = [{"cover": 0, "rows": [{"map": 0}] * n}]
    doc = {"format": "autospec.certified-refinement", "version": 2, "dim": d, "rows": [row] * 2,
           "graphs": [graph([[[1, 2]] * n]), graph([[[0, 1]]])],
           "steps": [{"witness": {"A": "A"},
                      "certificates": [{"vertex": "A", "onto": "A", "proof": proof}]}]}  # fmt: skip
    path = tmp_path / "costly.json"
    path.write_text(json.dumps(doc))
    for tool in TOOLS.values():
        rc = tool(str(path))
        _one_verdict(rc, 2, "expected at most 2000000 multiplier coordinates", capsys.readouterr())
