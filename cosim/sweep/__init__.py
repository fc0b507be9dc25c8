"""Parameter sweeps and robustness studies of the co-simulation on Dask (``robot3 sweep``).

* :mod:`cosim.sweep.spec`: grids, Monte Carlo distributions, sweep files, deterministic cases with stable ids.
* :mod:`cosim.sweep.runner`: one case on one worker (FMU cache, error capture).
* :mod:`cosim.sweep.execute`: serial / local cluster / existing cluster execution, restart, progress.
* :mod:`cosim.sweep.results`: the run journal and the results table (Parquet and CSV).
* :mod:`cosim.sweep.plots`: pass/fail and metric maps, passing boundary, distributions.
* :mod:`cosim.sweep.adapter`: the run function that calls the co-simulation master.
"""
from cosim.sweep.spec import Case, Distribution, Grid, SweepSpec, SweepSpecError, build_spec, case_id

__all__ = ["Case", "Distribution", "Grid", "SweepSpec", "SweepSpecError", "build_spec", "case_id"]
