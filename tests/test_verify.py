"""z3 verdicts, witnesses, certificates and the exact checker, against an independent oracle."""

from __future__ import annotations

import copy
import json
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spectrl.errors import AutoSpecError, DimensionMismatchError
from spectrl.regions import Polytope, Region
from spectrl.regions.io import RowTable, decode_pieces
from tests import independent, oracle
from tests.strategies import obligations
from verify import checker, decide_empty, decide_subset, subset_certificate, z3backend

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(obligations())
def test_z3_agrees_with_exact_oracle(case: tuple[Region, Region, bool]) -> None:
    P, Q, stacked = case
    r = decide_subset(P, Q)
    assert r.verdict in ("subset", "not_subset")
    truth = oracle.is_subset(P, Q)
    assert r.holds == truth
    if stacked:
        assert r.holds
    if r.holds:
        solid = [p for p in P.pieces if p.has_interior() and p.is_bounded()]
        rng = np.random.default_rng(0)
        for p in solid:
            X = p.sample(200, rng)
            assert Q.contains(X, tol=1e-9).all()
    else:
        assert r.witness is not None
        assert P.contains_exact(r.witness)
        assert not Q.contains_exact(r.witness)


@SETTINGS
@given(obligations())
def test_certificates_pass_the_checker(case: tuple[Region, Region, bool]) -> None:
    P, Q, stacked = case
    doc = subset_certificate(P, Q)
    if stacked:
        assert doc is not None, "row-stacked obligations always have a row-map certificate"
    if doc is None:
        return
    doc = json.loads(json.dumps(doc))
    if oracle.is_subset(P, Q):
        checker.check_export(doc)
    else:
        with pytest.raises(checker.Refuted):
            checker.check_export(doc)


