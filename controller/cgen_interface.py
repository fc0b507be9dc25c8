"""Generate ``r3pc_interface.h`` / ``r3pc_interface.c`` from ``controller/interface.py``.

The C structs (``r3pc_input``, ``r3pc_output``, ``r3pc_params``), their pack/unpack functions to the flat
vectors of the CasADi ``posture_step`` function, the parameter defaults and ranges, the memory start
vector and the ``r3pc_status`` bit enum are all derived from the signal tables, so no field list is
written twice. The standing input is :func:`controller.interface.standing_input` of the description.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from controller import interface as itf
from controller import numerics as num

PREFIX = "r3pc"


class InterfaceCodegenError(ValueError):
    """The interface tables cannot be mapped to C (bad name, size mismatch with the CasADi function)."""


@dataclass(frozen=True)
class WorkSizes:
    """Work-array sizes of the generated CasADi function (from its ``*_work`` / header macros)."""

    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int


def c_double(x: float, nonfinite: bool = False) -> str:
    """The one C double literal of the project: round-trips ``x`` bit-exactly (repr, 17 significant digits).
    Non-finite values are an error unless ``nonfinite``; then they are C99's ``INFINITY``, ``(-INFINITY)``
    and ``NAN`` (``<math.h>``, which the including C file must include)."""
    x = float(x)
    if math.isnan(x) or math.isinf(x):
        if not nonfinite:
            raise InterfaceCodegenError(f"non-finite constant {x!r} cannot be a C default; fix interface.py")
        return "NAN" if math.isnan(x) else ("INFINITY" if x > 0 else "(-INFINITY)")
    s = repr(x)
    if "e" not in s and "." not in s:
        s += ".0"
    return s


def _check_name(name: str) -> str:
    if not name.isidentifier():
        raise InterfaceCodegenError(f"signal name {name!r} is not a C identifier; rename it in interface.py")
    return name


def _struct(cname: str, doc: str, signals: Sequence[itf.Signal]) -> str:
    lines = [f"/** {doc} */", f"typedef struct {cname} {{"]
    for s in signals:
        n = _check_name(s.name)
        decl = f"double {n};" if s.size == 1 else f"double {n}[{s.size}];"
        rng = ""
        if s.min is not None or s.max is not None:
            rng = f", range [{s.min if s.min is not None else '-inf'}, {s.max if s.max is not None else 'inf'}]"
        lines.append(f"    {decl:<28s} /**< [{s.unit}] {s.description}{rng} */")
    lines.append(f"}} {cname};")
    return "\n".join(lines)


def _pack(fn: str, cname: str, signals: Sequence[itf.Signal], to_flat: bool, flat: str = "double") -> str:
    """C function copying struct fields to a flat vector of ``flat`` (``to_flat``) or back."""
    if to_flat:
        head = f"void {fn}(const {cname} *s, {flat} *v)"
    else:
        head = f"void {fn}(const {flat} *v, {cname} *s)"
    cast = "" if flat == "double" else f"({flat})"
    body = []
    k = 0
    for s in signals:
        if s.size == 1:
            body.append(f"    v[{k}] = {cast}s->{s.name};" if to_flat else f"    s->{s.name} = v[{k}];")
        else:
            if to_flat:
                body.append(f"    for (i = 0; i < {s.size}; ++i) v[{k} + i] = {cast}s->{s.name}[i];")
            else:
                body.append(f"    for (i = 0; i < {s.size}; ++i) s->{s.name}[i] = v[{k} + i];")
        k += s.size
    uses_i = any(s.size > 1 for s in signals)
    decl = ["    int i;"] if uses_i else []
    return "\n".join([f"R3PC_API {head} {{", *decl, *body, "}"])


def _array(name: str, values: np.ndarray, ctype: str = "double") -> str:
    vals = [c_double(v) for v in values]
    rows = [", ".join(vals[i:i + 4]) for i in range(0, len(vals), 4)]
    inner = ",\n    ".join(rows) if rows else "0.0"
    n = max(1, len(vals))
    return f"static const {ctype} {name}[{n}] = {{\n    {inner}\n}};"


def _bounds(signals: Sequence[itf.Signal], which: str) -> np.ndarray:
    out = []
    for s in signals:
        b = getattr(s, which)
        if b is None:
            b = -1e308 if which == "min" else 1e308
        out.extend([float(b)] * s.size)
    return np.array(out)


def memory_signals() -> tuple[itf.Signal, ...]:
    """The MEMORY table of interface.py (added by the algorithm), or empty if not there yet."""
    return tuple(getattr(itf, "MEMORY", ()))


def memory_start(n_memory: int) -> np.ndarray:
    """Start values of the memory vector: interface.MEMORY defaults; zeros if the table is absent."""
    mem = memory_signals()
    if not mem:
        return np.zeros(n_memory)
    start = itf.defaults(mem)
    if start.size != n_memory:
        raise InterfaceCodegenError(
            f"interface.MEMORY has {start.size} entries but posture_step's m has {n_memory}; "
            "make the MEMORY table match the algorithm's memory vector")
    return start


def _clock_defines(real: str) -> str:
    """The sample clock of the step (controller/step.py, step 11) as defines: where the clock, the started flag
    and the held outputs are in the memory vector, the sample period in the parameter vector, and the clock
    comparison's tolerance of this precision (a caller can then tell a held call before evaluating it)."""
    mem = itf.layout(memory_signals()) if memory_signals() else {}
    if not {"clock", "started", "y_held"} <= set(mem):
        return "/* no sample clock in interface.MEMORY */"
    with num.precision(real):
        tol = num.tol("clock")
    return f"""/** Sample clock (controller/step.py step 11): memory indices of the clock, the started flag and the held
 *  outputs, the sample period's index in the parameter vector, the clock comparison's tolerance (s). */
#define R3PC_MEMORY_CLOCK_INDEX {mem["clock"].start}
#define R3PC_MEMORY_STARTED_INDEX {mem["started"].start}
#define R3PC_MEMORY_Y_HELD_INDEX {mem["y_held"].start}
#define R3PC_PARAM_SAMPLE_PERIOD_INDEX {itf.layout(itf.PARAMS)["sample_period"].start}
#define R3PC_CLOCK_TOL {tol!r}"""


