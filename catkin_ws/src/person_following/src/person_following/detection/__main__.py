"""`python -m person_following.detection`: check every model, derive what the detectors need.

The set-up runs it; it prints one line per model and exits 1 naming the first problem.
"""

from __future__ import annotations

import sys

from . import DETECTORS, DetectorConfig, DetectorError, make_detector
from .keypoints import PoseLandmarker
from .prepare import PRECISIONS, default_model_paths, prepare_model, prepare_ssdlite


def main() -> int:
    try:
        weights, cfg = default_model_paths()
        print(f"yolo ok: {weights.name} + {cfg.name} (sha256 verified) in {weights.parent}")
        for precision in PRECISIONS:
            print(f"yolo onnx {precision} ok: {prepare_model(weights, cfg, precision)}")
        print(f"ssdlite ok: frozen graph sha256 verified, onnx {prepare_ssdlite()}")
        for name in DETECTORS:
            make_detector(DetectorConfig(detector=name, threads=1))  # each one loads
        pose = PoseLandmarker(threads=1)
        print(f"pose keypoints ok: {pose.model_path.name} (sha256 verified), {pose.backend}")
    except DetectorError as exc:
        print(f"model check FAILED: {exc}", file=sys.stderr)
        return 1
    print(f"detectors ok: {', '.join(DETECTORS)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
