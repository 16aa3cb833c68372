"""Loading the Digit v3 MJCF and adapting it for MJX at load time (``mujoco.MjSpec``).

The shipped model (``digit-v3.xml``, MIT licence) does not load into MJX: it lists 21 explicit
contact pairs, several of them cylinder-box (arms vs torso) which MJX cannot collide.  The
adaptation keeps the two foot-floor pairs (box-plane, up to 4 contacts each; the only contacts
walking needs), drops every other pair, and sets the integrator options.  Nothing else changes:
masses, the six ``connect`` closed chains, the shin and heel springs and the 20 motors are
those of the file.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import mujoco

from zonojax._checks import finite_real, static_bool, static_int

ENV_VAR = "ZONOJAX_DIGIT_MODEL"

#: Contact pairs kept by :func:`adapt_spec` (geom1, geom2); all other pairs are dropped.
KEPT_PAIRS = (("right-foot", "floor"), ("left-foot", "floor"))


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Load-time options.

    ``timestep`` 1 ms (1 kHz physics; the file's 0.5 ms halves throughput and the stability
    study in docs/fullorder.md found 1 ms stable), Newton solver with few iterations (MJX runs
    a fixed number of iterations, so this is its cost knob).

    Checked at construction: ``timestep`` a finite number > 0 (s), ``iterations`` and
    ``ls_iterations`` ints >= 1, ``solver`` ``"newton"`` or ``"cg"``,
    ``keep_toe_rod_contacts`` a bool (``ValueError`` / ``TypeError`` naming the field).
    """

    timestep: float = 0.001
    iterations: int = 4
    ls_iterations: int = 8
    solver: str = "newton"  # "newton" | "cg"
    keep_toe_rod_contacts: bool = False

    def __post_init__(self):
        owner = "ModelConfig"
        set_ = lambda name, v: object.__setattr__(self, name, v)  # frozen
        set_("timestep", finite_real(owner, "timestep", self.timestep, lo=0.0, strict=True))
        set_("iterations", static_int(owner, "iterations", self.iterations, lo=1))
        set_("ls_iterations", static_int(owner, "ls_iterations", self.ls_iterations, lo=1))
        if self.solver not in ("newton", "cg"):
            raise ValueError(f"{owner}: solver must be 'newton' or 'cg', got {self.solver!r}")
        set_("keep_toe_rod_contacts", static_bool(owner, "keep_toe_rod_contacts",
                                           self.keep_toe_rod_contacts))


def resolve_model_path(path: str | os.PathLike | None = None) -> Path:
    """The MJCF path: ``path`` if given, else ``$ZONOJAX_DIGIT_MODEL``; clear errors otherwise."""
    if path is None:
        path = os.environ.get(ENV_VAR)
        if not path:
            raise FileNotFoundError(
                f"no Digit model given: pass --digit-model PATH or set {ENV_VAR} to digit-v3.xml"
            )
    p = Path(path).expanduser()
    if not p.is_file():
        raise FileNotFoundError(
            f"Digit model not found at {str(p)!r} (from --digit-model or {ENV_VAR})"
        )
    return p


def load_spec(path: str | os.PathLike | None = None) -> mujoco.MjSpec:
    """Parse the MJCF into an ``MjSpec`` (``ValueError`` if it is not a valid Digit model)."""
    p = resolve_model_path(path)
    try:
        spec = mujoco.MjSpec.from_file(str(p))
    except Exception as err:  # mujoco raises its own error types for parse failures
        raise ValueError(f"could not parse Digit model {str(p)!r}: {err}") from err
    names = {g.name for g in spec.geoms}
    missing = [g for pair in KEPT_PAIRS for g in pair if g not in names]
    if missing:
        raise ValueError(f"{str(p)!r} is not the Digit v3 model: geoms {missing} missing")
    return spec


def adapt_spec(spec: mujoco.MjSpec, config: ModelConfig = ModelConfig()) -> mujoco.MjSpec:
    """Adapt in place for MJX: keep foot-floor pairs, drop the rest, set solver options."""
    keep = set(KEPT_PAIRS)
    if config.keep_toe_rod_contacts:
        for side in ("left", "right"):
            for rod in ("a", "b"):
                keep.add((f"{side}-leg-toe-{rod}-rod", "floor"))
    for pair in list(spec.pairs):
        if (pair.geomname1, pair.geomname2) not in keep:
            spec.delete(pair)
    spec.option.timestep = config.timestep
    spec.option.iterations = config.iterations
    spec.option.ls_iterations = config.ls_iterations
    spec.option.solver = (
        mujoco.mjtSolver.mjSOL_NEWTON if config.solver == "newton" else mujoco.mjtSolver.mjSOL_CG
    )
    # MJX ignores lights/cameras for physics; keep them (rendering uses them).
    return spec


def load_model(
    path: str | os.PathLike | None = None, config: ModelConfig = ModelConfig()
) -> mujoco.MjModel:
    """Load and adapt the Digit v3 model; returns a compiled C ``MjModel``."""
    spec = adapt_spec(load_spec(path), config)
    return spec.compile()


def load_raw_model(path: str | os.PathLike | None = None) -> mujoco.MjModel:
    """The model exactly as shipped (for comparisons)."""
    return load_spec(path).compile()
