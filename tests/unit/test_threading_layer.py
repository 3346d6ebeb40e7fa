"""Numba's threading layer and the small-N parallel path (erodem.threads; issue 24).

Building an engine puts OpenMP first among Numba's threading layers unless the user chose
one. A seepage run splits its step in one chunk per thread from
:data:`erodem.threads.RUN_PARALLEL_MIN_GRAINS` grains (a packing from
:data:`erodem.threads.PARALLEL_MIN_GRAINS`), and runs the chunks on parallel threads or one
after the other, whichever :class:`erodem.threads.ExecutionChooser` finds faster: the bits
are the same either way. One chunk and two compute the same physics: over a short window
(before the DEM's chaos can amplify round-off) they agree to round-off.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numba
import numpy as np
import pytest

from erodem import threads as T

needs_two = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")


def _child(code: str, **env) -> dict:
    """Run ``code`` in a fresh interpreter (its last line prints a JSON object) and return it."""
    e = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING_LAYER")}
    e.update(env)
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=e, capture_output=True,
                         text=True, timeout=300, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


ENGINE_THEN_LAYER = """
    import json, numba, numpy as np
    import erodem.engine
    before = list(numba.config.THREADING_LAYER_PRIORITY)
    from erodem.engine import DEMEngine
    from erodem.state import ParticleState
    from erodem.threads import threading_layer
    DEMEngine(ParticleState.from_arrays(np.array([[0.0, 0.0, 0.5]]), 1e-3, 2650.0), dt=2e-7)
    print(json.dumps({"before": before, "after": list(numba.config.THREADING_LAYER_PRIORITY),
                      "layer": threading_layer()}))
