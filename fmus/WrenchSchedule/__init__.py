"""WrenchSchedule FMU: an external wrench on the body as a piecewise-constant time table (FMI 2.0 / 3.0
Co-Simulation, C on the shared glue ``fmus/c``; the model hooks are ``wrench_model.c``).

It plays a scenario's disturbance (the shove schedule) as a signal in another tool: the SSP export
(:mod:`cosim.ssp`) writes the schedule's change points as the parameters and connects the outputs to the
plant FMU's wrench inputs. It needs nothing but its binary (no Python).

Parameters: ``n_rows`` (Integer, the rows in use), ``row_time[ROWS]`` (s, increasing), ``row_force[3 ROWS]``
(N, world frame, row by row x y z), ``row_moment[3 ROWS]`` (N m). Outputs ``force[3]``, ``moment[3]``: the
row holding at the communication point t, the last row with ``row_time[i] <= t + 1e-9 s`` (zero before
the first row). All parameters are fixed; exitInitializationMode rejects an ``n_rows`` outside 0..ROWS and
row times that are not finite and increasing, with a message through the FMI logger naming the row.
"""
from __future__ import annotations

from pathlib import Path

from controller.interface import Signal
from fmus.model_description import FmuSpec
from fmus.variables import FmuVariable, element_names

HERE = Path(__file__).resolve().parent

MODEL_IDENTIFIER = "WrenchSchedule"
ROWS = 64  # rows of the table: a scenario's wrench may change at most this many times
DESCRIPTION = ("External wrench on the Robot III body (force at the body reference point and a couple, world frame) "
               "as a piecewise-constant time table")

TABLE: tuple[FmuVariable, ...] = (
    FmuVariable(Signal("n_rows", 1, "1", f"rows of the table in use (0..{ROWS})", 0.0, 0.0, float(ROWS)),
                "parameter", "fixed", "Integer"),
    FmuVariable(Signal("row_time", ROWS, "s", "time from which the row holds (increasing over the rows in use)",
                       0.0), "parameter", "fixed"),
    FmuVariable(Signal("row_force", 3 * ROWS, "N", "force of the row (row by row: x, y, z), world frame", 0.0),
                "parameter", "fixed"),
    FmuVariable(Signal("row_moment", 3 * ROWS, "N.m", "couple of the row (row by row: x, y, z), world frame", 0.0),
                "parameter", "fixed"),
    FmuVariable(Signal("force", 3, "N", "external force on the body at the body reference point, world frame"),
                "output", "discrete", "Real", "calculated"),
    FmuVariable(Signal("moment", 3, "N.m", "external couple on the body, world frame"),
                "output", "discrete", "Real", "calculated"),
)


def initial_dependencies() -> dict[str, tuple[str, ...]]:
    """Knowns of each output at exitInitializationMode: element j of ``force`` / ``moment`` is element j of
    the row holding at the start time, so it reads ``n_rows``, every ``row_time`` and element j of every row."""
    out: dict[str, tuple[str, ...]] = {}
    times = tuple(element_names("row_time", ROWS))
    for sig, rows in (("force", "row_force"), ("moment", "row_moment")):
        row_names = element_names(rows, 3 * ROWS)
        for j, name in enumerate(element_names(sig, 3)):
            out[name] = ("n_rows",) + times + tuple(row_names[3 * i + j] for i in range(ROWS))
    return out


SPEC = FmuSpec(
    model_identifier=MODEL_IDENTIFIER,
    description=DESCRIPTION,
    table=TABLE,
    stop_time=1.0,
    step_size=1e-3,
    initial_dependencies=initial_dependencies,
)

MODEL_FILES = (HERE / "r3fmu_model.h", HERE / "wrench_model.c")


def model_sources(force: bool = False) -> tuple[list[Path], list[Path]]:
    """(plain C + headers, generated C): the model hooks only (the table lookup needs no other C API)."""
    del force  # nothing to regenerate
    return list(MODEL_FILES), []


def parameters(times, wrenches) -> dict[str, float]:
    """The parameter values playing ``wrenches[i]`` (6: force, moment) from ``times[i]`` on (a ValueError
    names the limit when there are more than ROWS rows)."""
    if len(times) > ROWS:
        raise ValueError(f"the wrench changes {len(times)} times; the WrenchSchedule FMU holds at most {ROWS} rows "
                         "(fmus/WrenchSchedule ROWS)")
    out: dict[str, float] = {"n_rows": len(times)}
    t_names, f_names, m_names = (element_names(n, k * ROWS) for n, k in (("row_time", 1), ("row_force", 3),
                                                                         ("row_moment", 3)))
    for i, (t, w) in enumerate(zip(times, wrenches)):
        out[t_names[i]] = float(t)
        for j in range(3):
            out[f_names[3 * i + j]] = float(w[j])
            out[m_names[3 * i + j]] = float(w[3 + j])
    return out
