#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Check the example scenes against data/scene.schema.json.

    python3 data/validate_scenes.py [--schema FILE] [SCENES_DIR]

Every *.json under SCENES_DIR (default: data/scenes next to this script), except those in its
bad/ folder, must be a valid scene. Every file in bad/ must be rejected: either it is not JSON
(a syntax error) or it fails the schema; for the files listed in EXPECTED_BAD it must fail for
the expected reason (a syntax error on the given line, or a schema error at the given JSON
pointer). The valid scenes also go through a few checks the schema cannot express (domain
min < max, symmetric Q, rounding <= half the box size, invertible matrix).

Prints one line per file and exits 1 if anything is wrong, 0 otherwise.
Needs the jsonschema module (Debian: apt-get install python3-jsonschema).
"""

import argparse
import json
import math
import sys
from pathlib import Path

try:
    from jsonschema import Draft202012Validator
    from jsonschema.exceptions import best_match
except ImportError:  # pragma: no cover
    sys.exit("validate_scenes: needs the jsonschema module (apt-get install python3-jsonschema)")

HERE = Path(__file__).resolve().parent

# What each file in bad/ must be rejected for: ("syntax", line) or ("schema", JSON pointer).
EXPECTED_BAD = {
    "syntax_error.json": ("syntax", 3),
    "negative_radius.json": ("schema", "/shape/children/1/radius"),
    "unknown_type.json": ("schema", "/shape/children/1/type"),
    "unknown_key.json": ("schema", "/shape"),
    "unbounded_no_domain.json": ("schema", ""),
    "wrong_version.json": ("schema", "/lskit"),
    "one_child.json": ("schema", "/shape/children"),
    "mixed_transform.json": ("schema", "/shape/transform"),
}


class SyntaxProblem(Exception):
    def __init__(self, line, column, msg):
        super().__init__(f"{line}:{column}: {msg}")
        self.line = line


def load_strict(path):
    """json.load, but NaN/Infinity and duplicate keys are errors (as they are for lskit)."""

    def no_constants(name):
        raise ValueError(f"{name} is not valid JSON")

    def no_duplicates(pairs):
        obj = {}
        for key, value in pairs:
            if key in obj:
                raise ValueError(f"duplicate key {key!r}")
            obj[key] = value
        return obj

    text = path.read_text(encoding="utf-8")
    try:
        return json.loads(text, parse_constant=no_constants, object_pairs_hook=no_duplicates)
    except json.JSONDecodeError as e:
        raise SyntaxProblem(e.lineno, e.colno, e.msg) from None
    except ValueError as e:
        raise SyntaxProblem(0, 0, str(e)) from None


def pointer(path):
    """RFC 6901 JSON pointer of a jsonschema error path."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in path)


def show(p):
    return p if p else "/"


def extra_checks(node, where, problems):
    """Constraints of the format that JSON Schema cannot state. Walks the whole scene."""
    if isinstance(node, dict):
        if where == "" and "domain" in node:
            d = node["domain"]
            if any(lo >= hi for lo, hi in zip(d["min"], d["max"])):
                problems.append("/domain: min must be < max on every axis")
        t = node.get("type")
        if t == "quadric":
            q = node["Q"]
            if any(q[i][j] != q[j][i] for i in range(4) for j in range(4)):
                problems.append(f"{show(where)}/Q: not symmetric")
            if all(v == 0 for row in q for v in row):
                problems.append(f"{show(where)}/Q: all zero")
        if t == "box" and node.get("rounding", 0) > min(node["size"]) / 2:
            problems.append(f"{where}/rounding: larger than half the smallest size")
        m = node.get("transform", {}).get("matrix") if t else None
        if m is not None:
            a = [row[:3] for row in m[:3]]
            det = (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
                   - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
                   + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
            if abs(det) < 1e-12 or not math.isfinite(det):
                problems.append(f"{where}/transform/matrix: singular")
        for key, value in node.items():
            extra_checks(value, f"{where}/{key}", problems)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            extra_checks(value, f"{where}/{i}", problems)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--schema", type=Path, default=HERE / "scene.schema.json")
    ap.add_argument("scenes", type=Path, nargs="?", default=HERE / "scenes")
    args = ap.parse_args()

    schema = load_strict(args.schema)
    Draft202012Validator.check_schema(schema)
    validator = Draft202012Validator(schema)
    root = args.scenes
    bad_dir = root / "bad"

    good = sorted(p for p in root.rglob("*.json") if bad_dir not in p.parents)
    bad = sorted(bad_dir.glob("*.json")) if bad_dir.is_dir() else []
    failures = 0

    def rel(p):
        return p.relative_to(root).as_posix()

    for path in good:
        try:
            scene = load_strict(path)
        except SyntaxProblem as e:
            print(f"FAIL  {rel(path)}: not valid JSON: {e}")
            failures += 1
            continue
        errors = list(validator.iter_errors(scene))
        if errors:
            e = best_match(errors)
            print(f"FAIL  {rel(path)}: {show(pointer(e.absolute_path))}: {e.message}"
                  + (f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""))
            failures += 1
            continue
        problems = []
        extra_checks(scene, "", problems)
        if problems:
            print(f"FAIL  {rel(path)}: " + "; ".join(problems))
            failures += 1
            continue
        print(f"ok    {rel(path)}: valid")

    for path in bad:
        expected = EXPECTED_BAD.get(path.name)
        try:
            scene = load_strict(path)
        except SyntaxProblem as e:
            if expected and expected != ("syntax", e.line):
                print(f"FAIL  {rel(path)}: syntax error at {e}, expected {expected}")
                failures += 1
            else:
                print(f"ok    {rel(path)}: rejected, syntax error at {e}")
            continue
        errors = list(validator.iter_errors(scene))
        if not errors:
            print(f"FAIL  {rel(path)}: accepted by the schema, but it is in bad/")
            failures += 1
            continue
        where = {pointer(e.absolute_path) for e in errors}
        at = expected[1] if expected and expected[0] == "schema" else pointer(
            best_match(errors).absolute_path)
        messages = list(dict.fromkeys(e.message for e in errors if pointer(e.absolute_path) == at))
        msg = f"{show(at)}: " + "; ".join(messages)
        if expected and (expected[0] != "schema" or expected[1] not in where):
            e = best_match(errors)
            print(f"FAIL  {rel(path)}: rejected for another reason"
                  f" ({show(pointer(e.absolute_path))}: {e.message}), expected {expected}")
            failures += 1
            continue
        print(f"ok    {rel(path)}: rejected, {msg}")

    print(f"{len(good)} valid scene(s), {len(bad)} bad scene(s), {failures} failure(s)"
          f" [jsonschema {_version()}]")
    return 1 if failures else 0


def _version():
    try:
        from importlib.metadata import version
        return version("jsonschema")
    except Exception:  # pragma: no cover
        return "?"


if __name__ == "__main__":
    sys.exit(main())
