#!/usr/bin/env python3
"""The layer boundary of ../shared/ARCHITECTURE.md, checked on the source (issue #27):
model ← engine ← wire ← api, with config and keys beside wire, and the CLI, the server and
telemetry on top. A module may name (`crate::…`) only the layers below it, and nothing below
`api` may name an HTTP crate. Files may not name each other in a circle (`crate::…` and
`super::…` paths outside `#[cfg(test)]`), except the circles of KNOWN_CIRCLES, which issue #27
removes one by one: a listed circle that no longer exists fails too, so the list only shrinks.
Exits 1 and lists every crossing and circle.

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
# Circles between files that predate this check (issue #27 names them), as sorted module paths.
KNOWN_CIRCLES = {
    ("model::chamber::gap", "model::chamber::load", "model::chamber::rays", "model::chamber::zones"),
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


def module_files():
    """Module path (a tuple of names) → its file."""
    files = {}
    for path in ROOT.rglob("*.rs"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "mod":
            parts = parts[:-1]
        if parts in (["lib"], ["main"]):
            parts = []
        files[tuple(parts)] = path
    return files


def file_edges(files):
    """Module → the modules (files) its code outside tests names."""
    def resolve(parts):
        for k in range(len(parts), 0, -1):
            if tuple(parts[:k]) in files:
                return tuple(parts[:k])
        return None

    path_re = r"([a-z_][a-z0-9_]*(?:::[a-z_][a-z0-9_]*)*)"
    edges = {module: set() for module in files}
    for module, path in files.items():
        text = path.read_text().split("#[cfg(test)]", 1)[0]
        code = "\n".join(c for _, c in code_lines(text))
        for m in re.finditer(r"\bcrate::" + path_re, code):
            target = resolve(m.group(1).split("::"))
            if target and target != module:
                edges[module].add(target)
        for m in re.finditer(r"(?<![:\w])super::" + path_re, code):
            parent, segments = list(module[:-1]), m.group(1).split("::")
            while segments and segments[0] == "super":
                segments, parent = segments[1:], parent[:-1]
            target = resolve(parent + segments)
            # The parent module declares its children: naming it is not a circle.
            if target and target != module and target != tuple(parent):
                edges[module].add(target)
    return edges


def circles(edges):
    """The strongly connected components of more than one file (Tarjan, iterative)."""
    index, low, stack, on_stack, found, counter = {}, {}, [], set(), [], [0]
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter[0]
                    counter[0] += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(tuple(sorted("::".join(m) for m in component)))
    return found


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
    found = set(circles(file_edges(module_files())))
    for circle in sorted(found - KNOWN_CIRCLES):
        crossings.append("a circle between files: " + " ↔ ".join(circle))
    for circle in sorted(KNOWN_CIRCLES - found):
        crossings.append("a known circle is gone, remove it from KNOWN_CIRCLES: " + " ↔ ".join(circle))
    for c in crossings:
        print(c)
    if crossings:
        print(f"layers: {len(crossings)} problem(s)")
        return 1
    print(f"layers: every module names only the layers below it; {len(found)} known circle(s) left (issue #27)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