"""


def _omp_available() -> bool:
    try:
        from numba.np.ufunc import omppool  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.skipif(not _omp_available(), reason="Numba's OpenMP layer cannot load here")
def test_an_engine_puts_openmp_first():
    got = _child(ENGINE_THEN_LAYER)
    assert got["before"] == ["tbb", "omp", "workqueue"]  # importing erodem set nothing
    assert got["after"] == list(T.THREADING_LAYER_PRIORITY)
    assert got["layer"] == "omp"


def test_a_layer_the_user_chose_is_kept():
    got = _child(ENGINE_THEN_LAYER, NUMBA_THREADING_LAYER="workqueue")
    assert got["layer"] == "workqueue"
    assert got["after"] == got["before"]
    got = _child(ENGINE_THEN_LAYER, NUMBA_THREADING_LAYER_PRIORITY="workqueue omp tbb")
    assert got["layer"] == "workqueue"


def test_a_priority_set_by_hand_or_a_running_layer_is_left_alone():
    got = _child("""
        import json, numba
        numba.config.THREADING_LAYER_PRIORITY = ["workqueue", "tbb", "omp"]
        from erodem.threads import prefer_openmp, threading_layer
        print(json.dumps({"set": prefer_openmp(), "layer": threading_layer()}))
    """)
    assert got == {"set": False, "layer": "workqueue"}
    got = _child("""
        import json, numba
        from erodem.threads import _launch, prefer_openmp
        import numpy as np
        numba.config.THREADING_LAYER_PRIORITY = ["workqueue", "tbb", "omp"]
        _launch(np.zeros(1))  # a layer is running
        numba.config.THREADING_LAYER_PRIORITY = ["tbb", "omp", "workqueue"]
        print(json.dumps({"set": prefer_openmp(), "layer": numba.threading_layer()}))
    """)
    assert got == {"set": False, "layer": "workqueue"}


def test_the_engine_refuses_a_bound_below_one_and_an_unknown_execution():
    from erodem.engine import DEMEngine
    from erodem.state import ParticleState

    state = ParticleState.from_arrays(np.array([[0.0, 0.0, 0.5]]), 1e-3, 2650.0)
    with pytest.raises(ValueError, match="parallel_min_grains = 0"):
        DEMEngine(state, dt=2e-7, parallel_min_grains=0)
    with pytest.raises(ValueError, match="execution = 'threads'; allowed"):
        DEMEngine(state, dt=2e-7).execution = "threads"


def _feed(chooser, cost, calls, steps=18):
    """``calls`` calls of ``steps`` steps in the chooser's mode of each call, timed by
    ``cost(parallel)`` [s a step]; the modes it chose, in order."""
    modes = []
    for _ in range(calls):
        p = chooser.parallel()
        modes.append(p)
        chooser.record(p, steps, cost(p) * steps)
    return modes


def test_the_chooser_keeps_the_faster_mode_and_asks_less_and_less():
    c = T.ExecutionChooser()
    modes = _feed(c, lambda p: 1.0 if p else 1.5, 2000)
    assert modes[:T.PROBE_FIRST_CALLS] == [True] * T.PROBE_FIRST_CALLS
    assert c.mode is True and c.switches == 0
    probes = sum(1 for m in modes if not m) // T.PROBE_CALLS
    # probes after 20, 40, 80, 160, 320, 640 calls in the faster mode: 6 within 2,000 calls
    assert probes == 6 and c.interval == T.PROBE_FIRST_CALLS * 2 ** 6
    assert sum(1 for m in modes if not m) / len(modes) < 0.015


def test_the_chooser_takes_the_serial_mode_on_a_loaded_machine_and_comes_back():
    c = T.ExecutionChooser()
    _feed(c, lambda p: 8.0 if p else 1.0, T.PROBE_FIRST_CALLS + T.PROBE_CALLS)
    assert c.mode is False and c.switches == 1  # the first probe found serial 8 x faster
    _feed(c, lambda p: 8.0 if p else 1.0, 500)
    assert c.mode is False and c.switches == 1
    _feed(c, lambda p: 0.5 if p else 1.0, 2 * T.PROBE_MAX_INTERVAL)  # the load went away
    assert c.mode is True and c.switches == 2
    # a short call (a one-step exchange start) is not timed; a pinned chooser never probes
    c = T.ExecutionChooser()
    _feed(c, lambda p: 8.0 if p else 1.0, 200, steps=T.PROBE_MIN_STEPS - 1)
    assert c.mode is True and c.switches == 0
    c = T.ExecutionChooser(fixed=True)
    assert _feed(c, lambda p: 8.0 if p else 1.0, 200) == [True] * 200


def _bed():
    """1,000 grains on a lattice in a box, 0-6 % of a radius into each other."""
    from erodem.domain.walls import WallSet
    from erodem.state import ParticleState

    rng = np.random.default_rng(3)
    g = np.arange(0.6e-3, 9.4e-3, 0.97e-3)
    X, Y, Z = np.meshgrid(g, g, np.arange(0.6e-3, 20e-3, 0.97e-3)[:13], indexing="ij")
    x = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)[:1000] + rng.uniform(-1e-5, 1e-5, (1000, 3))
    state = ParticleState.from_arrays(x, rng.uniform(0.47e-3, 0.5e-3, 1000), 2650.0)
    return state, WallSet.box((0.0, 0.0, 0.0), (10e-3, 10e-3, 30e-3))


@needs_two
def test_the_chunks_give_the_same_bits_on_parallel_threads_and_one_after_the_other():
    """Two chunks, 400 steps in calls of 20: pinned parallel, pinned serial, and a chooser
    told that the modes alternate in speed (so it switches): bitwise the same state."""
    from erodem.engine import DEMEngine

    out = {}
    for label in ("parallel", "serial", "switching"):
        state, walls = _bed()
        eng = DEMEngine(state, walls, dt=2e-7, threads=2, parallel_min_grains=1)
        eng.execution = "auto" if label == "switching" else label
        modes = set()
        for k in range(20):
            if label == "switching":  # a probe wins every time: the mode changes at each probe
                eng.chooser.mode, eng.chooser.probe_left = k % 2 == 0, 0
            modes.add(eng.runs_parallel())
            eng.run(20)
        assert eng.chunks == 2
        out[label] = (state.x.copy(), state.v.copy(), state.omega.copy(), eng.neighbors.shear.copy())
        assert modes == ({True, False} if label == "switching" else {label == "parallel"})
    for label in ("serial", "switching"):
        for a, b in zip(out["parallel"], out[label]):
            np.testing.assert_array_equal(a, b)


@needs_two
def test_one_chunk_and_two_agree_to_round_off():
    """The bed of :func:`_bed`, 500 steps on 2 threads in two chunks (bound 1) and in one
    (the serial kernels below the bound): the same positions and velocities to round-off
    (1e-12 m, 1e-9 m/s) while the contacts push the grains apart at centimetres a second.
    Not the same bits: the forces are summed in another order."""
    from erodem.engine import DEMEngine

    out = {}
    for label, bound in (("serial", 10**9), ("parallel", 1)):
        state, walls = _bed()
        eng = DEMEngine(state, walls, dt=2e-7, threads=2, parallel_min_grains=bound, local_damping=0.0)
        eng.run(1)
        assert (eng.neighbors.half_overlap > 0).sum() > 500  # grains in contact
        eng.run(499)
        out[label] = (state.x.copy(), state.v.copy(), eng.neighbors.n_pairs)
    (xs, vs, ps), (xp, vp, pp) = out["serial"], out["parallel"]
    assert ps == pp
    assert np.max(np.abs(xs - xp)) < 1e-12
    assert np.max(np.abs(vs - vp)) < 1e-9
    assert np.max(np.abs(vs)) > 1e-2  # the contacts moved the bed: the check compares something


def test_the_commands_layer_order_is_the_libraries():
    """cli.py spells the order out (importing erodem.threads would load Numba at `--help`);
    the two must not drift apart."""
    from erodem import cli

    assert cli.THREADING_LAYER_PRIORITY.split() == list(T.THREADING_LAYER_PRIORITY)


@needs_two
def test_every_buffer_a_chunk_touched_is_read_and_cleared():
    """The pair pass marks the grains each chunk wrote into (``Contacts.touched``), the grain
    pass reads only those buffers and clears them: after each call no mark and no buffered
    force is left over, and the grains the marks skipped had nothing buffered (the forces of a
    two-chunk run equal the one-chunk run's to round-off, the test above)."""
    from erodem.engine import DEMEngine

    state, walls = _bed()
    eng = DEMEngine(state, walls, dt=2e-7, threads=2, parallel_min_grains=1, local_damping=0.0)
    eng.execution = "serial"
    for _ in range(10):
        eng.run(20)
        assert eng.chunks == 2
        assert not eng._touched.any()
        assert not eng._buf_f.any() and not eng._buf_t.any()
    assert (eng.neighbors.half_overlap > 0).sum() > 100  # contacts were buffered
