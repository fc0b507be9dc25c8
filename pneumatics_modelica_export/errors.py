"""Typed exceptions of the pneumatics export pipeline."""
from __future__ import annotations


class PneumaticsError(RuntimeError):
    """Base class of the pneumatics export errors."""


class ModelicaExportError(PneumaticsError):
    """pymoca could not translate the Modelica package, or the DAE could not be made explicit."""


class PneumaticsParameterError(PneumaticsError, ValueError):
    """A pneumatic parameter (from the robot description or the caller) is outside its physical range."""


class StaleModelicaError(PneumaticsError):
    """package.mo's generated Robot3Actuators block differs from the robot description."""
