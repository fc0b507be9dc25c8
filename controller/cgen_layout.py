"""Folder layout of the controller's C build and the list of its C sources: a leaf module, imported by
:mod:`controller.codegen` (which writes the folders) and :mod:`controller.target_build` (which links the
bare-metal program from them), so that neither imports the other.

``controller/build/`` (git-ignored) holds ``gen/`` (the double-precision generated C), ``gen_f32/`` (the
single-precision variant for the Cortex-M4F), ``host/``, ``host_f32/``, ``m4/`` and ``target/`` (compiled
products); the hand-written C lives in ``controller/c/``.
"""
from __future__ import annotations

from pathlib import Path

from controller import cgen_toolchain as tc

PKG_DIR = Path(__file__).resolve().parent
C_DIR = PKG_DIR / "c"
BUILD_DIR = PKG_DIR / "build"
FUNCTION_NAME = "r3pc_posture_step"
#: the single-precision target variant (Cortex-M4F) is generated into this sub-folder of a build folder
FLOAT_GEN = "gen_f32"


def sources(build_dir: Path = BUILD_DIR, real: str = "double") -> tc.CSources:
    """The controller library's C sources (after ``controller.codegen.build()``): for the FMU and other
    embedders. ``real`` "float": the single-precision variant (built with the Cortex-M4F products)."""
    gen = build_dir / ("gen" if real == "double" else FLOAT_GEN)
    return tc.CSources(generated=(gen / f"{FUNCTION_NAME}.c",),
                       handwritten=(gen / "r3pc_interface.c", C_DIR / "posture_controller.c"),
                       include_dirs=(gen, C_DIR))
