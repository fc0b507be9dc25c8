"""Snapshots of a dependency's C sources for the FMU build, taken under the dependency's build lock.

The controller and pneumatics builds may regenerate (delete and rewrite) their outputs at any time when
another process builds them; the FMU build copies what it needs into ``fmus/build/deps/<FMU>/`` while
holding that build's file lock (``controller.build_lock.build_lock`` on the dependency's build folder),
then stages from the copies.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Sequence

from controller.cgen_toolchain import CSources

DEPS_DIR = Path(__file__).resolve().parent / "build" / "deps"


def snapshot_sources(fmu: str, src: CSources) -> tuple[list[Path], list[Path]]:
    """The FMU build's copies of a library's C sources (call it under the library's build lock): (the
    hand-written C and every header of its include folders, the generated C). One helper for every FMU
    that embeds one of the project's C libraries."""
    headers = sorted({h for d in src.include_dirs for h in Path(d).glob("*.h")}, key=lambda p: (p.name, str(p)))
    plain = copy(fmu, list(src.handwritten) + headers)
    generated = copy(fmu, list(src.generated))
    return plain, generated


def copy(fmu: str, files: Sequence[Path]) -> list[Path]:
    """Copy ``files`` into ``DEPS_DIR/fmu/`` (atomic per file); returns the copies in the same order."""
    dest = DEPS_DIR / fmu
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for f in files:
        f = Path(f)
        target = dest / f.name
        tmp = dest / f".{f.name}.{os.getpid()}.tmp"
        shutil.copyfile(f, tmp)
        os.replace(tmp, target)
        out.append(target)
    return out
