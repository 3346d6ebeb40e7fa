"""The reference machine a target in minutes is read on (issue 24): these 2-core VMs drift
2-3x from day to day, so a wall time T measured beside LAMMPS's 40k case on 2 ranks at R
particle-steps per second (``bash ../shared/peers/lammps/run.sh 40k 2``, the same hour)
reads T x R / :data:`REFERENCE_LAMMPS_RATE` there."""

#: LAMMPS 40k on 2 ranks in the quiet session of 2026-12-15 [particle-steps/s]
REFERENCE_LAMMPS_RATE = 1.4e7


def normalised_line(seconds: float, lammps_rate: float, what: str = "wall time") -> str:
    """One printed line: ``seconds`` [s] read on the reference machine."""
    factor = lammps_rate / REFERENCE_LAMMPS_RATE
    return (f"{what} on the reference machine (LAMMPS 40k 2 ranks {lammps_rate:.4g} now / "
            f"{REFERENCE_LAMMPS_RATE:.2g}, x{factor:.3f}): {seconds * factor:.1f} s = "
            f"{seconds * factor / 60:.1f} min")
