"""The CLI end to end on tiny budgets, and ``--verify`` on the shipped example export."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from refine.cli import main
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph
from spectrl.specfile import loads_spec
from tests import independent
from verify.witness import verify_step

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "reach9" / "certified.json"


def test_the_shipped_example_verifies(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--verify", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out
    assert "certified" in out and "starts from the recorded specification" in out
    doc = json.loads(EXAMPLE.read_text())
    assert len(doc["steps"]) >= 1, "the example must contain at least one refinement"


def _changes(doc: dict[str, Any]) -> list[tuple[str, Any]]:
    """Every single change the test makes: each region coefficient, witness entry and
    certificate number, one at a time."""
    out: list[tuple[str, Any]] = []
    for i, row in enumerate(doc["rows"]):
        for j, v in enumerate(row):
            if v not in ("<=", "<"):
                out.append((f"rows[{i}][{j}]", ("rows", i, j, _bump(v))))
    for s, step in enumerate(doc["steps"]):
        names = sorted(step["witness"])
        for v, t in step["witness"].items():
            for new in [None, *names]:
                if new != t:
                    out.append((f"witness {v}", ("witness", s, v, new)))

        for path, x in _leaves(step["certificates"], ()):
            out.append((f"certificate {path}", ("cert", s, path, _bump(x))))
    return out


def _leaves(x: Any, path: tuple[Any, ...]) -> list[tuple[tuple[Any, ...], Any]]:
    if isinstance(x, dict):  # the numbers of a certificate, not the names of its obligation
        return [
            leaf
            for k, y in x.items()
            if k not in ("vertex", "edge", "onto")
            for leaf in _leaves(y, (*path, k))
        ]
    if isinstance(x, list):
        return [leaf for k, y in enumerate(x) for leaf in _leaves(y, (*path, k))]
    if isinstance(x, (int, str)) and not isinstance(x, bool):
        return [(path, x)]
    return []


def _bump(v: Any) -> Any:
    if isinstance(v, int):
        return v + 1
    from fractions import Fraction

    return str(Fraction(v) + Fraction(1, 7))


def _apply(doc: dict[str, Any], change: Any) -> dict[str, Any]:
    bad = copy.deepcopy(doc)
    kind = change[0]
    if kind == "rows":
        _, i, j, v = change
        bad["rows"][i][j] = v
    elif kind == "witness":
        _, s, v, new = change
        bad["steps"][s]["witness"][v] = new
    else:
        _, s, path, v = change
        node = bad["steps"][s]["certificates"]
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = v
    return bad


def _still_valid(doc: dict[str, Any]) -> bool:
    """Independent of the checker: decode the graphs and let z3 decide every step."""
    try:
        graphs = [AbstractGraph.from_json(g, doc["rows"]) for g in doc["graphs"]]
    except (AutoSpecError, KeyError, ValueError):
        return False
    return all(
        verify_step(graphs[k], graphs[k + 1], step["witness"]).ok
        for k, step in enumerate(doc["steps"])
    )


def _anchored(doc: dict[str, Any]) -> bool:
    """Does graphs[0] equal the compiled recorded spec? Decided without refine.anchor."""
    first = AbstractGraph.from_json(doc["graphs"][0], doc["rows"])
    return first == loads_spec(doc["meta"]["spec_toml"]).compile()


def test_verify_rejects_every_single_change_that_breaks_the_proof(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads(EXAMPLE.read_text())
    changes = _changes(doc)
    assert len(changes) > 50
    rejected = 0
    f = tmp_path / "changed.json"
    for what, change in changes:
        bad = _apply(doc, change)
        f.write_text(json.dumps(bad))
        rc = main(["--verify", str(f)])
        assert rc in (0, 1, 2)
        assert (rc == 0) == (independent.valid(bad) and _anchored(bad)), what
        if rc == 0:
            # accepted: must still be a valid refinement of the recorded spec (a hull row of the
            # refined region moved, say), decided here without the checker
            assert _still_valid(bad), f"accepted an invalid export after changing {what}"
            assert not what.startswith("witness"), what
        else:
            rejected += 1
    capsys.readouterr()
    # every coarse-graph coefficient and every witness entry is caught
    assert rejected >= len([c for c in changes if not c[0].startswith("certificate")]) // 2


def test_scenarios_and_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios"]) == 0
    assert "reach9" in capsys.readouterr().out
    with pytest.raises(SystemExit) as ex:
        main(["--help"])
    assert ex.value.code == 0
    with pytest.raises(SystemExit) as ex:
        main(["run", "--help"])
    assert ex.value.code == 0


def test_bad_targets_get_clear_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "no-such-scenario", "--out", str(tmp_path / "x")]) == 2
    assert "error:" in capsys.readouterr().err
    spec = tmp_path / "bad.toml"
    spec.write_text('name = "x"\ndim = 2\nformula = "achieve G"\n')
    assert main(["run", str(spec), "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["reach99"], "unknown scenario or env id 'reach99'; did you mean 'reach9'?"),
        (["Reach9"], "did you mean 'reach9'?"),
        (["random100", "--seed", "-3"], "seed must be >= 0, got -3"),
        (["reach9", "--margin", "inf"], "margin must be a number from 0 to 1e6, got inf"),
        (["reach9", "--margin", "nan"], "margin must be a number from 0 to 1e6, got nan"),
        (["reach9", "--hop-horizon", "nan"], "hop_horizon must be >= 0, got nan"),
        (["reach9", "--layout", "-2"], "layout must be >= 0 (or -1: the seed's), got -2"),
    ],
)
def test_bad_options_and_typos_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    assert main(["run", *args, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
    assert not (tmp_path / "x").exists(), "nothing is made before the options are checked"


def test_a_region_outside_a_shipped_world_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "far.toml"
    spec.write_text(
        'name = "far"\nenv = "autospec/ReachRefine9-v0"\ndim = 2\ninitial = "START"\n'
        'formula = "achieve GOAL"\n\n[regions.START]\nbox = { lo = [13, 13], hi = [15, 15] }\n\n'
        "[regions.GOAL]\nbox = { lo = [1000, 1000], hi = [1001, 1001] }\n"
    )
    assert main(["run", str(spec), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "regions.GOAL: region 'GOAL' lies outside the world [" in err, err
    assert not (tmp_path / "x").exists()
