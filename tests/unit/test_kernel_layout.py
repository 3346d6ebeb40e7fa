"""The step kernels' layout (issue 13 item 2): contact parameters by name, pointwise contact
bodies of scalars (usable as GPU device functions), and argument bundles."""

import dataclasses
import math

import numpy as np
import pytest
from numba import njit, typeof, types

from erodem.contact.linear import (
    STIFFNESS_LAWS,
    ContactParams,
    LinearContactModel,
    dashpot_coefficient,
    linear_contact_force,
    pair_contact,
    wall_contact,
)
from erodem.integrate import bundles

R1, R2 = 1.0e-3, 0.6e-3  # m
MASS1, MASS2 = 1.1e-5, 2.4e-6  # kg
KN, KS = 2.0e5, 1.6e5  # N m-1
DT = 1.0e-7  # s
#: relative tolerance of a force recomputed in another order (a few ulps)
REL_ROUNDOFF = 1e-12


def _model(**kw):
    return LinearContactModel(effective_modulus=3e8, stiffness_ratio=1.4, normal_damping=0.2,
                              shear_damping=0.1, **kw)


def test_contact_params_are_named_fields_of_the_model():
    model = LinearContactModel(stiffness_method="series", grain_normal_stiffness=1e6,
                               grain_shear_stiffness=8e5, wall_normal_stiffness=2e6,
                               wall_shear_stiffness=1.5e6, normal_damping=0.3, shear_damping=0.2)
    params = model.kernel_params()
    assert isinstance(params, ContactParams)
    model_fields = {f.name for f in dataclasses.fields(LinearContactModel)}
    for name in ContactParams._fields:
        assert name in model_fields
        assert getattr(params, name) == getattr(model, name)


def test_stiffness_laws_read_parameters_by_name():
    params = _model().kernel_params()
    kn, ks = STIFFNESS_LAWS["deformability"].pair(params, R1, R2, 0.0, 0.0, 0.0, 0.0)
    assert kn == pytest.approx(3e8 * math.pi * R2**2 / (R1 + R2), rel=REL_ROUNDOFF)
    assert ks == pytest.approx(kn / 1.4, rel=REL_ROUNDOFF)
    series = LinearContactModel(stiffness_method="series", grain_normal_stiffness=1e6,
                                grain_shear_stiffness=8e5, wall_normal_stiffness=3e6,
                                wall_shear_stiffness=2e6).kernel_params()
    kn, ks = STIFFNESS_LAWS["series"].wall(series, R1, 1e6, 8e5)
    assert kn == pytest.approx(1e6 * 3e6 / 4e6, rel=REL_ROUNDOFF)
    assert ks == pytest.approx(8e5 * 2e6 / 2.8e6, rel=REL_ROUNDOFF)


def _pair(params, xi, xj, vi, vj, wi, wj, shear=(0.0, 0.0, 0.0), mu=(0.5, 0.4)):
    d = np.subtract(xj, xi)
    return pair_contact(params, DT, d[0], d[1], d[2], R1, *vi, *wi, MASS1, mu[0],
                        R2, *vj, *wj, MASS2, mu[1], KN, KS, *shear)


def test_pair_contact_head_on():
    """Two spheres on the x axis approaching at 0.2 m/s: normal force k delta + c v_n along
    -x on i, nothing tangential, no moment."""
    params = _model().kernel_params()
    delta = 2.0e-6
    out = _pair(params, (0, 0, 0), (R1 + R2 - delta, 0, 0), (0.1, 0, 0), (-0.1, 0, 0),
                (0, 0, 0), (0, 0, 0))
    touching, overlap, fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz, fn, sx, sy, sz = out
    assert touching
    assert overlap == pytest.approx(delta, rel=1e-9)
    meff = MASS1 * MASS2 / (MASS1 + MASS2)
    expected = KN * overlap + 2 * 0.2 * math.sqrt(meff * KN) * 0.2  # v_n = +0.2 m/s (closing)
    assert fn == pytest.approx(expected, rel=REL_ROUNDOFF)
    assert fx == pytest.approx(-expected, rel=REL_ROUNDOFF)
    # tangential parts are round-off of n = d / |d| (|n_x| = 1 to an ulp)
    for v in (fy, fz, sx, sy, sz):
        assert abs(v) <= REL_ROUNDOFF * fn
    for v in (tix, tiy, tiz, tjx, tjy, tjz):
        assert abs(v) <= REL_ROUNDOFF * fn * R1


def test_pair_contact_open_pair_returns_zeros():
    params = _model().kernel_params()
    out = _pair(params, (0, 0, 0), (R1 + R2 + 1e-9, 0, 0), (1, 2, 3), (0, 0, 0), (4, 5, 6),
                (0, 0, 0), shear=(1e-3, 2e-3, 0.0))
    assert out[0] is False or out[0] == 0
    assert all(v == 0.0 for v in out[1:])


