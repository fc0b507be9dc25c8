"""The project's C toolchain: compilers, flags and tool invocations, defined once.

Every C build of the project takes its compilers and flags from here: the controller library (host gcc:
static/shared libraries and programs; arm-none-eabi-gcc for Cortex-M4F), the pneumatics export
(``pneumatics_modelica_export.codegen``) and the FMU binaries (``fmus.build``: gcc for Linux,
x86_64-w64-mingw32-gcc for Windows). Tests and benchmarks import the same names.
"""
from __future__ import annotations

import functools
import hashlib
import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

#: every C file of the project compiles with these (C99, all warnings as errors)
STRICT = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
#: extra flag for CasADi-generated files only (their functions take unused arguments)
GENERATED_EXTRA = ["-Wno-unused-parameter"]
#: the pneumatics library and the FMU binaries (x86-64 Linux and Windows): libm functions do not set errno,
#: which nothing reads, so sqrt is the SSE2 instruction alone (correctly rounded: the same result) instead of
#: the instruction plus a test and a library call for negative arguments; the pneumatics step is about 12 %
#: faster (tests/benchmarks/bench_pneumatics.py)
HOST_OPT = ["-fno-math-errno"]
#: objects of shared libraries and FMU binaries: only the explicitly exported API is visible
HIDDEN = ["-fvisibility=hidden"]
#: position-independent code for ELF shared objects (not used for Windows DLLs)
PIC = ["-fPIC"]
#: libraries every program or shared object links (the generated code calls libm)
LIBM = ["-lm"]
#: Linux binaries shipped to other machines (the FMUs): every file force-includes this header, which binds
#: libm's re-versioned functions to their oldest symbol versions, so they load on glibc >= MAX_GLIBC
GLIBC_COMPAT_HEADER = Path(__file__).with_name("cgen_glibc_compat.h")
PORTABLE_LINUX = ["-include", str(GLIBC_COMPAT_HEADER)]
#: the newest glibc symbol version a shipped Linux binary may need (RHEL/CentOS 7, Ubuntu 18.04 have 2.17+)
MAX_GLIBC = (2, 17)
M4_ARCH = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"]
#: -Os (after STRICT's -O2, so it wins): flash is the scarce resource on the target. The generated code calls
#: each of its functions once: not inlining small or called-once functions keeps the stages' own stack frames,
#: so the deepest call chain, not the sum of the stages, sets the stack (about -0.7 KB). CasADi's helpers
#: (casadi_fmin, casadi_sq, ..., called from thousands of places) are static inline functions (codegen's
#: static_aux/inline_aux options) and are inlined all the same: calling them cost 12 % of the Cortex-M4F
#: step's instructions for 3.7 KB less flash. -fno-math-errno: sqrtf is the FPU's VSQRT alone (correctly
#: rounded, the same result) instead of VSQRT plus a test and a library call that sets errno for negative
#: arguments, which nothing reads
M4_OPT = ["-Os", "-fno-inline-small-functions", "-fno-inline-functions-called-once", "-fno-math-errno",
          "-ffunction-sections", "-fdata-sections"]
#: stack frames and call graph for the size report (controller.codegen's size.json)
M4_ANALYSIS = ["-fstack-usage", "-fcallgraph-info=su"]
#: Cortex-M4F compiles without the analysis files (the bare-metal target program of controller.target_build)
M4_COMPILE = M4_ARCH + STRICT + M4_OPT
#: the Cortex-M4F library and its minimal program: M4_COMPILE plus the stack-usage and call-graph files
M4_FLAGS = M4_COMPILE + M4_ANALYSIS
M4_LINK = M4_ARCH + ["--specs=nano.specs", "--specs=nosys.specs", "-Wl,--gc-sections"]
#: a bare-metal program that brings its own vector table and reset handler (controller/c/target/) links
#: without the C runtime's start files; its memory map is its linker script (-T)
M4_BARE_METAL_LINK = ["-nostartfiles"]
#: a shared object loaded by a host program (libr3pc.so, the pneumatics export's library, the qemu TCG plugin
#: of cosim.target.plugin)
SHARED = ["-shared"]

