"""Benchmark of the show loader: libyaml's parser against the pure-Python one (prints JSON).

A 1000-drone show with 20 keyframes of explicit offsets (one ``[x, y, z]`` row per drone and
keyframe, 0.1 m, about 460 KB), written to a temporary file and loaded with ``load_show``
through both YAML paths of :mod:`showctl.show.read` in the same run: the pure-Python path is the
baseline (it was the only one). Each figure is the median of ``--repeat`` loads; ``yaml_s`` is the
YAML stage alone (``load_with_lines``), ``load_s`` the whole ``load_show`` (YAML, schema, cross
checks, reference); ``load_cpu_s`` is the least thread CPU time of the same loads (on a shared
machine the wall time measures the other users too). Target: ``load_s`` under 0.3 s with
libyaml.

Run: ``python benchmarks/bench_load.py [--drones N] [--keyframes K] [--repeat R]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from showctl.outputs import dumps_json
from showctl.show import load_show, read

TARGET_S = 0.3


def show_text(drones: int, keyframes: int, seed: int = 0) -> str:
    """The benchmark show: ``keyframes`` random formations 10 s apart, offsets written out."""
    rng = np.random.default_rng(seed)
    out = [
        "version: 1",
        f"name: bench load {drones}",
        f"drones: {drones}",
        "graph: {kind: knn, k: 6}",
        f"duration_s: {10 * keyframes}",
        "formations:",
    ]
    for k in range(keyframes):
        off = rng.uniform(-50.0, 50.0, size=(drones, 3))
        off[:, 2] = np.abs(off[:, 2]) / 5.0 + 10.0
        out += [f"- t: {10 * k}", "  hold_s: 2", "  offsets:"]
        out += [f"  - [{x:.1f}, {y:.1f}, {z:.1f}]" for x, y, z in off]
    return "\n".join(out) + "\n"


def median_s(fn: Callable[[], Any], repeat: int) -> float:
    """Median wall time of ``repeat`` calls, s."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def best_cpu_s(fn: Callable[[], Any], repeat: int) -> float:
    """Least thread CPU time of ``repeat`` calls, s (what waiting for a core leaves out)."""
    times = []
    for _ in range(repeat):
        t0 = time.thread_time()
        fn()
        times.append(time.thread_time() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, default=1000)
    ap.add_argument("--keyframes", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    text = show_text(args.drones, args.keyframes)
    fd, path = tempfile.mkstemp(suffix=".yaml", prefix="bench_load_")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        runs: dict[str, dict[str, float]] = {}
        paths = {"libyaml": True, "pure_python": False}
        if not read.C_LOADER_AVAILABLE:
            paths.pop("libyaml")
        for name, c in paths.items():
            read.PREFER_C_LOADER = c
            show = load_show(path)  # warm-up; also checks the file is valid
            assert show.n == args.drones

            def parse(c: bool = c) -> Any:
                return read.load_with_lines(text, c_loader=c)

            def load() -> Any:
                return load_show(path)

            runs[name] = {
                "yaml_s": round(median_s(parse, args.repeat), 4),
                "load_s": round(median_s(load, args.repeat), 4),
                "load_cpu_s": round(best_cpu_s(load, args.repeat), 4),
            }
        read.PREFER_C_LOADER = True
    finally:
        os.unlink(path)
    out: dict[str, Any] = {
        "load_average_1_5_15_min": list(os.getloadavg()),
        "drones": args.drones,
        "keyframes": args.keyframes,
        "file_kb": round(len(text.encode("utf-8")) / 1000, 1),
        "repeat": args.repeat,
        "libyaml_available": read.C_LOADER_AVAILABLE,
        "runs": runs,
        "target_s": TARGET_S,
    }
    if "libyaml" in runs:
        fast, base = runs["libyaml"], runs["pure_python"]
        out["speedup_load"] = round(base["load_s"] / fast["load_s"], 1)
        out["speedup_yaml"] = round(base["yaml_s"] / fast["yaml_s"], 1)
        out["meets_target"] = fast["load_s"] < TARGET_S
        out["meets_target_cpu"] = fast["load_cpu_s"] < TARGET_S
    print(dumps_json(out))


if __name__ == "__main__":
    main()
