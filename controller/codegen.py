"""Generate the posture controller's C code and build the static-memory C library.

``build()`` (also ``robot3 build`` and ``python -m controller.codegen``) does, into ``controller/build/``
(git-ignored), rebuilding only when the hash of its inputs changes:

1. CasADi ``CodeGenerator`` on ``controller.step.make_posture_step()`` renamed ``r3pc_posture_step``
   (prefix ``r3pc_`` on every exported symbol, header, no main, no mex, casadi_real double), checked
   to contain no dynamic allocation -> ``gen/r3pc_posture_step.{c,h}``;
2. ``gen/r3pc_interface.{h,c}``: the C structs, defaults, ranges and status bits, generated from
   ``controller/interface.py`` (:mod:`controller.cgen_interface`);
3. host: ``host/libr3pc.a``, ``host/libr3pc.so`` (one set of ``-fPIC -fvisibility=hidden`` objects; only the
   ``r3pc_`` API exported),
   the example ``host/r3pc_example`` and the test/benchmark harness ``host/r3pc_harness``;
4. Cortex-M4F (if ``arm-none-eabi-gcc`` is present): ``m4/libr3pc_m4.a``, ``m4/r3pc_m4.elf`` and
   ``m4/size.json`` (.text/.data/.bss, stack use), and the bare-metal program ``target/r3pc_target.elf``
   that runs it in qemu (:mod:`controller.target_build`).

All compiles use ``-std=c99 -O2 -Wall -Wextra -Wpedantic -Werror``; ``-Wno-unused-parameter`` only for the
CasADi-generated file.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Callable

import casadi as ca

from controller import cgen_interface as cgi
from controller.build_lock import build_lock
from controller import cgen_toolchain as tc

from controller.cgen_layout import BUILD_DIR, C_DIR, FLOAT_GEN, FUNCTION_NAME, PKG_DIR, sources  # noqa: F401 (API)

CASADI_INT = "int"
#: the backends, and the one of the library the FMU, the example and embedders use
from controller.step import DEFAULT_BACKEND, QP_BACKENDS  # noqa: E402
_ALLOC_RE = re.compile(r"\b(malloc|calloc|realloc|free|alloca)\s*\(")
#: C99 <math.h> double functions the CasADi C may call; the float variant calls their float versions
_MATH_RE = re.compile(r"\b(sin|cos|tan|asin|acos|atan|atan2|sinh|cosh|tanh|asinh|acosh|atanh|exp|expm1|log|log1p|"
                      r"log10|sqrt|cbrt|pow|fabs|fmin|fmax|floor|ceil|fmod|round|trunc|copysign|erf|hypot)\(")


class CodegenError(RuntimeError):
    """Code generation produced something the target contract forbids (allocation, bad signature)."""


def _default_factory(qp_backend: str, real: str = "double") -> ca.Function:
    from controller.step import make_posture_step

    return make_posture_step(qp_backend=qp_backend, real=real)


def _renamed(f: ca.Function, name: str) -> ca.Function:
    """``f`` re-wrapped under ``name`` so the generated entry points are ``name``, ``name_work``, ..."""
    if f.is_a("SXFunction"):
        args = f.sx_in()
    else:
        args = f.mx_in()
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out())


def _inline_minmax(c_text: str) -> str:
    """CasADi's casadi_fmax/casadi_fmin helpers call the C99 library functions, which compilers do not
    inline (x86-64 and Cortex-M4 have no NaN-aware min/max instruction): about 8 % of a step's
    instructions were these calls. Replace their bodies by the same C99 semantics written inline
    (a NaN argument yields the other argument)."""
    out = c_text
    for fn, op in (("fmax", ">"), ("fmin", "<")):
        for suffix in ("", "f"):
            old = f"return {fn}{suffix}(x, y);"
            if old in out:
                out = out.replace(old, f"return (y != y || x {op} y) ? x : y; /* C99 {fn}: NaN -> the other */")
    return out


def check_signature(f: ca.Function) -> int:
    """Check posture_step(u, p, m) -> (y, m_next) against interface.py; returns the memory length."""
    from controller import interface as itf

    if f.n_in() != 3 or f.n_out() != 2:
        raise CodegenError(f"{f.name()} must be (u, p, m) -> (y, m_next); got {f}")
    want = {0: itf.total_size(itf.INPUTS), 1: itf.total_size(itf.PARAMS)}
    for i, n in want.items():
        if f.nnz_in(i) != n or f.size2_in(i) != 1 or f.size1_in(i) != n:
            raise CodegenError(f"{f.name()} input {f.name_in(i)} must be dense {n}x1; got {f.sparsity_in(i).dim()}")
    n_out = itf.total_size(itf.OUTPUTS)
    if f.nnz_out(0) != n_out or f.size1_out(0) != n_out:
        raise CodegenError(f"{f.name()} output y must be dense {n_out}x1; got {f.sparsity_out(0).dim()}")
    n_mem = f.size1_in(2)
    if f.nnz_in(2) != n_mem or f.size1_out(1) != n_mem or f.nnz_out(1) != n_mem:
        raise CodegenError(f"{f.name()} m and m_next must be dense vectors of one length")
    return n_mem


def _parse_work(header: str) -> cgi.WorkSizes:
    vals = {}
    for key in ("ARG", "RES", "IW", "W"):
        m = re.search(rf"#define {FUNCTION_NAME}_SZ_{key} (\d+)", header)
        if not m:
            raise CodegenError(f"generated header lacks {FUNCTION_NAME}_SZ_{key}; CasADi version mismatch?")
        vals[key] = int(m.group(1))
    return cgi.WorkSizes(vals["ARG"], vals["RES"], vals["IW"], vals["W"])


def generate(f: ca.Function, gen_dir: Path, real: str = "double") -> dict:
    """Write the CasADi C and the interface C for step function ``f`` into gen_dir; returns a summary.

    ``real`` "float" generates casadi_real float and calls the float versions of the <math.h>
    functions (sinf, ...), so that single-precision FPUs run the whole step in hardware."""
    from controller import interface as itf
    from controller.description import load_robot

    n_mem = check_signature(f)
    gen_dir.mkdir(parents=True, exist_ok=True)
    g = _renamed(f, FUNCTION_NAME)
    # static_aux + inline_aux: CasADi's helpers (casadi_fmin, casadi_sq, casadi_fabs, casadi_copy, ...) become
    # static inline functions, so compilers inline them into the thousands of call sites instead of calling
    # them (on the Cortex-M4F build, which does not inline small functions otherwise, 12 % of a step's
    # instructions were these calls)
    opts = {"with_header": True, "prefix": "r3pc_", "casadi_int": CASADI_INT, "casadi_real": real,
            "main": False, "mex": False, "with_mem": False, "verbose": False, "static_aux": True, "inline_aux": True}
    cg = ca.CodeGenerator(FUNCTION_NAME, opts)
    cg.add(g)
    cg.generate(str(gen_dir) + os.sep)
    c_text = (gen_dir / f"{FUNCTION_NAME}.c").read_text()
    if real == "float":
        c_text = _MATH_RE.sub(lambda m: m.group(1) + "f(", c_text)
    c_text = _inline_minmax(c_text)
    c_text = tc.INTERNAL_ENTRY_POINTS + c_text  # the library's API is posture_controller.h
    (gen_dir / f"{FUNCTION_NAME}.c").write_text(c_text)
    h_text = (gen_dir / f"{FUNCTION_NAME}.h").read_text()
    hit = _ALLOC_RE.search(c_text)
    if hit:
        raise CodegenError(f"generated {FUNCTION_NAME}.c calls {hit.group(1)}(): dynamic memory is forbidden on "
                           "the target; use a code-generatable, allocation-free formulation")
    work = _parse_work(h_text)
    (gen_dir / "r3pc_interface.h").write_text(cgi.header_text(n_mem, work, CASADI_INT, real))
    (gen_dir / "r3pc_interface.c").write_text(cgi.source_text(n_mem, itf.standing_input(load_robot())))
    summary = {"n_memory": n_mem, "work": work.__dict__, "casadi": ca.__version__, "real": real,
               "function": str(f), "c_lines": c_text.count("\n")}
    (gen_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def _have_callgrind_h() -> bool:
    return Path("/usr/include/valgrind/callgrind.h").exists()


#: host objects: position independent with hidden visibility, used for both libr3pc.a and libr3pc.so; only
#: the r3pc_* entry points are exported from libr3pc.so (R3PC_BUILD_SHARED, see r3pc_interface.h)
HOST_FLAGS = tc.STRICT + tc.PIC + tc.HIDDEN + ["-DR3PC_BUILD_SHARED"]


def build_libraries(build_dir: Path, m4: bool = True, target: bool = True) -> dict:
    """Compile host and (if requested and available) Cortex-M4F objects concurrently, then link. With m4,
    the single-precision variant (gen_f32/) is what the Cortex-M4F library is built from; it is also
    built for the host (host_f32/libr3pc_f32.so) so that tests can compare it with CasADi. ``target``: also link
    the bare-metal Cortex-M4F program (controller.target_build; the default backend only, whose size it checks)."""
    src = sources(build_dir)
    host_jobs = tc.start_objects(tc.HOST_CC, HOST_FLAGS, src, build_dir / "host" / "obj")
    m4_jobs = f32_jobs = None
    if m4 and (build_dir / FLOAT_GEN).exists():
        src32 = sources(build_dir, "float")
        f32_jobs = tc.start_objects(tc.HOST_CC, HOST_FLAGS, src32, build_dir / "host_f32" / "obj")
        if tc.have_arm():
            m4_jobs = tc.start_objects(tc.ARM_CC, tc.M4_FLAGS, src32, build_dir / "m4" / "obj")
    host_objs, host_log = tc.finish_objects(host_jobs)
    out = {"host": build_host(build_dir, host_objs), "compile_log": {"host": host_log}}
    if f32_jobs is not None:
        f32_objs, f32_log = tc.finish_objects(f32_jobs)
        lib_f32 = build_dir / "host_f32" / "libr3pc_f32.so"
        tc.run([tc.HOST_CC, *tc.SHARED, *tc.HIDDEN, "-o", lib_f32, *f32_objs, *tc.LIBM])
        out["host_f32"] = {"lib_so": str(lib_f32)}
        out["compile_log"]["host_f32"] = f32_log
    if m4_jobs is not None:
        m4_objs, m4_log = tc.finish_objects(m4_jobs)
        out["m4"] = build_m4(build_dir, m4_objs)
        out["compile_log"]["m4"] = m4_log
        if target:
            from controller import target_build

            out["target"] = target_build.build(build_dir)
        else:
            out["target"] = {"skipped": "the bare-metal target program is built for the default backend only"}
    elif m4:
        out["m4"] = {"skipped": "arm-none-eabi-gcc not found (install gcc-arm-none-eabi libnewlib-arm-none-eabi)"}
    else:
        out["m4"] = {"skipped": "not requested"}
    return out


def build_host(build_dir: Path, objs: list[Path]) -> dict:
    """Static and shared libraries, example and harness for the host from compiled objects."""
    src = sources(build_dir)
    host = build_dir / "host"
    lib_a = tc.archive("ar", host / "libr3pc.a", objs)
    lib_so = host / "libr3pc.so"
    tc.run([tc.HOST_CC, *tc.SHARED, *tc.HIDDEN, "-o", lib_so, *objs, *tc.LIBM])
    incs = [f"-I{d}" for d in src.include_dirs]
    example = host / "r3pc_example"
    tc.run([tc.HOST_CC, *tc.STRICT, *incs, C_DIR / "example" / "main.c", "-o", example, f"-L{host}",
            "-l:libr3pc.a", *tc.LIBM])
    harness = host / "r3pc_harness"
    cg = ["-DR3PC_HAVE_CALLGRIND"] if _have_callgrind_h() else []
    # the harness needs POSIX clock_gettime; it is a test tool, not part of the library
    tc.run([tc.HOST_CC, *tc.STRICT, "-g", "-D_POSIX_C_SOURCE=199309L", *cg, *incs,
            C_DIR / "harness" / "harness.c", "-o", harness, f"-L{host}", "-l:libr3pc.a", *tc.LIBM])
    return {"lib_a": str(lib_a), "lib_so": str(lib_so), "example": str(example), "harness": str(harness)}


def build_m4(build_dir: Path, objs: list[Path]) -> dict:
    """Cortex-M4F library (single precision) and minimal linked program from compiled objects; sizes in
    m4/size.json."""
    src = sources(build_dir, "float")
    m4 = build_dir / "m4"
    lib = tc.archive("arm-none-eabi-ar", m4 / "libr3pc_m4.a", objs)
    incs = [f"-I{d}" for d in src.include_dirs]
    elf = m4 / "r3pc_m4.elf"
    tc.run([tc.ARM_CC, *tc.M4_FLAGS, *incs, C_DIR / "harness" / "m4_main.c", "-o", elf, f"-L{m4}",
            "-l:libr3pc_m4.a", *tc.M4_LINK, "-Wl,-Map=" + str(m4 / "r3pc_m4.map"), *tc.LIBM], cwd=m4)
    stack = tc.max_stack_usage(m4 / "obj")
    sizes = {"library": tc.size_berkeley(lib), "program": tc.size_berkeley(elf),
             "stack_bytes": {k: v for k, v in stack.items() if k.startswith("r3pc_") or k.startswith("casadi")},
             # deepest call chain (own frames; the libm calls at its end are not included)
             "stack_peak_bytes": tc.stack_peaks(m4 / "obj", ["r3pc_step", "r3pc_init"])}
    (m4 / "size.json").write_text(json.dumps(sizes, indent=1))
    return sizes


def _inputs_hash(qp_backend: str) -> str:
    """Hash of everything the build depends on (controller Python and data, URDF, C sources, tools)."""
    h = hashlib.sha256()
    files = sorted(p for p in PKG_DIR.rglob("*") if p.is_file() and "build" not in p.relative_to(PKG_DIR).parts
                   and "__pycache__" not in p.parts and p.suffix in {".py", ".c", ".h", ".urdf", ".json", ".csv",
                                                                     ".txt", ".ld"})
    for p in files:
        h.update(str(p.relative_to(PKG_DIR)).encode())
        h.update(p.read_bytes())
    for extra in (ca.__version__, qp_backend, tc.tool_version(tc.HOST_CC), tc.tool_version(tc.ARM_CC),
                  str(_have_callgrind_h())):
        h.update(extra.encode())
    return h.hexdigest()


def _c_hash(gen_dir: Path, m4: bool) -> str:
    """Hash of what the compile step depends on: generated and hand-written C, flags, compilers."""
    h = hashlib.sha256()
    for p in (sorted(gen_dir.glob("*.[ch]")) + sorted((gen_dir.parent / FLOAT_GEN).glob("*.[ch]"))
              + sorted(C_DIR.rglob("*.[ch]")) + sorted(C_DIR.rglob("*.ld"))):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    for extra in (" ".join(HOST_FLAGS), tc.fingerprint(), str(_have_callgrind_h()), str(m4)):
        h.update(extra.encode())
    return h.hexdigest()


def build_variant(build_dir: Path, qp_backend: str = DEFAULT_BACKEND, force: bool = False,
                  factory: Callable[..., ca.Function] | None = None, m4: bool = True) -> Path:
    """Generate and compile into build_dir; returns build_dir.

    Two levels of caching: nothing is done if the stamp matches the hash of the Python/URDF/data/C
    inputs; otherwise the C is regenerated, and recompiled only if the generated and hand-written C
    (and the flags and compilers) differ from the last compile.
    """
    if qp_backend not in QP_BACKENDS:
        raise ValueError(f"qp_backend={qp_backend!r}; use one of {QP_BACKENDS}")
    with build_lock(build_dir):
        digest = _inputs_hash(qp_backend) + ("" if factory is None else f"+{factory.__module__}")
        stamp = build_dir / "stamp.json"
        old: dict = {}
        if stamp.exists():
            try:
                old = json.loads(stamp.read_text())
            except json.JSONDecodeError:
                old = {}
        if not force and old.get("hash") == digest and (old.get("m4_requested") or not m4):
            return build_dir
        make = factory or _default_factory
        new = build_dir / "new"
        shutil.rmtree(new, ignore_errors=True)
        new_gen = new / "gen"
        summary = generate(make(qp_backend), new_gen)
        m4_eff = m4 or bool(old.get("m4_requested"))
        if m4_eff:
            summary["float"] = generate(make(qp_backend, "float"), new / FLOAT_GEN, real="float")
        c_hash = _c_hash(new_gen, m4_eff)
        same_c = (not force and old.get("c_hash") == c_hash and (build_dir / "host" / "libr3pc.so").exists())
        if same_c:  # inputs changed but not the C: keep the compiled products
            shutil.rmtree(new)
            old.update(hash=digest)
            stamp.write_text(json.dumps(old, indent=1))
            return build_dir
        if stamp.exists():
            stamp.unlink()
        for sub in ("gen", FLOAT_GEN, "host", "host_f32", "m4", "target"):
            shutil.rmtree(build_dir / sub, ignore_errors=True)
        for sub in ("gen", FLOAT_GEN):
            if (new / sub).exists():
                (new / sub).rename(build_dir / sub)
        shutil.rmtree(new, ignore_errors=True)
        summary.update(build_libraries(build_dir, m4=m4_eff, target=qp_backend == DEFAULT_BACKEND))
        summary.update(hash=digest, c_hash=c_hash, m4_requested=m4_eff, qp_backend=qp_backend)
        stamp.write_text(json.dumps(summary, indent=1))
    return build_dir


def build(force: bool = False) -> Path:
    """Generate and compile the controller C (the default backend) into controller/build/; returns it."""
    return build_variant(BUILD_DIR, DEFAULT_BACKEND, force=force)


def run_example(n_steps: int = 400) -> int:
    """Build (if needed), then compile-and-run the C example loop; returns its exit code."""
    d = build()
    return subprocess.run([str(d / "host" / "r3pc_example"), str(n_steps)]).returncode


def main(argv: list[str] | None = None) -> int:
    """``python -m controller.codegen [--force] [--qp-backend qrqp] [--out DIR]``."""
    ap = argparse.ArgumentParser(prog="python -m controller.codegen", description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="rebuild even if the inputs' hash is unchanged")
    ap.add_argument("--qp-backend", default=DEFAULT_BACKEND, choices=QP_BACKENDS)
    ap.add_argument("--out", type=Path, default=None, help="build folder (default controller/build[/qrqp])")
    a = ap.parse_args(argv)
    out = a.out or (BUILD_DIR if a.qp_backend == DEFAULT_BACKEND else BUILD_DIR / a.qp_backend)
    d = build_variant(out, a.qp_backend, force=a.force)
    print(json.dumps(json.loads((d / "stamp.json").read_text()), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
