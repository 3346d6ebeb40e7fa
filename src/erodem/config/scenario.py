"""Scenario files (TOML): validated eagerly, frozen, printable into every output.

A scenario names the specimen (generated from a grading, or loaded from a file),
the DEM and fluid parameters, the coupling interval, the hydraulic-gradient
schedule and the output intervals. Every key has a unit in its description and
a closed set of allowed values; unknown keys are rejected with the closest valid
key. :func:`load_scenario` raises :class:`ScenarioError` whose message lists
every problem as ``section.key = value: what is allowed``.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from erodem.units import (
    DEFAULT_EFFECTIVE_MODULUS_PA,
    DEFAULT_FRICTION,
    DEFAULT_STIFFNESS_RATIO,
    QUARTZ_DENSITY_KG_M3,
    WATER_DENSITY_KG_M3,
    WATER_VISCOSITY_PA_S,
)

#: relative tolerance when checking fluid.timestep = coupling.interval x dem.timestep
TIMESTEP_CONSISTENCY_RTOL = 1e-9


class ScenarioError(ValueError):
    """An invalid scenario; the message names each bad key, its value and what is allowed."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class Container(_Section):
    diameter: PositiveFloat = Field(description="inner diameter of the cylinder [m]")
    height: PositiveFloat = Field(description="sample height to fill [m]")


class GradingFraction(_Section):
    """One fraction: a single ``diameter`` or a range ``diameter_min``..``diameter_max`` [m]."""

    mass_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = Field(description="share of the solid mass [-]")
    diameter: PositiveFloat | None = Field(None, description="single grain diameter [m]")
    diameter_min: PositiveFloat | None = Field(None, description="smallest diameter of a range [m]")
    diameter_max: PositiveFloat | None = Field(None, description="largest diameter of a range [m]")
    distribution: Literal["uniform", "log-uniform"] = "uniform"

    @model_validator(mode="after")
    def _one_size_form(self):
        single = self.diameter is not None
        ranged = self.diameter_min is not None or self.diameter_max is not None
        if single == ranged:
            raise ValueError("give either 'diameter' or both 'diameter_min' and 'diameter_max'")
        if ranged and (self.diameter_min is None or self.diameter_max is None):
            raise ValueError("a range needs both 'diameter_min' and 'diameter_max'")
        if ranged and not self.diameter_min < self.diameter_max:
            raise ValueError(
                f"diameter_min = {self.diameter_min} must be < diameter_max = {self.diameter_max}"
            )
        return self


class Packing(_Section):
    """Packing parameters, passed to the specimen generator as they are."""

    model_config = ConfigDict(extra="allow", frozen=True)


class Sample(_Section):
    """Either generate (container, grading, density, porosity) or load (``file``)."""

    file: str | None = Field(None, description="specimen HDF5 or grain CSV (x, y, z, radius[, fraction])")
    container: Container | None = None
    grading: list[GradingFraction] | None = None
    density: PositiveFloat = Field(QUARTZ_DENSITY_KG_M3, description="grain density [kg m-3]")
    porosity: Annotated[float, Field(gt=0.0, lt=1.0)] | None = Field(None, description="target porosity [-]")
    packing: Packing | None = None

    @model_validator(mode="after")
    def _generate_or_load(self):
        if self.file is None:
            missing = [k for k in ("container", "grading", "porosity") if getattr(self, k) is None]
            if missing:
                raise ValueError(
                    f"to generate a specimen give {', '.join(missing)}; or give 'file' to load one"
                )
            total = sum(f.mass_fraction for f in self.grading)
            if abs(total - 1.0) > 1e-6:
                raise ValueError(f"grading mass fractions sum to {total:.6g}; they must sum to 1")
        elif self.container is None and not str(self.file).endswith((".h5", ".hdf5")):
            raise ValueError("a grain CSV carries no container: give 'container' (diameter, height)")
        return self


