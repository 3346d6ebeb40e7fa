"""The step loops compile per mode: a process that runs only small systems (one chunk, the
serial passes) never compiles the threaded passes, the costliest kernels to compile
(benchmarks/RESULTS.md, "The suite's time"). That the two loops give the same bits is
tests/unit/test_threading_layer.py's."""

import subprocess
import sys
import textwrap

#: a small run in a fresh process: two grains falling on a floor (one chunk: serial)
SMALL_RUN = textwrap.dedent("""
    from erodem.contact.linear import LinearContactModel
    from erodem.domain.walls import WallSet
    from erodem.engine import DEMEngine
    from erodem.integrate import leapfrog
    from erodem.state import ParticleState

    state = ParticleState.from_arrays([[0, 0, 1.2e-3], [0, 0, 3.5e-3]], [1e-3, 1e-3], 2650.0)
    walls = WallSet.box((-2e-3, -2e-3, 0.0), (2e-3, 2e-3, 6e-3))
    engine = DEMEngine(state, walls, LinearContactModel(effective_modulus=1e8), dt=1e-6)
    engine.run(200)
    k = leapfrog.step_kernels(engine.drag_law, engine.fast_math)
    print(len(k.parallel_loop.signatures), len(k.serial_loop.signatures))
""")


def test_a_small_run_compiles_only_the_serial_loop():
    done = subprocess.run([sys.executable, "-c", SMALL_RUN], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    parallel, serial = map(int, done.stdout.split()[-2:])
    assert (parallel, serial) == (0, 1)
