"""Exudyn solver settings of the plant: implicit generalized-alpha at a fixed step, modified Newton, and the
post-Newton discontinuous iteration that checks the contact set (docs/plant.md, "Solver")."""
from __future__ import annotations

import exudyn as exu

from .config import PlantConfig


def simulation_settings(cfg: PlantConfig) -> exu.SimulationSettings:
    """Settings of the plant's ``SolveDynamic`` runs."""
    s = exu.SimulationSettings()
    ti = s.timeIntegration
    ti.verboseMode = 0
    ti.generalizedAlpha.spectralRadius = cfg.spectral_radius
    ti.newton.useModifiedNewton = True
    ti.newton.relativeTolerance = cfg.newton_tolerance
    ti.newton.maxIterations = cfg.max_newton_iterations
    # refresh the Jacobian as soon as the modified Newton contracts worse than 0.02 per iteration
    ti.newton.modifiedNewtonContractivity = 0.02
    # the contact set is checked after each converged Newton solve; a change repeats the step (at most
    # max_contact_iterations times, then the last set is kept: every site switches at most once per step)
    ti.discontinuous.maxIterations = cfg.max_contact_iterations
    ti.discontinuous.iterationTolerance = 0.5  # error = number of sites that switched
    ti.discontinuous.ignoreMaxIterations = True
    # a safety net only: Exudyn reduces the step if Newton fails; the exchange still runs at macro times
    ti.adaptiveStep = cfg.adaptive_fallback
    ti.minimumStepSize = cfg.step_size * 1e-3
    ti.adaptiveStepRecoverySteps = 10
    s.solution.file.write = False
    s.solution.sensors.active = False
    # Exudyn's CPU-time statistics: the plant reads the solver's own time (total minus the Python user functions)
    # after each run (Robot3Plant.timing["solver"]); printed only when verbose
    s.show.computationTime = True
    s.show.statistics = False
    s.parallel.numberOfThreads = 1
    s.linearSolver.solverType = exu.LinearSolverType.EigenDense
    return s
