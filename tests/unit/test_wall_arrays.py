"""The walls' packed arrays for the kernels are cached (``WallSet.kernel_arrays``) and packed
again whenever a wall changes: a moved lid, a wall taken off, a screen, a changed friction.
A stale cache would run the step against walls that are no longer there."""

import numpy as np

from erodem.domain.walls import Plane, WallSet


def _fresh(walls: WallSet) -> tuple:
    return (*walls.plane_arrays(), *walls.cylinder_arrays(), walls.plane_pass_radius())


def _same(a: tuple, b: tuple) -> bool:
    return len(a) == len(b) and all(np.array_equal(x, y) and x.dtype == y.dtype for x, y in zip(a, b))


def test_cached_arrays_follow_every_change_of_a_wall():
    walls = WallSet.container(0.016, 0.013)
    first = walls.kernel_arrays()
    assert _same(first, _fresh(walls))
    assert walls.kernel_arrays() is first  # nothing changed: the same arrays

    walls["lid"].point = (0.0, 0.0, 0.011)  # the servo moves the lid down 2 mm
    moved = walls.kernel_arrays()
    assert moved is not first and _same(moved, _fresh(walls))
    assert moved[0][1, 2] == 0.011

    walls.remove("lid")
    assert walls.kernel_arrays()[3].tolist() == [1, 0]
    walls["bottom"].friction = 0.1
    assert walls.kernel_arrays()[2][0] == 0.1
    walls["cylinder"].active = False
    assert walls.kernel_arrays()[7].tolist() == [0]
    walls["bottom"].passes_below = 2e-4  # a screen
    assert walls.kernel_arrays()[8].tolist() == [2e-4, 0.0]
    assert _same(walls.kernel_arrays(), _fresh(walls))


def test_a_wall_given_an_array_is_packed_from_it():
    walls = WallSet([Plane([0, 0, 0], [0, 0, 2], 0.5, "bottom")], [])
    assert walls.planes[0].point == (0.0, 0.0, 0.0) and walls.planes[0].normal == (0.0, 0.0, 1.0)
    walls.kernel_arrays()
    walls.planes[0].point = np.array([0.0, 0.0, 0.004])  # an array, not the tuple the class keeps
    assert walls.kernel_arrays()[0][0, 2] == 0.004
    assert _same(walls.kernel_arrays(), _fresh(walls))
    walls.planes[0].point[2] = 0.006  # changed in place
    assert walls.kernel_arrays()[0][0, 2] == 0.006
