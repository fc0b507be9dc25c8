"""PostureController FMU: the Robot III posture controller (controller/c API, r3pc_) as FMI 2.0/3.0 CS.

Variables come from :mod:`controller.interface` (names, sizes, units, starts, ranges, descriptions are
not retyped here): inputs = ``INPUTS`` without ``dt``, starting at the standing input
(``interface.standing_input``: the nominal pose of the description), tunable parameters = ``PARAMS``, outputs =
``OUTPUTS`` (``status`` as Integer, the bits of :class:`controller.interface.Status`).

Sampling (docs/controller.md, step 11): every ``doStep(t, h)`` calls ``r3pc_step`` once with the inputs
as set before the call and ``dt = h``, the communication step size.  The controller keeps its own sample
clock in its memory and recomputes its outputs only when ``sample_period`` has elapsed (status bit
``NEW_SAMPLE``), holding them otherwise, whatever the importer's step.  Outputs after ``doStep(t, h)`` are
those of the controller call at the start of the step (inputs sampled at ``t``): no direct feed-through,
outputs are ``discrete`` with ``initial="exact"`` start values until the first step.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from controller.description import load_robot
from controller.interface import INPUTS, OUTPUTS, PARAMS, Signal, layout, standing_input
from fmus.model_description import FmuSpec
from fmus.variables import FmuVariable, VariableTableError

HERE = Path(__file__).resolve().parent

if [s.name for s in INPUTS].count("dt") != 1:
    raise VariableTableError("controller.interface.INPUTS must hold dt once (the FMU feeds the step size there)")

def _standing_inputs() -> tuple[Signal, ...]:
    """INPUTS without dt (in their order), with the standing input (interface.standing_input of the description) as start
    values: the FMU simulated alone, with its inputs left at their starts, stands still."""
    u = standing_input(load_robot())
    lay = layout(INPUTS)
    return tuple(dataclasses.replace(s, start=tuple(float(x) for x in u[lay[s.name]])) for s in INPUTS if s.name != "dt")


TABLE: tuple[FmuVariable, ...] = (
    tuple(FmuVariable(s, "input", "continuous") for s in _standing_inputs())
    + tuple(FmuVariable(s, "parameter", "tunable") for s in PARAMS)
    + tuple(FmuVariable(s, "output", "discrete", "Integer" if s.name == "status" else "Real", "exact")
            for s in OUTPUTS)
)

SPEC = FmuSpec(
    model_identifier="PostureController",
    description="Robot III posture controller (Nelson & Quinn): pose estimate from the feet, virtual model, "
                "load distribution (eqs. 16-18), joint torques and valve duty cycles; sampled at "
                "sample_period with sample-and-hold",
    table=TABLE,
    stop_time=2.0,
    step_size=1e-3,
)

MODEL_FILES = (HERE / "r3fmu_model.h", HERE / "posture_model.c")


def model_sources(force: bool = False) -> tuple[list[Path], list[Path]]:
    """Build the controller's C (``controller.codegen.build``) and return (plain C + headers, generated C).

    The files are copied into ``fmus/build/deps/PostureController/`` while holding the controller build's
    file lock, so a concurrent controller rebuild cannot remove them under the FMU build.
    """
    from controller import codegen
    from controller.build_lock import build_lock

    from fmus import snapshot

    for _ in range(3):  # another process may rebuild between build() and taking the lock
        build_dir = codegen.build(force=force)
        with build_lock(build_dir):
            src = codegen.sources(build_dir)
            if not all(Path(f).is_file() for f in (*src.handwritten, *src.generated)):
                continue
            plain, generated = snapshot.snapshot_sources("PostureController", src)
            return list(MODEL_FILES) + plain, generated
    raise FileNotFoundError(f"controller C sources missing under {codegen.BUILD_DIR} after 3 builds")