def _numbers(doc: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Paths to every number in a certificate: rational strings and integer indices (not the
    format fields, not vertex names)."""
    out: list[tuple[Any, ...]] = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            if k not in (
                "format",
                "version",
                "dim",
                "source",
                "finals",
                "witness",
                "vertex",
                "onto",
            ):
                out += _numbers(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _numbers(v, (*path, i))
    elif (isinstance(doc, int) and not isinstance(doc, bool)) or (
        isinstance(doc, str) and doc not in ("<=", "<")
    ):
        out.append(path)
    return out


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> None:
    for k in path[:-1]:
        doc = doc[k]
    doc[path[-1]] = value


def _get(doc: Any, path: tuple[Any, ...]) -> Any:
    for k in path:
        doc = doc[k]
    return doc


def _independently_valid(doc: dict[str, Any]) -> bool:
    """Is the (tampered) document a valid proof? Decided without the checker: decode the regions,
    ask the Fourier–Motzkin oracle, and re-derive every multiplier claim."""
    try:
        dim = doc["dim"]
        rows = RowTable.parse(doc["rows"], dim, "rows")
        Q = decode_pieces(doc["graphs"][0]["vertices"]["v"], rows, dim, "Q")
        P = decode_pieces(doc["graphs"][1]["vertices"]["v"], rows, dim, "P")
    except AutoSpecError:
        return False
    if not oracle.is_subset(P, Q):
        return False
    proof = doc["steps"][0]["certificates"][0]["proof"]
    if len(proof) != len(P.pieces):
        return False
    for piece, entry in zip(P.pieces, proof, strict=True):
        prow = piece.rows()
        if "empty" in entry:
            claims = [(entry["empty"], (tuple([Fraction(0)] * dim), Fraction(0), True))]
        else:
            k = entry["cover"]
            if not (0 <= k < len(Q.pieces)) or len(entry["rows"]) != Q.pieces[k].n_rows:
                return False
            claims = []
            for e, target in zip(entry["rows"], Q.pieces[k].rows(), strict=True):
                lam = [[e["map"], "1"]] if "map" in e else e["lambda"]
                claims.append((lam, target))
        for lam, (q, d, strict) in claims:
            if any(not (0 <= i < len(prow)) for i, _ in lam):
                return False
            w = {i: Fraction(v) for i, v in lam}
            if len(w) != len(lam) or any(v < 0 for v in w.values()):
                return False
            comb = tuple(sum((w[i] * prow[i][0][j] for i in w), Fraction(0)) for j in range(dim))
            off = sum((w[i] * prow[i][1] for i in w), Fraction(0))
            strict_used = any(w[i] > 0 and prow[i][2] for i in w)
            if comb != q or off > d or (off == d and strict and not strict_used):
                return False
    return True


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(obligations(max_dim=4), st.data())
def test_tampered_certificates_are_rejected(case: tuple[Region, Region, bool], data: Any) -> None:
    P, Q, _ = case
    doc = subset_certificate(P, Q)
    if doc is None:
        return
    paths = _numbers(doc)
    path = data.draw(st.sampled_from(paths))
    old = _get(doc, path)
    bad = copy.deepcopy(doc)
    if isinstance(old, int):
        _set(bad, path, old + data.draw(st.sampled_from([1, -1, 2])))
    else:
        q = Fraction(old)
        _set(bad, path, str(data.draw(st.sampled_from([q + 1, q - 1, -q - 1, q / 2 + 1]))))
    try:
        checker.check_export(bad)
        accepted = True
    except (checker.Refuted, checker.Malformed):
        accepted = False
    if accepted:
        assert _independently_valid(bad), f"checker accepted an invalid change at {path}"
    assert accepted == independent.valid(bad), f"checker and re-derivation differ at {path}"


EXPORT = json.loads((Path(__file__).parent / "corpus" / "reach9_export.json").read_text())


def _places(doc: Any, path: tuple[Any, ...] = ()) -> list[tuple[tuple[Any, ...], Any]]:
    """Every list and scalar of an export, with its path (not the free-form meta and info)."""
    out: list[tuple[tuple[Any, ...], Any]] = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            if k not in ("meta", "info"):
                out += _places(v, (*path, k))
    elif isinstance(doc, list):
        out.append((path, doc))
        for i, v in enumerate(doc):
            out += _places(v, (*path, i))
    else:
        out.append((path, doc))
    return out


NAMES = ["START", "GOAL", "START~GOAL", "", "A->B", "nope"]


def _mutations(old: Any) -> list[Any]:
    """Changes of one value that the audit tried: other numbers, other kinds, hostile texts."""
    if isinstance(old, list):
        return [[], old[1:], [*old, *old[-1:]], old[:-1]]
    if isinstance(old, bool) or old is None:
        return [*NAMES[:3], 0]
    if isinstance(old, int):
        return [old + 1, old - 1, 0, 10**30, True, str(old), 1.0 * old]
    if old in ("<=", "<"):
        return ["<" if old == "<=" else "<=", "≤", "=="]
    if checker.NUMBER.fullmatch(old):
        q = Fraction(old)
        same = f"{q.numerator * 2}/{q.denominator * 2}"  # the same value, not in lowest terms
        hostile = ["1e999999999", "nan", "inf", " 1", "9" * 300, float(q), int(q)]
        return [str(q + 1), str(q - Fraction(1, 7)), str(-q), "0", same, *hostile]
    return [n for n in NAMES if n != old] + [[old], None]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_single_mutations_of_an_export_are_rejected_exactly_when_broken(data: Any) -> None:
    """The audit's mutation test: the checker accepts a changed export if and only if an
    independent re-derivation (tests/independent.py) says it still proves every step."""
    path, old = data.draw(st.sampled_from(_places(EXPORT)))
    new = data.draw(st.sampled_from(_mutations(old)))
    bad = copy.deepcopy(EXPORT)
    if path:
        _set(bad, path, new)
    else:
        bad = new
    try:
        checker.check_export(bad)
        accepted = True
    except (checker.Refuted, checker.Malformed):
        accepted = False
    assert accepted == independent.valid(bad), f"{path}: {old!r} -> {new!r}"


def test_unknown_is_never_a_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(z3backend, "_check_piece", lambda s, p: ("unknown", None, "timeout"))
    r = decide_subset(Polytope.box([0, 0], [1, 1]), Polytope.box([0, 0], [2, 2]))
    assert r.verdict == "unknown" and not r.holds and "timeout" in r.reason


def test_bad_model_is_not_a_witness(monkeypatch: pytest.MonkeyPatch) -> None:
    # a "model" that is inside Q must not be reported as a counterexample
    point = (Fraction(1, 2), Fraction(1, 2))
    monkeypatch.setattr(z3backend, "_check_piece", lambda s, p: ("sat", point, ""))
    r = decide_subset(Polytope.box([0, 0], [1, 1]), Polytope.box([0, 0], [2, 2]))
    assert r.verdict == "unknown" and not r.holds


def test_emptiness_and_strict_rows() -> None:
    open_left = Polytope.from_rows([[1, 0]], [0], strict=[True], dim=2)
    closed_right = Polytope.from_rows([[-1, 0]], [0], dim=2)
    assert decide_empty(open_left.intersect(closed_right)).holds
    closed_left = Polytope.from_rows([[1, 0]], [0], dim=2)
    assert not decide_empty(closed_left.intersect(closed_right)).holds
    touching = Polytope.box([0, 0], [1, 1]).intersect(Polytope.box([1, 0], [2, 1]))
    r = decide_empty(touching)
    assert r.verdict == "not_subset" and r.witness is not None and r.witness[0] == 1
    doc = subset_certificate(open_left.intersect(closed_right), Region.empty(2))
    assert doc is not None and "empty" in doc["steps"][0]["certificates"][0]["proof"][0]
    checker.check_export(doc)


def test_dimension_mismatch_is_an_autospec_error() -> None:
    with pytest.raises(DimensionMismatchError):
        decide_subset(Polytope.box([0, 0], [1, 1]), Polytope.box([0], [1]))
    assert issubclass(DimensionMismatchError, AutoSpecError)


def _write(tmp: Path, doc: Any) -> str:
    f = tmp / "cert.json"
    f.write_text(json.dumps(doc))
    return str(f)


def test_checker_exit_codes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    P = Polytope.box([0, 0], [1, 1]).cut([1, 1], "3/2")
    Q = Polytope.box([0, 0], [1, 1])
    doc = subset_certificate(P, Q)
    assert doc is not None
    assert checker.main([_write(tmp_path, doc)]) == 0
    assert subset_certificate(Q, P) is None  # Q ⊄ P: no certificate is made up
    doc2 = copy.deepcopy(doc)
    doc2["steps"][0]["certificates"][0]["proof"][0]["rows"][0] = {"lambda": [[0, "2"]]}
    assert checker.main([_write(tmp_path, doc2)]) == 1
    assert checker.main([_write(tmp_path, {"format": "nope"})]) == 2
    (tmp_path / "cert.json").write_text("{not json")
    assert checker.main([str(tmp_path / "cert.json")]) == 2
    assert checker.main([str(tmp_path / "missing.json")]) == 2
    capsys.readouterr()


def test_checker_imports_only_the_standard_library() -> None:
    import ast
    import sys

    src = Path(checker.__file__).read_text()
    mods = set()
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Import):
            mods |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            mods.add(node.module.split(".")[0])
    assert mods <= set(sys.stdlib_module_names), mods - set(sys.stdlib_module_names)
