#!/usr/bin/env python3
"""The layer boundary of ../shared/ARCHITECTURE.md, checked on the source (issue #27):
model ← engine ← wire ← api, with config and keys beside wire, and the CLI, the server and
telemetry on top. A module may name (`crate::…`) only the layers below it, and nothing below
`api` may name an HTTP crate. Exits 1 and lists every crossing.

    python3 scripts/layers.py
"""
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent / "src"
# What each top-level module may name (besides itself); absent: anything.
ALLOWED = {
    "model": set(),
    "engine": {"model"},
    "keys": set(),
    "config": {"model", "engine", "keys"},
    "wire": {"model", "engine", "config"},
    "shards": {"model", "engine"},
}
HTTP_CRATES = ("axum", "hyper", "tower", "tower_http", "http")
NAMED = re.compile(r"\bcrate::([a-z_]+)")
HTTP = re.compile(r"(?<![:\w])(" + "|".join(HTTP_CRATES) + r")::")


def layer_of(path: pathlib.Path) -> str:
    first = path.relative_to(ROOT).parts[0]
    return first[:-3] if first.endswith(".rs") else first


def code_lines(text: str):
    """Lines outside comments (line and doc comments; block comments are not used in src/)."""
    for number, line in enumerate(text.splitlines(), 1):
        code = line.split("//", 1)[0]
        if code.strip():
            yield number, code


def main() -> int:
    crossings = []
    for path in sorted(ROOT.rglob("*.rs")):
        layer = layer_of(path)
        if layer not in ALLOWED:
            continue
        for number, code in code_lines(path.read_text()):
            for named in NAMED.findall(code):
                if named != layer and named not in ALLOWED[layer]:
                    crossings.append(f"{path.relative_to(ROOT.parent)}:{number}: {layer} names crate::{named}")
            for crate in HTTP.findall(code):
                crossings.append(f"{path.relative_to(ROOT.parent)}:{number}: {layer} names the HTTP crate {crate}")
    for c in crossings:
        print(c)
    print(f"layers: {len(crossings)} crossing(s)" if crossings else "layers: every module names only the layers below it")
    return 1 if crossings else 0


if __name__ == "__main__":
    sys.exit(main())
