"""onnxruntime sessions for one frame at a time on few cores (every ONNX family uses these)."""

from __future__ import annotations

from pathlib import Path

from .base import DetectorError


def make_session(model: Path, threads: int):  # noqa: ANN201 - onnxruntime.InferenceSession
    """An onnxruntime CPU session tuned for one frame at a time on few cores."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL  # a chain of convs: no branch parallelism
    so.inter_op_num_threads = 1
    if threads > 0:
        so.intra_op_num_threads = threads
    # Spinning workers would steal the cores the decode/ROS threads need
    # between frames; the frame rate is set by the camera, not by us.
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.log_severity_level = 3
    try:
        return ort.InferenceSession(str(model), so, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises bare RuntimeError subclasses
        raise DetectorError(f"cannot load model {model}: {exc}") from None
