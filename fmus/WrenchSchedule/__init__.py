"""WrenchSchedule FMU: an external wrench on the body as a piecewise-constant time table (FMI 3.0 / 2.0,
Python, built with the plant FMU from the same slave source, ``fmus/RobotPlant/slave.py``: ``WrenchSlave``).

It plays a scenario's disturbance (the shove schedule) as a signal in another tool: the SSP export
(:mod:`cosim.ssp`) writes the schedule's change points as the parameters and connects the outputs to the
plant FMU's wrench inputs. It needs Python only (no Exudyn).

Parameters: ``n_rows`` (Integer, the rows in use), ``row_time[ROWS]`` (s, increasing), ``row_force[3 ROWS]``
(N, world frame, row by row x y z), ``row_moment[3 ROWS]`` (N m). Outputs ``force[3]``, ``moment[3]``: the
row holding at the communication point (zero before the first row).
"""
from __future__ import annotations

from controller.interface import Signal
from fmus.variables import FmuVariable, element_names, expand

MODEL_IDENTIFIER = "WrenchSchedule"
ROWS = 64  # rows of the table: a scenario's wrench may change at most this many times
DESCRIPTION = ("External wrench on the Robot III body (force at the body reference point and a couple, world frame) "
               "as a piecewise-constant time table; a Python FMU: needs Python 3 (shared libpython) in the process "
               "that loads it")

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


def table_rows() -> list[dict]:
    """The expanded table as plain rows (the FMU's ``wrenchschedule_table.json``)."""
    return [{"name": s.name, "base": s.var.signal.name, "element": s.element, "size": s.var.signal.size,
             "causality": s.var.causality, "variability": s.var.variability, "type": s.var.fmi_type,
             "start": s.start, "unit": s.unit, "description": s.description, "min": s.min, "max": s.max,
             "config": None, "choices": None} for s in expand(TABLE)]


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
