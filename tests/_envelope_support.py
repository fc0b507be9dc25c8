"""A cheap deterministic run function for the envelope's bisection tests: a real function of the shove force
with a known threshold per direction, run by the same executors (serial and Dask) as the co-simulation.

The "slip" grows linearly with the force, slip = SLIP_LIMIT F / F*(theta), so a shove is withstood exactly when
F <= F*(theta) = 62 + 12 sin(theta)^2 N (theta the push direction); for theta = 90 deg and forces in
CRASH_BAND (which holds the bisection's second probe there, half the limit) the function raises (as a run
whose solver fails), which the study must record as an error and count as not withstood.
"""
from __future__ import annotations

import math
from typing import Any

SLIP_LIMIT = 0.002  # m
CRASH_BAND = (53.0, 54.0)  # N, at 90 deg


class SyntheticRunError(RuntimeError):
    """The synthetic run 'failed' (the band where the function raises)."""


def threshold(deg: float) -> float:
    """F*(theta) (N)."""
    return 62.0 + 12.0 * math.sin(math.radians(deg)) ** 2


def direction_deg(params: dict) -> float:
    d = params["scenario.shove.direction"]
    return math.degrees(math.atan2(d[1], d[0])) % 360.0


def threshold_run(case: Any, ctx: Any) -> dict:
    """The run function (``tests._envelope_support:threshold_run`` on the workers' path)."""
    force = float(case.params["scenario.shove.force"])
    deg = direction_deg(dict(case.params))
    if abs(deg - 90.0) < 1e-9 and CRASH_BAND[0] < force < CRASH_BAND[1]:
        raise SyntheticRunError(f"synthetic solver failure at {force} N")
    slip = SLIP_LIMIT * force / threshold(deg)
    ok = force <= threshold(deg)
    return {"passed": ok, "error": None, "reason": "" if ok else "criteria not met: shove1.slip_max",
            "metrics": {"shove1.slip_max": slip, "failed_criteria": "" if ok else "slip_max",
                        "limiting": "" if ok else "friction"}}


#: top passing forward speed (m/s) of each gait in the synthetic walking runs
WALK_THRESHOLD = {"tripod": 0.213, "ripple": 0.137, "wave": 0.061}


def walk_threshold_run(case: Any, ctx: Any) -> dict:
    """A walking run function for the walking envelope's bisection: the run passes exactly when the forward
    speed command is at most the gait's WALK_THRESHOLD; above it the "speed error" grows linearly."""
    gait = str(case.params["scenario.walk.gait"])
    v = float(case.params["scenario.walk.velocity"][0])
    ok = v <= WALK_THRESHOLD[gait]
    err = 0.1 * v / WALK_THRESHOLD[gait]
    return {"passed": ok, "error": None, "reason": "" if ok else "criteria not met: speed_error",
            "metrics": {"speed_error": err, "failed_criteria": "" if ok else "speed_error",
                        "limiting": "" if ok else "speed: the body does not reach the command"}}