class Dem(_Section):
    timestep: PositiveFloat = Field(2e-7, description="DEM time step [s]")
    effective_modulus: PositiveFloat = Field(DEFAULT_EFFECTIVE_MODULUS_PA, description="E* [Pa]")
    stiffness_ratio: PositiveFloat = Field(DEFAULT_STIFFNESS_RATIO, description="kappa* = kn/ks [-]")
    friction: NonNegativeFloat = Field(DEFAULT_FRICTION, description="grain friction coefficient [-]")
    wall_friction: NonNegativeFloat = Field(DEFAULT_FRICTION, description="wall friction coefficient [-]")
    local_damping: Annotated[float, Field(ge=0.0, lt=1.0)] = Field(0.0, description="Cundall alpha [-]")
    normal_damping: Annotated[float, Field(ge=0.0, lt=1.0)] = Field(0.0, description="beta_n [-]")
    shear_damping: Annotated[float, Field(ge=0.0, lt=1.0)] = Field(0.0, description="beta_s [-]")
    fixed: bool = Field(False, description="grains do not move (fixed-bed permeability runs)")
    force_timestep: bool = Field(False, description="run even above the critical time step")
    threads: Annotated[int, Field(ge=1)] | None = Field(None, description="Numba threads")


class Fluid(_Section):
    cell_size: PositiveFloat = Field(5e-3, description="edge of the cubic fluid cells [m]")
    density: PositiveFloat = Field(WATER_DENSITY_KG_M3, description="rho_f [kg m-3]")
    viscosity: PositiveFloat = Field(WATER_VISCOSITY_PA_S, description="mu_f [Pa s]")
    timestep: PositiveFloat | None = Field(None, description="fluid step [s]; = interval x DEM step")
    porosity_method: Literal["exact", "polyhedron", "centroid"] = "exact"
    headroom: NonNegativeFloat = Field(0.02, description="grain-free column above the sample [m]")
    mode: Literal["transient", "darcy"] = "transient"


class Coupling(_Section):
    interval: Annotated[int, Field(ge=1)] = Field(100, description="DEM steps per fluid step")
    porosity_rate: Literal["implicit", "exchange", "none"] = Field(
        "implicit", description="how grain motion enters the fluid's dn/dt (docs/fluid.md section 8)"
    )
    porosity_filter_time: NonNegativeFloat | None = Field(
        None, description="[s] low-pass filter on the porosity the fluid sees; default 5 fluid steps, 0 = off"
    )


class ConstantGradient(_Section):
    kind: Literal["constant"]
    value: NonNegativeFloat = Field(description="hydraulic gradient i [-]")


class StepGradient(_Section):
    """i = start + step * floor(t / period)."""

    kind: Literal["steps"]
    start: NonNegativeFloat
    step: float
    period: PositiveFloat = Field(description="[s]")


class TableGradient(_Section):
    """Piecewise-linear i(t) through (time, value) points; constant outside."""

    kind: Literal["table"]
    time: list[NonNegativeFloat] = Field(min_length=1, description="[s], increasing")
    value: list[NonNegativeFloat] = Field(min_length=1)

    @model_validator(mode="after")
    def _table(self):
        if len(self.time) != len(self.value):
            raise ValueError(f"time has {len(self.time)} entries but value has {len(self.value)}")
        if any(b <= a for a, b in zip(self.time, self.time[1:])):
            raise ValueError("time must be strictly increasing")
        return self


Gradient = Annotated[Union[ConstantGradient, StepGradient, TableGradient], Field(discriminator="kind")]


class Loading(_Section):
    gradient: Gradient
    duration: PositiveFloat = Field(description="simulated time [s]")


class Output(_Section):
    interval: PositiveFloat = Field(1e-3, description="time between series rows [s]")
    snapshot_interval: PositiveFloat = Field(1e-2, description="time between 3-D snapshots [s]")
    checkpoint_interval: PositiveFloat = Field(1e-2, description="time between checkpoints [s]")
    measurement_radius: PositiveFloat | None = Field(
        None, description="radius of the 3 measurement spheres [m]; default 0.4 x diameter"
    )