def header_text(n_memory: int, work: WorkSizes, casadi_int: str, real: str = "double") -> str:
    """Text of the generated ``r3pc_interface.h``; ``real`` is the generated code's casadi_real."""
    n_in, n_out, n_par = (itf.total_size(t) for t in (itf.INPUTS, itf.OUTPUTS, itf.PARAMS))
    status = [f"    R3PC_STATUS_{b.name} = {int(b.value)}," for b in itf.Status]
    status[-1] = status[-1].rstrip(",")
    lay_out = itf.layout(itf.OUTPUTS)
    return f"""/* GENERATED by controller/cgen_interface.py from controller/interface.py: do not edit, do not commit. */
#ifndef R3PC_INTERFACE_H
#define R3PC_INTERFACE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {{
#endif

/* R3PC_API: the library's entry points keep the visibility of the build (hidden with -fvisibility=hidden),
 * so a binary that embeds the library (an FMU, a firmware image) exports nothing of it; a shared library
 * of the controller itself is compiled with -DR3PC_BUILD_SHARED to export them. */
#if defined(R3PC_BUILD_SHARED) && defined(__GNUC__) && !defined(_WIN32)
#define R3PC_API __attribute__((visibility("default")))
#else
#define R3PC_API
#endif

/** Integer type of the generated CasADi code (its casadi_int). */
typedef {casadi_int} r3pc_casadi_int;
/** Real type of the generated CasADi code (its casadi_real): double on the host, float on the target.
 *  The public structs and flat vectors of the API are always double. */
typedef {real} r3pc_real;
#define R3PC_REAL_IS_FLOAT {1 if real == "float" else 0}

/* Flat-vector lengths of the CasADi function posture_step(u, p, m) -> (y, m_next). */
#define R3PC_N_INPUT {n_in}
#define R3PC_N_OUTPUT {n_out}
#define R3PC_N_PARAMS {n_par}
#define R3PC_N_MEMORY {n_memory}
#define R3PC_N_JOINTS {itf.N_JOINTS}
#define R3PC_N_LEGS {itf.N_LEGS}
/** Index of the status entry in the flat output vector. */
#define R3PC_OUTPUT_STATUS_INDEX {lay_out["status"].start}
#define R3PC_INPUT_DT_INDEX {itf.layout(itf.INPUTS)["dt"].start}
{_clock_defines(real)}

/* Work-array sizes of the generated r3pc_posture_step (at least 1 so the arrays are valid C99). */
#define R3PC_SZ_ARG {max(1, work.sz_arg)}
#define R3PC_SZ_RES {max(1, work.sz_res)}
#define R3PC_SZ_IW {max(1, work.sz_iw)}
#define R3PC_SZ_W {max(1, work.sz_w)}

/** Bits of the status output (controller.interface.Status). */
typedef enum r3pc_status_bit {{
{chr(10).join(status)}
}} r3pc_status_bit;

{_struct("r3pc_input", "Controller inputs (interface.INPUTS), SI units.", itf.INPUTS)}

{_struct("r3pc_output", "Controller outputs (interface.OUTPUTS), SI units.", itf.OUTPUTS)}

{_struct("r3pc_params", "Tunable parameters (interface.PARAMS), SI units.", itf.PARAMS)}

/** Fill params with the defaults of interface.PARAMS. */
R3PC_API void r3pc_params_default(r3pc_params *params);
/** Check every parameter is finite and inside its range; returns the flat index of the first bad one, or -1. */
R3PC_API int r3pc_params_first_invalid(const r3pc_params *params);
/** Name of the flat parameter entry i (e.g. "Kp[2]" is reported as "Kp"), or NULL if out of range. */
R3PC_API const char *r3pc_params_name(int i);
/** The standing input (interface.standing_input): INPUTS defaults, q at the description's nominal pose,
 *  swing targets at the nominal feet. */
R3PC_API void r3pc_input_standing(r3pc_input *in);
/** Memory start values (interface.MEMORY defaults). */
R3PC_API void r3pc_memory_start(double *m);

R3PC_API void r3pc_input_pack(const r3pc_input *s, double *v);
R3PC_API void r3pc_input_unpack(const double *v, r3pc_input *s);
R3PC_API void r3pc_params_pack(const r3pc_params *s, double *v);
R3PC_API void r3pc_params_unpack(const double *v, r3pc_params *s);
R3PC_API void r3pc_output_pack(const r3pc_output *s, double *v);
R3PC_API void r3pc_output_unpack(const double *v, r3pc_output *s);
/* The same to/from vectors of the generated code's r3pc_real (used by the API implementation). */
R3PC_API void r3pc_input_pack_real(const r3pc_input *s, r3pc_real *v);
R3PC_API void r3pc_params_pack_real(const r3pc_params *s, r3pc_real *v);
R3PC_API void r3pc_output_unpack_real(const r3pc_real *v, r3pc_output *s);
R3PC_API void r3pc_memory_start_real(r3pc_real *m);

#ifdef __cplusplus
}} /* extern "C" */
#endif

#endif /* R3PC_INTERFACE_H */
"""


