"""The plain C importer fmus/harness/r3fmu_harness.c for the FMU tests: compiled for Linux (gcc, dlopen) or
Windows (mingw-w64, LoadLibrary; run under wine), and its arguments for one FMU binary."""
from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import fmpy
from fmpy import read_model_description

from controller import cgen_toolchain as tc
from fmus.build import PKG_DIR

from _fmu_support import fmu_file

HARNESS = PKG_DIR / "harness" / "r3fmu_harness.c"
FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"
#: platform -> (binaries folder of FMI 2, of FMI 3, library extension)
BIN = {"linux": ("linux64", "x86_64-linux", ".so"), "windows": ("win64", "x86_64-windows", ".dll")}


def harness_binary(out_dir: Path, platform: str = "linux") -> Path:
    """Compile the harness (strict warnings) into out_dir: a Linux program or a win64 .exe."""
    if platform == "linux":
        exe = out_dir / "r3fmu_harness"
        cmd = [tc.HOST_CC, *tc.STRICT, "-O1", "-g", "-I", str(FMI_HEADERS), str(HARNESS), "-o", str(exe), "-ldl",
               *tc.LIBM]
    else:
        exe = out_dir / "r3fmu_harness.exe"
        cmd = [tc.MINGW_CC, *tc.STRICT, "-O1", "-I", str(FMI_HEADERS), str(HARNESS), "-o", str(exe),
               *tc.MINGW_LINK, *tc.LIBM]
    subprocess.run(cmd, check=True)
    return exe


def harness_args(name: str, version: int, out_dir: Path, platform: str = "linux") -> list[str]:
    """[library, version, token, in_vr0, n_in, out_vr0, n_out] for the FMU's binary of ``platform`` (inputs are
    a contiguous value-reference block, see fmus/variables.py; the outputs read are the first contiguous
    block of Real outputs: the PostureController's Integer ``status`` ends it, the outputs after it, the
    walking ones, are compared by tests/test_fmu_equivalence.py)."""
    path = fmu_file(name, version)
    md = read_model_description(str(path))
    folder = out_dir / f"{name}{version}"
    if not folder.exists():
        with zipfile.ZipFile(path) as z:
            z.extractall(folder)
    d2, d3, ext = BIN[platform]
    lib = folder / "binaries" / (d2 if version == 2 else d3) / f"{name}{ext}"
    ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
    assert ins == list(range(ins[0], ins[0] + len(ins))) if ins else True  # WrenchSchedule: no inputs
    n_block = next((k for k in range(1, len(outs)) if outs[k] != outs[0] + k), len(outs))
    outs = outs[:n_block]
    return [str(lib), str(version), md.guid, str(ins[0] if ins else 1), str(len(ins)), str(outs[0]), str(len(outs))]
