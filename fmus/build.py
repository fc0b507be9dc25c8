"""Build driver: stage, compile and zip the robot3 FMUs (FMI 2.0 and 3.0 Co-Simulation).

For each FMU (a sub-package of :mod:`fmus` with ``SPEC`` and ``model_sources()``) and FMI version this
writes ``fmus/build/fmi<v>/<Name>.fmu`` containing

- ``modelDescription.xml`` generated from the variable table (:mod:`fmus.model_description`);
- ``sources/``: every C source and header flat in one folder (the official FMI headers shipped with
  fmpy, the shared glue ``fmus/c``, the FMU's model hooks, the wrapped C API and its generated code, the
  generated ``r3fmu_vars.h/.c``), listed in FMI 2 ``<SourceFiles>`` or FMI 3 ``sources/buildDescription.xml``
  and compiling with no preprocessor definitions (``python -m fmpy compile`` rebuilds the binary);
- ``binaries/linux64`` (FMI 2) or ``binaries/x86_64-linux`` (FMI 3) built with gcc, and ``win64`` /
  ``x86_64-windows`` cross-compiled with ``x86_64-w64-mingw32-gcc`` when that compiler is on the PATH,
  all with the project's flags (``controller.cgen_toolchain``: STRICT, HOST_OPT and HIDDEN, GENERATED_EXTRA only for
  CasADi-generated files); the Linux binaries force-include ``PORTABLE_LINUX``'s header so that they need
  nothing newer than glibc 2.17 (``MAX_GLIBC``).

The GUID / instantiation token is the SHA-256 of the modelDescription (token blanked) and every source
file, so any change of table or code changes it.  A stamp with that hash skips an up-to-date FMU; a file
lock serialises concurrent builds (pytest-xdist).
"""
from __future__ import annotations

import hashlib
import importlib
import os
import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import fmpy

from controller import cgen_toolchain as tc
from controller.build_lock import build_lock
from fmus import ccode
from fmus.model_description import (FmuSpec, fmi2_model_description, fmi3_build_description,
                                    fmi3_model_description, token_from_hash)

PKG_DIR = Path(__file__).resolve().parent
BUILD_DIR = PKG_DIR / "build"
GLUE_DIR = PKG_DIR / "c"
FMI_HEADERS_DIR = Path(fmpy.__file__).resolve().parent / "c-code"
FMU_NAMES: tuple[str, ...] = ("PostureController", "PneumaticActuators", "WrenchSchedule")
VERSIONS: tuple[int, ...] = (2, 3)
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
GLUE_FILES = {2: ("r3fmu_glue.h", "r3fmu_core.c", "r3fmu_fmi2.c"), 3: ("r3fmu_glue.h", "r3fmu_core.c", "r3fmu_fmi3.c")}
PLATFORMS = {  # name -> (compiler, FMI 2 folder, FMI 3 folder, extension, extra compile, extra link)
    "linux": (tc.HOST_CC, "linux64", "x86_64-linux", ".so", tuple(tc.HOST_OPT + tc.PIC + tc.PORTABLE_LINUX),
              tuple(tc.LIBM)),
    "windows": (tc.MINGW_CC, "win64", "x86_64-windows", ".dll", tuple(tc.HOST_OPT), tuple(tc.MINGW_LINK + tc.LIBM)),
}
TOKEN_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"


class FmuBuildError(RuntimeError):
    """Building an FMU failed (message names the FMU, the step and the command or file)."""


@dataclass(frozen=True)
class Staged:
    """A staged FMU folder ready to be compiled and zipped."""

    name: str
    version: int
    root: Path
    token: str
    sources: tuple[str, ...]  # C files, relative to sources/
    generated: tuple[str, ...]  # of those, the CasADi-generated ones


def fmu_module(name: str):
    """The sub-package ``fmus.<name>`` (with ``SPEC`` and ``model_sources``)."""
    if name not in FMU_NAMES:
        raise FmuBuildError(f"unknown FMU {name!r}; known: {FMU_NAMES}")
    return importlib.import_module(f"fmus.{name}")


def fmu_path(name: str, version: int, build_dir: Path = BUILD_DIR) -> Path:
    """Where ``robot3 build`` puts the FMU."""
    return build_dir / f"fmi{version}" / f"{name}.fmu"


def _collect(name: str, version: int, plain: Sequence[Path], generated: Sequence[Path]) -> dict[str, Path]:
    files: dict[str, Path] = {}
    for p in [FMI_HEADERS_DIR / h for h in FMI_HEADERS[version]] + [GLUE_DIR / g for g in GLUE_FILES[version]] \
            + list(plain) + list(generated):
        p = Path(p)
        if not p.is_file():
            raise FmuBuildError(f"{name}: source file {p} is missing (did the dependency's build run?)")
        if p.name in files and files[p.name] != p:
            raise FmuBuildError(f"{name}: two sources named {p.name}: {files[p.name]} and {p}; rename one")
        files[p.name] = p
    return files