class Scenario(_Section):
    name: str = "erodem run"
    seed: Annotated[int, Field(ge=0)] = 1
    sample: Sample
    dem: Dem = Dem()
    fluid: Fluid = Fluid()
    coupling: Coupling = Coupling()
    loading: Loading
    output: Output = Output()

    @model_validator(mode="after")
    def _consistent_steps(self):
        expected = self.coupling.interval * self.dem.timestep
        if self.fluid.timestep is not None and not math.isclose(
            self.fluid.timestep, expected, rel_tol=TIMESTEP_CONSISTENCY_RTOL
        ):
            raise ValueError(
                f"fluid.timestep = {self.fluid.timestep:g} s must equal coupling.interval x "
                f"dem.timestep = {self.coupling.interval} x {self.dem.timestep:g} = {expected:g} s"
            )
        return self

    @property
    def fluid_timestep(self) -> float:
        """The fluid step [s] (interval x DEM step)."""
        return self.coupling.interval * self.dem.timestep

    def to_toml_dict(self) -> dict:
        return self.model_dump(mode="json", exclude_none=True)


# ------------------------------------------------------------------ loading
def load_scenario(source: str | Path | dict) -> Scenario:
    """Read and validate a scenario (a TOML path, TOML text or a dict)."""
    if isinstance(source, dict):
        data = source
        where = "scenario"
    else:
        path = Path(source)
        where = str(path)
        if not path.exists():
            raise ScenarioError(f"{where}: no such file")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as err:
            raise ScenarioError(f"{where}: not valid TOML: {err}") from None
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_explain(err, where)) from None


def parse_scenario_text(text: str) -> Scenario:
    """Validate a scenario given as TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"scenario: not valid TOML: {err}") from None
    return load_scenario(data)


def _explain(err: ValidationError, where: str) -> str:
    lines = [f"{where}: {err.error_count()} problem(s)"]
    for e in err.errors():
        loc = _clean_loc(e["loc"])
        value = e.get("input")
        if e["type"] == "extra_forbidden":
            key = str(e["loc"][-1])
            hint = _closest(key, e["loc"][:-1])
            lines.append(f"  {loc} = {value!r}: unknown key{hint}")
        elif e["type"] == "missing":
            lines.append(f"  {loc}: required key is missing")
        else:
            msg = e["msg"].removeprefix("Value error, ")
            if not loc:
                lines.append(f"  {msg}")
            elif isinstance(value, (dict, list)):
                lines.append(f"  {loc}: {msg}")
            else:
                lines.append(f"  {loc} = {value!r}: {msg}")
    return "\n".join(lines)


def _clean_loc(loc) -> str:
    parts = []
    for p in loc:
        if isinstance(p, int):
            parts[-1] = f"{parts[-1]}[{p}]" if parts else f"[{p}]"
        elif p in ("constant", "steps", "table") and parts and parts[-1] == "gradient":
            continue
        else:
            parts.append(str(p))
    return ".".join(parts)


_SECTION_MODELS = {
    "": Scenario, "sample": Sample, "dem": Dem, "fluid": Fluid, "coupling": Coupling,
    "loading": Loading, "output": Output, "container": Container, "grading": GradingFraction,
}


def _closest(key: str, parent) -> str:
    names = [str(p) for p in parent if not isinstance(p, int)]
    section = names[-1] if names else ""
    if section in ("constant", "steps", "table"):
        model = {"constant": ConstantGradient, "steps": StepGradient, "table": TableGradient}[section]
    else:
        model = _SECTION_MODELS.get(section)
    if model is None:
        return ""
    allowed = list(model.model_fields)
    close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
    if close:
        return f"; did you mean {close[0]!r}?"
    return f"; allowed keys: {', '.join(allowed)}"
