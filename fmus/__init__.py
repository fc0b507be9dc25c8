"""FMI 2.0 / 3.0 Co-Simulation FMUs: shared glue, per-FMU variable tables, build driver."""
