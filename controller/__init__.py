"""Robot III posture controller: the paper's algorithm in CasADi (``controller.step.make_posture_step``),
its interface tables (``controller.interface``) and a thin stateful wrapper (``PostureController``)."""
from .runtime import ControllerInputError, PostureController

__all__ = ["ControllerInputError", "PostureController"]
