"""Co-simulation of the Robot III posture controller: the only package that wires controller, pneumatics, FMUs and plant."""