#: prepended to CasADi-generated C: its entry points are internal to the library that embeds it (CasADi
#: marks them __declspec(dllexport) on Windows, so a DLL embedding it, e.g. an FMU, would export them)
INTERNAL_ENTRY_POINTS = ("/* robot3-posture: the CasADi entry points below are internal to the embedding library */\n"
                         "#ifndef CASADI_SYMBOL_EXPORT\n#define CASADI_SYMBOL_EXPORT\n#endif\n")

HOST_CC = os.environ.get("CC", "gcc")
ARM_CC = "arm-none-eabi-gcc"
ARM_SIZE = "arm-none-eabi-size"
ARM_OBJDUMP = "arm-none-eabi-objdump"
MINGW_CC = "x86_64-w64-mingw32-gcc"
#: Windows DLLs carry libgcc statically (no MinGW runtime DLL needed next to the FMU)
MINGW_LINK = ["-static-libgcc"]


class ToolchainError(RuntimeError):
    """A compiler or tool failed or is missing; the message holds the command and its output."""


def run(cmd: Sequence[str | os.PathLike], cwd: Path | None = None) -> str:
    """Run a tool, raising ToolchainError (with the full command line and output) on failure."""
    cmd = [str(c) for c in cmd]
    try:
        r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    except FileNotFoundError as e:
        raise ToolchainError(f"tool {cmd[0]!r} not found ({e}); install it (see .ci/run)") from e
    if r.returncode != 0:
        raise ToolchainError(f"command failed ({r.returncode}): {' '.join(cmd)}\n{r.stdout}\n{r.stderr}")
    return r.stdout + r.stderr


@functools.lru_cache(maxsize=None)
def tool_version(tool: str) -> str:
    """First line of ``tool --version`` or 'absent' (asked once per process)."""
    if shutil.which(tool) is None:
        return "absent"
    try:
        return run([tool, "--version"]).splitlines()[0]
    except ToolchainError:
        return "broken"


def have_arm() -> bool:
    """True if arm-none-eabi-gcc is on PATH."""
    return shutil.which(ARM_CC) is not None


def have_tool(tool: str) -> bool:
    """True if ``tool`` is on PATH."""
    return shutil.which(tool) is not None


def fingerprint() -> str:
    """Every flag list and compiler version of this module, as one string: build caches hash it, so a
    changed flag or compiler rebuilds whatever depends on it."""
    flags = (STRICT, GENERATED_EXTRA, HOST_OPT, HIDDEN, PIC, LIBM, PORTABLE_LINUX, M4_FLAGS, M4_LINK, M4_BARE_METAL_LINK, SHARED,
             MINGW_LINK)
    tools = (HOST_CC, ARM_CC, MINGW_CC)
    header = hashlib.sha256(GLIBC_COMPAT_HEADER.read_bytes()).hexdigest()[:16]
    return " | ".join([" ".join(f) for f in flags] + [header] + [tool_version(t) for t in tools])


@dataclass(frozen=True)
class CSources:
    """The C sources of the controller library: compile ``generated`` with GENERATED_EXTRA added."""

    generated: tuple[Path, ...]
    handwritten: tuple[Path, ...]
    include_dirs: tuple[Path, ...]

    def compile_jobs(self) -> list[tuple[Path, list[str]]]:
        """(source, extra flags) pairs."""
        return [(s, list(GENERATED_EXTRA)) for s in self.generated] + [(s, []) for s in self.handwritten]


