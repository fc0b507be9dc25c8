"""`robot3 build`: regenerate and compile every build artefact, in dependency order.

Each step is a function of the package that owns the artefact; this module only orders them.
Outputs go to each package's git-ignored ``build/`` folder.
"""
from __future__ import annotations

from typing import Callable


def _pneumatics(force: bool) -> None:
    from pneumatics_modelica_export import build

    build(force=force)


def _controller(force: bool) -> None:
    from controller.codegen import build

    build(force=force)


def _fmus(force: bool) -> None:
    from fmus.build import build, platforms_note

    for (name, version), path in build(force=force).items():
        print(f"  FMI {version} {name}: {path}", flush=True)
    note = platforms_note()
    if note:
        print(f"  {note}", flush=True)


def _plant_fmu(force: bool) -> None:
    from fmus.python_fmu import build

    for (name, version), path in build(force=force).items():
        print(f"  FMI {version} {name}: {path}", flush=True)


# Ordered: the pneumatics export checks the committed actuator curve the controller reads (a stale curve stops
# the build before any controller C is generated from it); the FMUs wrap both C APIs.
STEPS: list[tuple[str, Callable[[bool], None]]] = [
    ("pneumatics", _pneumatics),  # before controller: checks controller/data/actuator_curve.json
    ("controller", _controller),
    ("fmus", _fmus),  # the C FMUs: wrap the controller and pneumatics C APIs; the wrench schedule
    ("plant_fmu", _plant_fmu),  # the Exudyn plant as a Python FMU (pythonfmu3 / pythonfmu)
]


def build_all(force: bool = False, only: list[str] | None = None) -> None:
    """Run every build step (or those named in ``only``) in dependency order."""
    names = [n for n, _ in STEPS]
    for name in only or []:
        if name not in names:
            raise ValueError(f"unknown build step {name!r}; steps are {names}")
    for name, step in STEPS:
        if only and name not in only:
            continue
        print(f"[robot3 build] {name}", flush=True)
        step(force)
