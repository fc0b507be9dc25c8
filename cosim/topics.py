"""The MCAP topic names of a run log, defined once (the writer, the readers, the metrics and the plots use them).

Signal topics (protobuf, one field per logged signal, :mod:`cosim.connections` ``logged_signals``):
``/plant`` (the plant's sensors and state), ``/controller`` (the controller's inputs and outputs),
``/actuators`` (the valve/cylinder model's outputs). Foxglove topics (official schemas): ``/tf``
(FrameTransforms), ``/scene`` (SceneUpdate), ``/log`` (Log).
"""
from __future__ import annotations

TOPIC_PLANT = "/plant"
TOPIC_CONTROLLER = "/controller"
TOPIC_ACTUATORS = "/actuators"
TOPIC_TF = "/tf"
TOPIC_SCENE = "/scene"
TOPIC_LOG = "/log"
