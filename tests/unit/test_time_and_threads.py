"""Exact time (steps x dt, never a running sum) and no process-wide surprises (issue 16):
thread counts are set for a run and restored, importing erodem sets nothing."""

import os
import subprocess
import sys

import numba
import numpy as np
import pytest

from erodem.clock import Clock
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.schedules import TimeInterval
from erodem.state import ParticleState
from erodem.threads import numba_threads

#: issue 16: a run of duration T ends at T to this relative error
EXACT_TIME_RTOL = 1e-15


# ------------------------------------------------------------------ exact time
def test_clock_is_steps_times_dt_and_a_new_step_starts_a_segment():
    c = Clock(2e-7)
    for _ in range(2000):
        c.advance(100)
    assert c.time == 200_000 * 2e-7  # one product: 0.04, where a running sum gives 0.0399999999999988
    running = 0.0
    for _ in range(200_000):
        running += 2e-7
    assert abs(running - 0.04) > 1e3 * abs(c.time - 0.04)
    c.dt = 1e-7
    c.advance(10)
    assert c.time == 200_000 * 2e-7 + 10 * 1e-7
    saved = c.checkpoint_state()
    d = Clock(5.0)
    d.restore_state(saved)
    assert (d.time, d.steps, d.dt) == (c.time, c.steps, c.dt)


def test_engine_time_is_exact_whatever_the_chunks():
    state = ParticleState.from_arrays(np.array([[0.0, 0.0, 0.5]]), 1e-3, 2650.0)
    engine = DEMEngine(state, WallSet(), dt=2e-7, gravity=(0.0, 0.0, 0.0))
    for k in (1, 7, 100, 333, 9559):
        engine.run(k)
    assert engine.steps == 10_000
    assert engine.time == 10_000 * 2e-7


def test_schedules_fire_at_the_same_steps_however_long_the_run():
    """1 ms rows on 2e-5 s exchanges: every 50th exchange, also after a million of them."""
    every = TimeInterval(1e-3, 2e-5)
    fired = []
    for n in list(range(0, 201)) + list(range(999_800, 1_000_001)):
        if every.due(n):
            fired.append(n)
            every.advance(n)
        elif n == 999_800:
            every.k = 999_800 // 50  # jump ahead as a resumed run does
    assert fired == list(range(0, 201, 50)) + list(range(999_800, 1_000_001, 50))
    assert every.step_of(20_000) == 1_000_000
    restored = TimeInterval(1e-3, 2e-5)
    restored.restore_state(every.checkpoint_state())
    assert restored.next_step == every.next_step


# ------------------------------------------------------------------ threads
pytestmark_threads = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2,
                                        reason="needs 2 Numba threads to tell counts apart")


@pytestmark_threads
def test_numba_threads_restores_the_callers_count_even_on_error():
    numba.set_num_threads(2)
    with numba_threads(1):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == 2
    with pytest.raises(RuntimeError):
        with numba_threads(1):
            raise RuntimeError("boom")
    assert numba.get_num_threads() == 2


@pytestmark_threads
def test_engine_and_packing_leave_the_callers_thread_count():
    from erodem.specimen import Fraction, Grading, PackingParameters, SampleSpec, generate

    numba.set_num_threads(2)
    state = ParticleState.from_arrays(np.array([[0.0, 0.0, 0.5]]), 1e-3, 2650.0)
    engine = DEMEngine(state, WallSet(), dt=2e-7, threads=1)
    assert numba.get_num_threads() == 2  # building sets nothing
    engine.run(10)
    assert numba.get_num_threads() == 2
    spec = SampleSpec(0.012, 0.012, Grading([Fraction.single(4e-3, 1.0)]), porosity=0.6, seed=1,
                      packing=PackingParameters(deposition_steps=500, max_steps=500, final_steps=100,
                                                check_interval=100, compaction_steps=100))
    generate(spec, threads=1)
    assert numba.get_num_threads() == 2


def test_importing_erodem_sets_nothing():
    """No environment variable and no thread count change on import."""
    code = (
        "import os, numba\n"
        "env = dict(os.environ); n = numba.get_num_threads()\n"
        "import erodem, erodem.cli, erodem.simulation, erodem.engine, erodem.specimen, erodem.assess\n"
        "import erodem.coupling.cfddem, erodem.config.scenario\n"
        "assert dict(os.environ) == env, set(os.environ.items()) ^ set(env.items())\n"
        "assert numba.get_num_threads() == n\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=120)
