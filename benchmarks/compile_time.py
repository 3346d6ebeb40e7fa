"""Numba compilation of a first run: seconds per compiled kernel, on an empty cache.

A fresh install (CI, a user's first `erodem run`) compiles every kernel it calls once, then
loads them from the on-disk cache. This runs a script (default: examples/api.py on its tiny
smoke scenario, the suite's first test) in a fresh process with an empty cache
(NUMBA_CACHE_DIR in a temporary folder) and prints the compile time of each kernel,
exclusive of the kernels it calls, and the total.

    python benchmarks/compile_time.py                 # examples/api.py, SMOKE_TEST=1
    python benchmarks/compile_time.py --top 40 SCRIPT [ARGS...]

Compilation is single-threaded CPU work, so it drifts with the machine as the DEM does:
compare two versions back to back (PYTHONPATH=OTHER/src python benchmarks/compile_time.py).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: run in the child: time each compilation (Numba's "numba:compile" event), exclusive of the
#: compilations it triggers, then run the script as __main__
_CHILD = r"""
import atexit, json, runpy, sys, time
import numba.core.event as ev
stack, totals = [], {}
class Timer(ev.Listener):
    def on_start(self, event):
        stack.append([event.data["dispatcher"].py_func.__qualname__, time.perf_counter(), 0.0])
    def on_end(self, event):
        name, t0, nested = stack.pop()
        dt = time.perf_counter() - t0
        totals[name] = totals.get(name, 0.0) + dt - nested
        if stack:
            stack[-1][2] += dt
ev.register("numba:compile", Timer())
record = sys.argv[1]
atexit.register(lambda: open(record, "w").write(json.dumps(totals)))
script = sys.argv[2]
sys.argv = sys.argv[2:]
runpy.run_path(script, run_name="__main__")
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("script", nargs="?", default=str(ROOT / "examples" / "api.py"))
    ap.add_argument("args", nargs=argparse.REMAINDER)
    ap.add_argument("--top", type=int, default=20, help="kernels to list (default 20)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "compile.json"
        args = a.args or ([str(Path(tmp) / "out")] if a.script.endswith("api.py") else [])
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "cache"), SMOKE_TEST="1",
                   OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", _CHILD, str(out), a.script, *args], env=env,
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if done.returncode != 0:
            print(done.stderr[-3000:], file=sys.stderr)
            return done.returncode
        totals = json.loads(out.read_text())
    import erodem

    print(f"erodem from {Path(erodem.__file__).parent}; script {a.script}")
    print(f"wall {wall:.1f} s, compiling {sum(totals.values()):.1f} s over {len(totals)} kernels")
    for name, s in sorted(totals.items(), key=lambda kv: -kv[1])[:a.top]:
        print(f"{s:8.1f} s  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