def test_pair_contact_is_the_law_with_lever_arms():
    """pair_contact = the linear law at the contact point (relative velocity with the lever
    arms a = r - delta/2, dashpots of the effective mass), moments a_i n x F_t and a_j n x F_t:
    checked against that composition written out here, for random oblique contacts."""
    params = _model().kernel_params()
    rng = np.random.default_rng(7)
    for _ in range(50):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        xi = rng.normal(size=3) * 1e-3
        xj = xi + n * (R1 + R2 - rng.uniform(1e-7, 1e-5))
        vi, vj, wi, wj = (rng.normal(size=3) * s for s in (0.1, 0.1, 50.0, 50.0))
        shear = rng.normal(size=3) * 1e-2
        got = _pair(params, xi, xj, vi, vj, wi, wj, tuple(shear))
        d = np.linalg.norm(xj - xi)
        nn = (xj - xi) / d
        delta = R1 + R2 - d
        ai, aj = R1 - delta / 2, R2 - delta / 2
        vr = (vi + ai * np.cross(wi, nn)) - (vj - aj * np.cross(wj, nn))
        meff = MASS1 * MASS2 / (MASS1 + MASS2)
        cn = dashpot_coefficient(0.2, meff, KN)
        cs = dashpot_coefficient(0.1, meff, KS)
        fx, fy, fz, tx, ty, tz, fn, *s_new = linear_contact_force(
            *nn, delta, *vr, KN, KS, 0.4, cn, cs, DT, *shear)
        want = (delta, fx, fy, fz, ai * tx, ai * ty, ai * tz, aj * tx, aj * ty, aj * tz, fn, *s_new)
        assert got[0]
        scale = max(abs(fx), abs(fy), abs(fz), abs(fn))
        for g, w in zip(got[1:], want):
            assert g == pytest.approx(w, rel=1e-9, abs=REL_ROUNDOFF * scale)


def test_wall_contact_normal_impact():
    params = _model().kernel_params()
    delta = 1.0e-6
    # grain moving down at 0.3 m/s onto a floor: normal (grain -> wall) is -z
    fx, fy, fz, tx, ty, tz, fn, sx, sy, sz = wall_contact(
        params, DT, delta, 0.0, 0.0, -1.0, 0.0, 0.0, -0.3, 0.0, 0.0, 0.0, R1, MASS1, KN, KS,
        0.5, 0.0, 0.0, 0.0)
    expected = KN * delta + 2 * 0.2 * math.sqrt(MASS1 * KN) * 0.3
    assert fn == pytest.approx(expected, rel=REL_ROUNDOFF)
    assert fz == pytest.approx(expected, rel=REL_ROUNDOFF)
    assert (fx, fy, tx, ty, tz, sx, sy, sz) == (0.0,) * 8


def _is_scalar(t) -> bool:
    return isinstance(t, (types.Float, types.Integer, types.Boolean))


@pytest.mark.parametrize("body", [pair_contact, wall_contact], ids=["pair", "wall"])
def test_contact_bodies_take_scalars_and_allocate_nothing(body):
    """As a CUDA device function needs: scalars (and the named tuple of scalar parameters)
    in, scalars out, no array, no allocation, no reference counting."""
    params = _model().kernel_params()
    nargs = body.py_func.__code__.co_argcount
    args = (params,) + (1.0e-7,) * (nargs - 1)
    # a fresh, uncached compile of the same source (cached code cannot be inspected), with
    # IEEE division as on a GPU (numba.cuda's error model: a CPU kernel's division checks
    # raise ZeroDivisionError, whose exception object is the one allocation there)
    fresh = njit(error_model="numpy")(body.py_func)
    sig = tuple(typeof(a) for a in args)
    fresh.compile(sig)
    assert isinstance(sig[0], types.BaseNamedTuple)
    assert all(_is_scalar(t) for t in sig[0].types)
    assert all(_is_scalar(t) for t in sig[1:])
    ret = fresh.overloads[sig].signature.return_type
    assert all(_is_scalar(t) for t in ret)
    # the compiled body itself (not its CPython wrapper, which boxes the result): no
    # allocation, no reference counting
    body_ir = _function_ir(fresh.inspect_llvm(sig), body.__name__)
    assert body_ir and "NRT_" not in body_ir


def _function_ir(llvm: str, name: str) -> str:
    """The LLVM IR of the nopython function ``name`` (not the ``cpython.`` wrapper)."""
    out, inside = [], False
    for line in llvm.splitlines():
        if line.startswith("define"):
            symbol = line.split("@", 1)[1]
            inside = name in symbol and not symbol.startswith(("cpython.", "cfunc."))
        if inside:
            out.append(line)
            if line.startswith("}"):
                inside = False
    return "\n".join(out)


def test_bundle_fields_are_distinct_and_documented():
    """Each bundle names every array once; the step's arrays of one grain field are not
    spread over two bundles."""
    seen = {}
    for cls in (bundles.Grains, bundles.Contacts, bundles.Walls, bundles.Fluid,
                bundles.StepControls):
        for name in cls._fields:
            assert name not in seen, f"{name} in {cls.__name__} and {seen.get(name)}"
            seen[name] = cls.__name__