def start_objects(cc: str, base_flags: Sequence[str], src: CSources, out_dir: Path,
                  extra: Sequence[str] = ()) -> list[tuple[list[str], Path, subprocess.Popen]]:
    """Start compiling every source to an object in out_dir (in parallel); finish with finish_objects."""
    out_dir.mkdir(parents=True, exist_ok=True)
    incs = [f"-I{d}" for d in src.include_dirs]
    jobs = []
    for s, flags in src.compile_jobs():
        o = out_dir / (s.stem + ".o")
        cmd = [cc, *base_flags, *flags, *extra, *incs, "-c", str(s), "-o", str(o)]
        jobs.append((cmd, o, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                              cwd=out_dir)))
    return jobs


def finish_objects(jobs: list[tuple[list[str], Path, subprocess.Popen]]) -> tuple[list[Path], list[dict]]:
    """Wait for start_objects jobs; returns (objects, [{command, diagnostics}]) or raises ToolchainError."""
    errors, log = [], []
    for cmd, _, p in jobs:
        out, _ = p.communicate()
        log.append({"command": " ".join(cmd), "diagnostics": out})
        if p.returncode != 0:
            errors.append(f"command failed ({p.returncode}): {' '.join(cmd)}\n{out}")
    if errors:
        raise ToolchainError("\n".join(errors))
    return [o for _, o, _ in jobs], log


def archive(ar: str, lib: Path, objs: Sequence[Path]) -> Path:
    """Static library from objects (replacing an old one)."""
    if lib.exists():
        lib.unlink()
    run([ar, "rcs", lib, *objs])
    return lib


def size_berkeley(elf: Path, tool: str = ARM_SIZE) -> dict[str, int]:
    """text/data/bss (bytes) of an ELF file or archive (summed over members) via ``size``."""
    out = run([tool, "--format=berkeley", "--totals", elf]) if elf.suffix == ".a" else run(
        [tool, "--format=berkeley", elf])
    rows = [ln.split() for ln in out.splitlines()[1:] if ln.strip()]
    row = rows[-1]
    return {"text": int(row[0]), "data": int(row[1]), "bss": int(row[2])}


def max_stack_usage(su_dir: Path) -> dict[str, int]:
    """Stack bytes per function from gcc -fstack-usage files (``*.su``) in su_dir."""
    usage: dict[str, int] = {}
    for su in su_dir.glob("*.su"):
        for ln in su.read_text().splitlines():
            m = re.match(r"^\S+:\d+:\d+:(\S+)\s+(\d+)\s+(\S+)", ln)
            if m:
                usage[m.group(1)] = max(usage.get(m.group(1), 0), int(m.group(2)))
    return usage


_CI_NODE = re.compile(r'^node: \{ title: "([^"]+)" label: "[^"]*?\\n[^"]*?\\n(\d+) bytes')
_CI_EDGE = re.compile(r'^edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')


def stack_peaks(ci_dir: Path, roots: Sequence[str]) -> dict[str, int]:
    """Deepest stack (bytes) below each of ``roots``: its frame plus the deepest of its callees', over the
    call graphs of gcc ``-fcallgraph-info=su`` (``*.ci`` files in ci_dir; functions merged by name across
    files). Functions without a frame size in these files (libm, libc) count 0."""
    frame: dict[str, int] = {}
    calls: dict[str, set[str]] = {}

    def name(title: str) -> str:  # static functions are titled file:name
        return title.rsplit(":", 1)[-1]

    for ci in ci_dir.glob("*.ci"):
        for ln in ci.read_text().splitlines():
            m = _CI_NODE.match(ln)
            if m:
                frame[name(m.group(1))] = max(frame.get(name(m.group(1)), 0), int(m.group(2)))
                continue
            m = _CI_EDGE.match(ln)
            if m:
                calls.setdefault(name(m.group(1)), set()).add(name(m.group(2)))
    memo: dict[str, int] = {}

    def peak(f: str, path: frozenset) -> int:
        if f in memo:
            return memo[f]
        below = [peak(g, path | {f}) for g in calls.get(f, ()) if g not in path]
        memo[f] = frame.get(f, 0) + max(below, default=0)
        return memo[f]

    return {r: peak(r, frozenset()) for r in roots}