def source_text(n_memory: int, standing: np.ndarray) -> str:
    """Text of the generated ``r3pc_interface.c``."""
    in_default = np.asarray(standing, dtype=float)
    if in_default.shape != (itf.total_size(itf.INPUTS),):
        raise InterfaceCodegenError(f"the standing input has shape {in_default.shape}, the interface's INPUTS "
                                    f"{itf.total_size(itf.INPUTS)} values; pass interface.standing_input(robot)")
    names = []
    for s in itf.PARAMS:
        names.extend([s.name] * s.size)
    names_c = ",\n    ".join(f'"{n}"' for n in names)
    return f"""/* GENERATED by controller/cgen_interface.py from controller/interface.py: do not edit, do not commit. */
#include "r3pc_interface.h"

{_array("r3pc_params_default_v", itf.defaults(itf.PARAMS))}
{_array("r3pc_params_min_v", _bounds(itf.PARAMS, "min"))}
{_array("r3pc_params_max_v", _bounds(itf.PARAMS, "max"))}
{_array("r3pc_input_standing_v", in_default)}
{_array("r3pc_memory_start_v", memory_start(n_memory))}
static const char *const r3pc_params_names[R3PC_N_PARAMS] = {{
    {names_c}
}};

{_pack("r3pc_input_pack", "r3pc_input", itf.INPUTS, True)}
{_pack("r3pc_input_unpack", "r3pc_input", itf.INPUTS, False)}
{_pack("r3pc_params_pack", "r3pc_params", itf.PARAMS, True)}
{_pack("r3pc_params_unpack", "r3pc_params", itf.PARAMS, False)}
{_pack("r3pc_output_pack", "r3pc_output", itf.OUTPUTS, True)}
{_pack("r3pc_output_unpack", "r3pc_output", itf.OUTPUTS, False)}
{_pack("r3pc_input_pack_real", "r3pc_input", itf.INPUTS, True, "r3pc_real")}
{_pack("r3pc_params_pack_real", "r3pc_params", itf.PARAMS, True, "r3pc_real")}
{_pack("r3pc_output_unpack_real", "r3pc_output", itf.OUTPUTS, False, "r3pc_real")}

R3PC_API void r3pc_params_default(r3pc_params *params) {{
    if (params) r3pc_params_unpack(r3pc_params_default_v, params);
}}

R3PC_API int r3pc_params_first_invalid(const r3pc_params *params) {{
    double v[R3PC_N_PARAMS];
    int i;
    r3pc_params_pack(params, v);
    for (i = 0; i < R3PC_N_PARAMS; ++i) {{
        /* written so that NaN fails: every comparison with NaN is false */
        if (!(v[i] >= r3pc_params_min_v[i] && v[i] <= r3pc_params_max_v[i])) return i;
    }}
    return -1;
}}

R3PC_API const char *r3pc_params_name(int i) {{
    return (i >= 0 && i < R3PC_N_PARAMS) ? r3pc_params_names[i] : NULL;
}}

R3PC_API void r3pc_input_standing(r3pc_input *in) {{
    if (in) r3pc_input_unpack(r3pc_input_standing_v, in);
}}

R3PC_API void r3pc_memory_start(double *m) {{
    int i;
    for (i = 0; i < R3PC_N_MEMORY; ++i) m[i] = r3pc_memory_start_v[i];
}}

R3PC_API void r3pc_memory_start_real(r3pc_real *m) {{
    int i;
    for (i = 0; i < R3PC_N_MEMORY; ++i) m[i] = (r3pc_real)r3pc_memory_start_v[i];
}}
"""