def stage(spec: FmuSpec, version: int, plain: Sequence[Path], generated: Sequence[Path], root: Path) -> Staged:
    """Write modelDescription.xml and sources/ of one FMU into ``root`` (emptied first)."""
    name = spec.model_identifier
    files = _collect(name, version, plain, generated)
    c_files = sorted([n for n in files if n.endswith(".c")] + ["r3fmu_vars.c"])
    scalars = spec.scalars
    header = ccode.vars_header(name, scalars)

    def texts(token: str) -> tuple[bytes, bytes, bytes | None]:
        vars_c = ccode.vars_source(name, scalars, token).encode()
        if version == 2:
            md = fmi2_model_description(spec, token, c_files)
            return md, vars_c, None
        return fmi3_model_description(spec, token), vars_c, fmi3_build_description(spec, c_files)

    h = hashlib.sha256()
    md0, vars0, bd0 = texts(TOKEN_PLACEHOLDER)
    for blob in (md0, vars0, bd0 or b"", header.encode()):
        h.update(hashlib.sha256(blob).digest())
    for n in sorted(files):
        h.update(n.encode() + b"\0" + hashlib.sha256(files[n].read_bytes()).digest())
    token = token_from_hash(h.digest())
    md, vars_c, bd = texts(token)

    if root.exists():
        shutil.rmtree(root)
    src = root / "sources"
    src.mkdir(parents=True)
    for n, p in files.items():
        shutil.copyfile(p, src / n)
    (src / "r3fmu_vars.h").write_text(header)
    (src / "r3fmu_vars.c").write_bytes(vars_c)
    if bd is not None:
        (src / "buildDescription.xml").write_bytes(bd)
    (root / "modelDescription.xml").write_bytes(md)
    gen = tuple(sorted(Path(g).name for g in generated))
    return Staged(name, version, root, token, tuple(c_files), gen)


def compile_binary(st: Staged, platform: str) -> Path:
    """Compile the staged sources into binaries/<platform folder>/<Name><ext>; returns the binary."""
    cc, d2, d3, ext, cflags, lflags = PLATFORMS[platform]
    out_dir = st.root / "binaries" / (d2 if st.version == 2 else d3)
    out_dir.mkdir(parents=True, exist_ok=True)
    obj_dir = st.root.parent / f"{st.root.name}.obj.{platform}"
    if obj_dir.exists():
        shutil.rmtree(obj_dir)
    obj_dir.mkdir(parents=True)
    src = st.root / "sources"
    objs = []
    procs = []
    for c in st.sources:
        o = obj_dir / (Path(c).stem + ".o")
        extra = tc.GENERATED_EXTRA if c in st.generated else ()
        cmd = [cc, *tc.STRICT, *tc.HIDDEN, *cflags, *extra, "-I", str(src), "-c", str(src / c), "-o", str(o)]
        procs.append((cmd, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)))
        objs.append(str(o))
    for cmd, p in procs:
        out, _ = p.communicate()
        if p.returncode != 0:
            raise FmuBuildError(f"{st.name} FMI {st.version} ({platform}): compile failed: {' '.join(cmd)}\n{out}")
    binary = out_dir / f"{st.name}{ext}"
    cmd = [cc, "-shared", *cflags, "-o", str(binary), *objs, *lflags]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise FmuBuildError(f"{st.name} FMI {st.version} ({platform}): link failed: {' '.join(cmd)}\n{r.stdout}{r.stderr}")
    shutil.rmtree(obj_dir)
    return binary


def package(st: Staged, fmu: Path) -> Path:
    """Zip the staged folder into ``fmu`` (modelDescription.xml, binaries/, sources/)."""
    fmu.parent.mkdir(parents=True, exist_ok=True)
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(st.root.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(st.root).as_posix())
    os.replace(tmp, fmu)
    return fmu


def build_fmu(name: str, version: int, force: bool = False, build_dir: Path = BUILD_DIR,
              windows: bool | None = None) -> Path:
    """Build one FMU (dependencies first) unless its stamp is current; returns the .fmu path."""
    if version not in VERSIONS:
        raise FmuBuildError(f"FMI version {version!r} not in {VERSIONS}")
    mod = fmu_module(name)
    plain, generated = mod.model_sources(force=False)
    with build_lock(build_dir):
        fmu = fmu_path(name, version, build_dir)
        st = stage(mod.SPEC, version, plain, generated, build_dir / "stage" / f"fmi{version}" / name)
        win = tc.have_tool(tc.MINGW_CC) if windows is None else windows
        key = hashlib.sha256(f"{st.token} {tc.fingerprint()} {PLATFORMS} win={win}".encode()).hexdigest()
        stamp = fmu.with_suffix(".fmu.stamp")
        if not force and fmu.exists() and stamp.exists() and stamp.read_text() == key:
            return fmu
        compile_binary(st, "linux")
        if win:
            compile_binary(st, "windows")
        package(st, fmu)
        stamp.write_text(key)
        return fmu


def platforms_note() -> str:
    """One line when this machine builds Linux-only FMUs (no mingw-w64 cross compiler), else ''."""
    if tc.have_tool(tc.MINGW_CC):
        return ""
    return (f"{tc.MINGW_CC} not found: the FMUs are Linux-only (no win64 / x86_64-windows binaries); "
            "`apt-get install gcc-mingw-w64-x86-64` adds them")


def build(force: bool = False, names: Sequence[str] = FMU_NAMES, versions: Sequence[int] = VERSIONS,
          build_dir: Path = BUILD_DIR) -> dict[tuple[str, int], Path]:
    """Build every FMU in both FMI versions; returns {(name, version): path}."""
    return {(n, v): build_fmu(n, v, force=force, build_dir=build_dir) for n in names for v in versions}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m fmus.build [--force] [NAME ...]``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m fmus.build", description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", default=list(FMU_NAMES))
    ap.add_argument("--force", action="store_true")
    a = ap.parse_args(argv)
    for (n, v), p in build(force=a.force, names=a.names).items():
        print(f"FMI {v} {n}: {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
