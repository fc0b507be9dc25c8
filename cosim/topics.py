"""The MCAP topic names of a run log, defined once (the writer, the readers, the metrics and the plots use them).

The signals (protobuf, one field per logged signal, :mod:`cosim.connections` ``logged_signals``) are one
message per macro step on ``/signals`` (:mod:`cosim.signal_groups`), in three groups named like the signal
topics of logs written before it: ``/plant`` (the plant's sensors and state), ``/controller`` (the
controller's inputs and outputs), ``/actuators`` (the valve/cylinder model's inputs and outputs); readers
address a group by that name (``run.signal("/plant")``) in either layout. Foxglove topics (official
schemas): ``/tf`` (FrameTransforms), ``/scene`` (SceneUpdate), ``/log`` (Log).
"""
from __future__ import annotations

TOPIC_SIGNALS = "/signals"
TOPIC_PLANT = "/plant"
TOPIC_CONTROLLER = "/controller"
TOPIC_ACTUATORS = "/actuators"
TOPIC_TF = "/tf"
TOPIC_SCENE = "/scene"
TOPIC_LOG = "/log"
