"""erodem: CFD-DEM simulator of internal erosion (suffusion) in granular soil.

DEM grains (rigid spheres, linear contact model) two-way coupled to a coarse-grid,
volume-averaged Navier-Stokes model of the pore water. SI units throughout.

Importing erodem changes nothing in the process (no environment variable, no thread
count): the ``erodem`` command prefers Numba's OpenMP threading layer for its own
process (:mod:`erodem.cli`), and a run or a packing sets the Numba thread count only
while it runs (:mod:`erodem.threads`).
"""

__version__ = "0.1.0"
