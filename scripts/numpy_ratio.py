#!/usr/bin/env python3
"""Whole-process time of `crusher-cycle run` against the NumPy baseline, same request (issue 18).

    python3 scripts/numpy_ratio.py            # ROUNDS=5 by default
    ROUNDS=9 SAMPLES_END=2000 python3 scripts/numpy_ratio.py

Builds the release binary once (`cargo build --release --locked`), installs numpy from PyPI into
target/numpy-venv if it is not there, writes the request (the paper example with `time.end`
SAMPLES_END s, default 2000: 200,001 samples, `output.fields = ["summary", "energy"]`), checks
that both implementations agree, then runs the three commands alternately ROUNDS times:

    target/release/crusher-cycle run --input REQUEST
    python benches/numpy_baseline.py REQUEST
    python benches/numpy_baseline.py REQUEST --cond

and prints each one's median wall time and the ratios NumPy / Rust. Runs alternate so that a busy
neighbour on a shared machine slows all three alike; report the ratios, not the times alone.
"""

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / "target" / "numpy-venv"
WORK = ROOT / "target" / "numpy-ratio"
BINARY = ROOT / "target" / "release" / "crusher-cycle"
BASELINE = ROOT / "benches" / "numpy_baseline.py"
# The two programs evaluate the same formulas in a different operation order (and Rust uses its
# own sin_cos, < 1 ulp), so they agree to ~1e-13; 1e-9 relative leaves room for the 200,001-term
# energy sums and for the Rust cond(J_x) tracker's certified 1e-12 bracket.
AGREEMENT_REL_TOL = 1e-9


def run(cmd, **kw):
    return subprocess.run(cmd, check=True, **kw)


def setup():
    run(["cargo", "build", "--release", "--locked"], cwd=ROOT)
    python = VENV / "bin" / "python"
    if not python.exists():
        run([sys.executable, "-m", "venv", str(VENV)])
    if subprocess.run([str(python), "-c", "import numpy"], capture_output=True).returncode != 0:
        run([str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "numpy"])
    WORK.mkdir(parents=True, exist_ok=True)
    request = json.loads((ROOT / "data" / "paper_example.json").read_text())
    request["time"]["end"] = float(os.environ.get("SAMPLES_END", "2000"))
    request["output"] = {"fields": ["summary", "energy"]}
    path = WORK / "request.json"
    path.write_text(json.dumps(request))
    return python, path


def rel(a, b):
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


def check_agreement(python, request):
    rust = json.loads(run([str(BINARY), "run", "--input", str(request)], capture_output=True).stdout)
    numpy = json.loads(run([str(python), str(BASELINE), str(request), "--cond"], capture_output=True).stdout)
    pairs = []
    for key in ("force_min", "force_max"):
        pairs += [(f"summary.{key}[{i}]", r, n) for i, (r, n) in enumerate(zip(rust["summary"][key], numpy["summary"][key]))]
    pairs.append(("summary.force_peak_abs", rust["summary"]["force_peak_abs"], numpy["summary"]["force_peak_abs"]))
    pairs.append(("summary.jacobian_condition_max", rust["summary"]["jacobian_condition_max"], numpy["summary"]["jacobian_condition_max"]))
    for key in ("no_load", "no_load_motoring", "no_load_braking"):
        pairs.append((f"energy.{key}", rust["energy"][key], numpy["energy"][key]))
    worst = max(pairs, key=lambda p: rel(p[1], p[2]))
    samples = numpy["summary"]["samples"]
    print(f"agreement over {samples} samples: worst relative difference {rel(worst[1], worst[2]):.2e} "
          f"({worst[0]}: Rust {worst[1]!r}, NumPy {worst[2]!r}); tolerance {AGREEMENT_REL_TOL:g}")
    bad = [p for p in pairs if not rel(p[1], p[2]) <= AGREEMENT_REL_TOL]
    if bad:
        for name, r, n in bad:
            print(f"  DISAGREE {name}: Rust {r!r} NumPy {n!r}", file=sys.stderr)
        sys.exit(1)


def timed(cmd):
    started = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - started


def main():
    rounds = int(os.environ.get("ROUNDS", "5"))
    python, request = setup()
    check_agreement(python, request)
    commands = {
        "rust": [str(BINARY), "run", "--input", str(request)],
        "numpy": [str(python), str(BASELINE), str(request)],
        "numpy_cond": [str(python), str(BASELINE), str(request), "--cond"],
    }
    times = {name: [] for name in commands}
    for r in range(rounds):
        for name, cmd in commands.items():
            times[name].append(timed(cmd))
        print(f"round {r + 1}/{rounds}: " + ", ".join(f"{n} {times[n][-1] * 1e3:.0f} ms" for n in commands), flush=True)
    med = {name: statistics.median(ts) for name, ts in times.items()}
    print(f"medians over {rounds} rounds: " + ", ".join(f"{n} {med[n] * 1e3:.1f} ms" for n in commands))
    print(f"ratio NumPy forces / Rust:        {med['numpy'] / med['rust']:.1f}x")
    print(f"ratio NumPy forces + cond / Rust: {med['numpy_cond'] / med['rust']:.1f}x")


if __name__ == "__main__":
    main()
