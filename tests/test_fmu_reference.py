"""Each FMU build against its committed reference trajectory (fmus/reference.py, tests/data/reference/):
the scripted run from the standing start gives the recorded outputs, FMI 2.0 and 3.0 alike. A change that
alters the Python and the C paths together passes every equivalence test but not this one; regenerating
the files is the explicit command ``python -m fmus.reference --write``."""
from __future__ import annotations

import numpy as np
import pytest

from fmus.reference import ATOL, RTOL, SCRIPTS, ReferenceError, compare, read, reference_file, run

from _fmu_support import fmu_file


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_build_matches_its_reference_trajectory(name, version):
    traj = run(fmu_file(name, version), name)
    compare(traj, reference_file(name))
    columns, ref = read(reference_file(name))
    assert columns[0] == "time" and len(columns) == len(traj.columns)
    # the script moves the model: a reference of a model at rest would catch little (the WrenchSchedule has 6
    # outputs, every one moving)
    moving = [c for c in columns[1:] if np.ptp(ref[:, columns.index(c)]) > 1e-3]
    assert len(moving) >= min(20, len(columns) - 1), moving


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_a_change_beyond_the_tolerance_is_caught(name):
    traj = run(fmu_file(name, 3), name)
    k = next(i for i, c in enumerate(traj.columns) if c != "time" and c not in traj.integer
             and abs(traj.rows[-1, i]) > 1e-3)
    traj.rows[-1, k] *= 1.0 + 10 * RTOL + ATOL
    with pytest.raises(ReferenceError, match=traj.columns[k].replace("[", r"\[").replace("]", r"\]")):
        compare(traj, reference_file(name))
