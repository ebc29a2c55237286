"""The hostile-input corpus, made from ``tests/corpus/reach9_export.json`` (a reach9 export).

Regenerate with ``python tests/corpus/make_corpus.py``. Each case is one of the audit's classes of
input (issue #14). ``expected.json`` lists, for every file, the exit code and a message substring
of ``python -m verify.checker FILE`` ("checker") and of ``python -m refine --verify FILE``
("verify"); spec files are checked as ``--verify EXAMPLE --spec FILE``.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
EXAMPLE = HERE / "reach9_export.json"
BIG = "1e999999999"

Case = tuple[Callable[[dict[str, Any]], Any], tuple[int, str], tuple[int, str]]


def _set(path: tuple[Any, ...], value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(doc: dict[str, Any]) -> None:
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value

    return edit


def _spec(edit: Callable[[str], str]) -> Callable[[dict[str, Any]], None]:
    def change(doc: dict[str, Any]) -> None:
        doc["meta"]["spec_toml"] = edit(doc["meta"]["spec_toml"])

    return change


def _unused_row(row: list[Any]) -> Callable[[dict[str, Any]], None]:
    return lambda doc: doc["rows"].append(row)


def _enlarge_goal(keep_spec: bool) -> Callable[[dict[str, Any]], None]:
    """GOAL's top row moved up in every graph: a valid chain, but not from reach9's spec."""

    def edit(doc: dict[str, Any]) -> None:
        first = doc["graphs"][0]["vertices"]["GOAL"][0][0][0]
        doc["rows"][first][-1] = str(int(doc["rows"][first][-1]) + 5)
        if not keep_spec:
            del doc["meta"]["spec_toml"]

    return edit


def _rename(old: str, new: str) -> Callable[[dict[str, Any]], Any]:
    return lambda doc: json.loads(json.dumps(doc).replace(f'"{old}"', f'"{new}"'))


def _wrong_lambda(value: str) -> Callable[[dict[str, Any]], None]:
    return _set(("steps", 0, "certificates", 0, "proof", 0, "rows", 0), {"lambda": [[0, value]]})


def _drop_certificate(doc: dict[str, Any]) -> None:
    del doc["steps"][1]["certificates"][2]


def _extra_certificate(doc: dict[str, Any]) -> None:
    c = copy.deepcopy(doc["steps"][0]["certificates"][0])
    doc["steps"][0]["certificates"].append({**c, "onto": "GOAL"})


def _deep_meta(doc: dict[str, Any]) -> str:
    text = json.dumps(doc, separators=(",", ":"))
    return text.replace('"meta":{', '"meta":{"deep":' + "[" * 100_000 + "]" * 100_000 + ",", 1)


def _big_int(doc: dict[str, Any]) -> str:
    return json.dumps(doc, separators=(",", ":")).replace('"dim":2', '"dim":' + "9" * 5000, 1)


def _tiny_huge_dim(doc: dict[str, Any]) -> dict[str, Any]:
    g = {"format": "autospec.graph", "version": 1, "dim": 3_000_000, "source": "a"}
    g |= {"finals": ["a"], "vertices": {"a": [[]]}, "edges": []}
    cert = {"vertex": "a", "onto": "a", "proof": [{"cover": 0, "rows": []}]}
    step = {"witness": {"a": "a"}, "certificates": [cert]}
    top = {"format": "autospec.certified-refinement", "version": 2, "dim": 3_000_000}
    return top | {"rows": [], "graphs": [g, g], "steps": [step]}


CERTIFIED = (0, "certified (14 obligations, 3 refinement steps)")
NESTED = "complement = " + "{ complement = " * 3000 + '"START"' + " }" * 3000
CASES: dict[str, Case] = {
    # hangs: a huge exponent anywhere, nested complements, a huge dimension
    "exp_in_multiplier": (_wrong_lambda(BIG), (2, "proof[0].rows[0].lambda"), (2, "lambda")),
    "exp_in_unused_row": (_unused_row(["1", BIG, "<=", "1"]), (2, "rows[37][1]"), (2, "rows[37]")),
    "exp_in_spec_float": (
        _spec(lambda t: t.replace("lo = [10, 20]", f"lo = [10, {BIG}]")),
        (0, "spec anchor NOT checked"),
        (2, "meta.spec_toml:12:10: regions.GOAL.box.lo[1] '1e999999999': exponents"),
    ),
    "exp_in_spec_string": (
        _spec(lambda t: t.replace("lo = [10, 20]", f'lo = [10, "{BIG}"]')),
        (0, "spec anchor NOT checked"),
        (2, "exponents beyond"),
    ),
    "nested_complement_3": (
        _spec(lambda t: t + "[regions.C]\ncomplement = { complement = { complement = 'GOAL' } }\n"),
        (0, "spec anchor NOT checked"),
        (2, "region 'C': the difference of a region"),
    ),
    "huge_dim": (
        _tiny_huge_dim,
        (2, "dim: expected an integer in [1, 65), got 3000000"),
        (2, "dim"),
    ),
    # tracebacks: odd meta, deep nesting, big integers, lists where names belong
    "meta_list": (_set(("meta",), ["spec"]), (2, "meta: expected an object"), (2, "meta")),
    "meta_string": (_set(("meta",), "spec"), (2, "meta: expected an object"), (2, "meta")),
    "spec_toml_not_text": (
        _set(("meta", "spec_toml"), 42),
        (2, "meta.spec_toml"),
        (2, "spec_toml"),
    ),
    "deep_json": (_deep_meta, (2, "nested too deeply"), (2, "nested too deeply")),
    "deep_spec": (
        _spec(lambda t: t.replace("lo = [10, 20]", "lo = " + "[" * 3000 + "]" * 3000)),
        (0, "spec anchor NOT checked"),
        (2, "nest more than 32 deep"),
    ),
    "complement_3000": (
        _spec(lambda t: t + f"[regions.C]\n{NESTED}\n"),
        (0, "spec anchor NOT checked"),
        (2, "nest more than 32 deep"),
    ),
    "int_5000_digits": (_big_int, (2, "not JSON"), (2, "not JSON")),
    "int_5000_in_spec": (
        _spec(lambda t: t.replace("lo = [10, 20]", f"lo = [10, {'9' * 5000}]")),
        (0, "spec anchor NOT checked"),
        (2, "an integer has too many digits"),
    ),
    "edge_endpoint_list": (
        _set(("graphs", 0, "edges", 0, 0), ["START"]),
        (2, "edges[0]"),
        (2, "edges[0]"),
    ),
    # rows no obligation compares must still be readable
    "row_nan": (_unused_row(["nan", "0", "<=", "1"]), (2, "rows[37][0]"), (2, "rows[37][0]")),
    "row_inf": (_unused_row(["inf", "0", "<=", "1"]), (2, "rows[37][0]"), (2, "rows[37][0]")),
    "row_short": (_unused_row(["1", "<=", "1"]), (2, "rows[37]"), (2, "rows[37]")),
    "row_json_number": (_unused_row([1.5, "0", "<=", "1"]), (2, "rows[37][0]"), (2, "rows[37][0]")),
    "row_unicode_op": (_unused_row(["1", "0", "≤", "1"]), (2, "rows[37]"), (2, "rows[37]")),
    "number_1000_digits": (
        _unused_row(["1" * 1000, "0", "<=", "1"]),
        (2, "characters)"),
        (2, "rows[37]"),
    ),
    # the tie to the specification
    "goal_enlarged_no_spec": (
        _enlarge_goal(False),
        (0, "NOT tied to a specification"),
        (0, "NOT tied"),
    ),
    "goal_enlarged": (
        _enlarge_goal(True),
        (0, "spec anchor NOT checked"),
        (1, "REFUTED: graphs[0] differs from the recorded specification at vertex 'GOAL'"),
    ),
    "no_spec": (lambda d: d["meta"].clear(), (0, "NOT tied"), (0, "NOT tied")),
    # names with arrows are names
    "arrow_in_name": (_rename("START~GOAL", "START->GOAL"), (0, "chain certified"), CERTIFIED),
    # proofs that are broken: exit 1, naming the step and the obligation
    "wrong_multiplier": (
        _wrong_lambda("2"),
        (1, "REFUTED: steps[0] (β_r(START) ⊆ β(START)): proof[0].rows[0]"),
        (1, "steps[0] (β_r(START) ⊆ β(START))"),
    ),
    "long_multiplier": (_wrong_lambda("1" * 200), (1, "do not combine"), (1, "steps[0]")),
    "witness_changed": (
        _set(("steps", 2, "witness", "GOAL"), "START"),
        (1, "REFUTED: steps[2]: final vertex 'GOAL'"),
        (1, "steps[2]"),
    ),
    "certificate_missing": (
        _drop_certificate,
        (1, "steps[1]: no certificate for β_r(START~GOAL) ⊆ β(START~GOAL)"),
        (1, "no certificate"),
    ),
    "certificate_extra": (
        _extra_certificate,
        (1, "is not an obligation"),
        (1, "not an obligation"),
    ),
    "version_1": (_set(("version",), 1), (2, "python -m verify.upgrade"), (2, "verify.upgrade")),
}

SPEC = (HERE.parents[1] / "examples" / "reach9" / "spec.toml").read_text()
SPECS: dict[str, tuple[str, tuple[int, str]]] = {
    "float_exponent.toml": (SPEC.replace("lo = [10, 20]", f"lo = [10, {BIG}]"), (2, "exponents")),
    "string_exponent.toml": (
        SPEC.replace("lo = [10, 20]", f'lo = [10, "{BIG}"]'),
        (2, "exponents"),
    ),
    "wrong_dim.toml": (SPEC.replace("dim = 2", "dim = 3"), (2, "'coords' must be 3")),
    "huge_dim.toml": (SPEC.replace("dim = 2", "dim = 3000000"), (2, "at most 64")),
    "nested_complement.toml": (
        SPEC + "[regions.C]\ncomplement = { complement = { complement = 'GOAL' } }\n",
        (2, "region 'C'"),
    ),
    "formula_deep.toml": (
        SPEC.replace('"achieve GOAL"', '"' + "(" * 2000 + "achieve GOAL" + ")" * 2000 + '"'),
        (2, "more than 256 tokens"),
    ),
    "other_goal.toml": (SPEC.replace("hi = [28, 28]", "hi = [28, 29]"), (1, "at vertex 'GOAL'")),
    "same.toml": (SPEC, CERTIFIED),
}


def main(out: Path = HERE) -> None:
    base = json.loads(EXAMPLE.read_text())
    expected: dict[str, Any] = {"exports": {}, "specs": {}}
    for name, (edit, checker, verify) in CASES.items():
        doc = copy.deepcopy(base)
        made = edit(doc)  # an edit changes doc in place or returns the new document or text
        doc = doc if made is None else made
        text = doc if isinstance(doc, str) else json.dumps(doc, ensure_ascii=False)
        (out / "exports").mkdir(exist_ok=True)
        (out / "exports" / f"{name}.json").write_text(text, encoding="utf-8")
        expected["exports"][f"{name}.json"] = {"checker": list(checker), "verify": list(verify)}
    for name, (text, verify) in SPECS.items():
        (out / "specs").mkdir(exist_ok=True)
        (out / "specs" / name).write_text(text, encoding="utf-8")
        expected["specs"][name] = {"verify": list(verify)}
    (out / "expected.json").write_text(json.dumps(expected, indent=1, ensure_ascii=False) + "\n")


if __name__ == "__main__":
    main()
