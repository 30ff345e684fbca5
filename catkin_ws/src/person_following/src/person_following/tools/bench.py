"""`rosrun person_following bench FRAMES...`: the node's per-frame work, timed, without a master.

Per frame, as people_and_distance does it: decode the message bytes, run the
Pipeline (detect, then whatever else the pipeline does: distance, choice,
control, and tracking once it is there), and annotate the frame as the node
does when ~annotated has a subscriber. Every frame is processed; nothing is
skipped to look fast. The pipeline is built from the node's parameters the way
the node builds it, so what is timed is what drives the robot.

``--paper`` times the paper's public pipeline on the same frames instead
(cv2.dnn_DetectionModel at 416, conf 0.4, NMS 0.3, every class drawn, region
decision). ``--compare`` runs both, each in its own process so peak RSS and
thread settings do not mix, and prints the speed-up. ``--quality`` compares
the detection backends on the frames instead of timing them (quality.py).

The last line printed is always one JSON object (see ``summary``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time

import cv2
import numpy as np

from person_following import params
from person_following.annotate import annotate
from person_following.detection import DetectorError, make_detector
from person_following.detection.prepare import default_model_paths
from person_following.io.frames import FrameError
from person_following.pipeline import Pipeline
from person_following.ranging.distance import PAPER_PERSON_WIDTH_M
from person_following.tools.framesets import EncodedFrame, FrameSetError, load_frames

CAMERA_RATE_HZ = 30.0
PAPER_INPUT_PX = 416
PAPER_CONFIDENCE = 0.4
PAPER_NMS = 0.3
PAPER_LEFT_PX, PAPER_RIGHT_MARGIN_PX = 200, 200  # the paper's region bounds in a 640 px frame


class BenchError(RuntimeError):
    """Bad arguments; the message says which."""


# --- what is timed ------------------------------------------------------------------
def build_pipeline(p: dict) -> tuple[Pipeline, object]:
    """(pipeline, regions) from the node's parameters, built as people_and_distance builds them.

    params.pipeline is the node's own factory, so the tracker and the chosen
    controller are in what is timed.
    """
    detector = make_detector(params.detector_config(p))
    pipeline = params.pipeline(p, detector, params.calibration(p))
    return pipeline, pipeline.regions.cfg


class ProjectRunner:
    """One frame of the node's work; returns the stage times in ms."""

    def __init__(self, p: dict, draw: bool) -> None:
        self.pipeline, self.regions = build_pipeline(p)
        self.backend = self.pipeline.detector.backend
        self.draw = draw
        self.frames = 0

    def __call__(self, frame: EncodedFrame) -> dict[str, float]:
        t0 = time.perf_counter()
        image = frame.decode()
        t1 = time.perf_counter()
        # Stamps of a 30 Hz camera, so the tracker's timing sees a live stream.
        result = self.pipeline.process(image, self.frames / CAMERA_RATE_HZ)
        t2 = time.perf_counter()
        stages = {"decode": (t1 - t0) * 1e3, **result.stage_ms}
        self.frames += 1
        if self.draw:
            out = annotate(image, result, self.regions, f"frames {self.frames} dropped 0 bad 0")
            out.tobytes()  # the node copies the pixels into the Image message
            stages["annotate"] = (time.perf_counter() - t2) * 1e3
        return stages


class PaperRunner:
    """The paper's per-frame loop as its public code does it, on the same frames."""

    backend = f"paper:opencv-dnn-detectionmodel@{PAPER_INPUT_PX}"

    def __init__(self, p: dict, draw: bool) -> None:
        weights, cfg = default_model_paths()
        net = cv2.dnn.readNetFromDarknet(str(cfg), str(weights))
        self.model = cv2.dnn_DetectionModel(net)
        self.model.setInputParams(
            size=(PAPER_INPUT_PX, PAPER_INPUT_PX), scale=1.0 / 255.0, swapRB=True
        )
        self.focal_length_px = params.calibration(p).focal_length_px
        self.draw = draw

    def __call__(self, frame: EncodedFrame) -> dict[str, float]:
        t0 = time.perf_counter()
        image = frame.decode()
        t1 = time.perf_counter()
        class_ids, scores, boxes = self.model.detect(image, PAPER_CONFIDENCE, PAPER_NMS)
        t2 = time.perf_counter()
        width_px = image.shape[1]
        decision = "stop"
        for cid, score, box in zip(np.ravel(class_ids), np.ravel(scores), boxes, strict=True):
            x, y, w, h = (int(v) for v in box)
            if self.draw:
                cv2.rectangle(image, (x, y, w, h), (0, 255, 0), 2)
                cv2.putText(
                    image, f"{int(cid)}: {score:.2f}", (x, y - 10),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 0), 2,
                )  # fmt: skip
            if int(cid) == 0:
                distance_m = PAPER_PERSON_WIDTH_M * self.focal_length_px / max(w, 1)
                cx = x + w / 2
                if cx < PAPER_LEFT_PX:
                    decision = "left"
                elif cx > width_px - PAPER_RIGHT_MARGIN_PX:
                    decision = "right"
                else:
                    decision = "backward" if distance_m <= 1.0 else "forward"
                if self.draw:
                    cv2.putText(
                        image, f"{distance_m:.2f} m {decision}", (x, y + 20),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 255), 2,
                    )  # fmt: skip
        t3 = time.perf_counter()
        return {
            "decode": (t1 - t0) * 1e3,
            "detect": (t2 - t1) * 1e3,
            "draw+decide": (t3 - t2) * 1e3,
        }


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else 0.0


def run(runner, frames: list[EncodedFrame], warmup: int, min_frames: int) -> dict:  # noqa: ANN001
    """Warm up, then process frames (cycling) until ``min_frames`` and every frame once."""
    for i in range(warmup):
        runner(frames[i % len(frames)])
    count = max(min_frames, len(frames))
    stages: dict[str, list[float]] = {}
    totals: list[float] = []
    bad = 0
    start = time.perf_counter()
    for i in range(count):
        t0 = time.perf_counter()
        try:
            times = runner(frames[i % len(frames)])
        except (FrameError, DetectorError):
            bad += 1  # the node publishes a stop and carries on; so do we
            times = {}
        totals.append((time.perf_counter() - t0) * 1e3)
        for name, ms in times.items():
            stages.setdefault(name, []).append(ms)
    wall_s = time.perf_counter() - start
    return {"stages": stages, "totals": totals, "wall_s": wall_s, "bad": bad}


def frame_size(frames: list[EncodedFrame]) -> str:
    sizes = {}
    for f in frames[:50]:
        img = f.decode()
        sizes[f"{img.shape[1]}x{img.shape[0]}"] = sizes.get(f"{img.shape[1]}x{img.shape[0]}", 0) + 1
    return max(sizes, key=sizes.get) if len(sizes) == 1 else "mixed:" + ",".join(sorted(sizes))


def summary(result: dict, backend: str, size: str) -> dict:
    """The one JSON line: fps (sustained, wall clock), per-frame p50/p95 ms, peak RSS MB."""
    totals = result["totals"]
    return {
        "fps": round(len(totals) / result["wall_s"], 2),
        "p50_ms": round(statistics.median(totals), 2),
        "p95_ms": round(_pct(totals, 95), 2),
        "rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "frames": len(totals),
        "backend": backend,
        "input": size,
        "bad_frames": result["bad"],
        # Other processes on these 2 cores skew every number; say how busy the machine was.
        "load1": round(os.getloadavg()[0], 2),
    }


def print_table(title: str, result: dict, out: dict) -> None:
    print(f"== {title}: {out['backend']}, {out['frames']} frames of {out['input']}")
    print(f"  {'stage':<14}{'p50 ms':>9}{'p95 ms':>9}{'mean ms':>9}")
    for name, values in [*result["stages"].items(), ("total", result["totals"])]:
        print(
            f"  {name:<14}{statistics.median(values):9.2f}{_pct(values, 95):9.2f}"
            f"{statistics.fmean(values):9.2f}"
        )
    print(
        f"  fps {out['fps']:.1f}   peak RSS {out['rss_mb']:.0f} MB   bad frames {out['bad_frames']}"
    )
    sys.stdout.flush()


def _overrides(pairs: list[str]) -> dict:
    out = {}
    for pair in pairs:
        if ":=" not in pair:
            raise BenchError(f"parameter {pair!r} must look like _name:=value or name:=value")
        key, value = pair.split(":=", 1)
        out[key.lstrip("_~")] = yaml_value(value)
    return out


def yaml_value(text: str) -> object:
    import yaml

    return yaml.safe_load(text) if text else ""


def _child(args: argparse.Namespace, paper: bool, frames: int) -> dict:
    """Run one variant in a fresh interpreter; return its JSON line with the raw times."""
    argv = [sys.executable, "-m", "person_following.tools.bench", *args.frames, "--raw"]
    argv += ["--warmup", str(args.warmup), "--min-frames", str(frames)]
    argv += ["--topic", args.topic] if args.topic else []
    argv += ["--no-annotate"] if args.no_annotate else []
    argv += ["--paper"] if paper else list(args.param)
    proc = subprocess.run(argv, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise BenchError(f"{'paper' if paper else 'project'} run failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.rstrip().splitlines()[-1])


def compare(args: argparse.Namespace) -> dict:
    """Paper and project in alternating rounds, so load from other processes hits both alike.

    Each round is a fresh process per variant (own peak RSS, own thread pools);
    fps = frames / wall time summed over the variant's rounds.
    """
    per_round = max(1, args.min_frames // args.rounds)
    runs: dict[str, list[dict]] = {"paper": [], "project": []}
    for _ in range(args.rounds):
        runs["paper"].append(_child(args, True, per_round))
        runs["project"].append(_child(args, False, per_round))
    out = {}
    for name, parts in runs.items():
        merged = {
            "stages": {},
            "totals": [t for r in parts for t in r["raw"]["totals"]],
            "wall_s": sum(r["raw"]["wall_s"] for r in parts),
            "bad": sum(r["bad_frames"] for r in parts),
        }
        for r in parts:
            for stage, values in r["raw"]["stages"].items():
                merged["stages"].setdefault(stage, []).extend(values)
        summ = summary(merged, parts[0]["backend"], parts[0]["input"])
        summ["rss_mb"] = max(r["rss_mb"] for r in parts)
        print_table(f"{name} ({args.rounds} rounds)", merged, summ)
        out[name] = summ
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="bench",
        description="Time the node's per-frame work (decode, pipeline, annotate) on frames, "
        "without a master. Node parameters go as _name:=value, as with rosrun.",
    )
    ap.add_argument("frames", nargs="+", help="image files, directories, .bag files; _name:=value")
    ap.add_argument("--topic", default="", help="bag topic to read (default: every image topic)")
    ap.add_argument("--warmup", type=int, default=10, help="frames run before timing (10)")
    ap.add_argument("--min-frames", type=int, default=300, help="frames timed, cycling (300)")
    ap.add_argument(
        "--no-annotate", action="store_true", help="as when ~annotated has no subscriber"
    )
    ap.add_argument("--rounds", type=int, default=3, help="--compare: alternating rounds (3)")
    ap.add_argument("--raw", action="store_true", help=argparse.SUPPRESS)
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--paper", action="store_true", help="time the paper's pipeline instead")
    mode.add_argument("--compare", action="store_true", help="time both, print the ratio")
    mode.add_argument("--quality", action="store_true", help="compare detection backends instead")
    args = ap.parse_intermixed_args(argv)
    args.param = [a for a in args.frames if ":=" in a]
    args.frames = [a for a in args.frames if ":=" not in a]
    try:
        if args.compare:
            both = compare(args)
            paper, ours = both["paper"], both["project"]
            ratio = ours["fps"] / paper["fps"] if paper["fps"] else float("inf")
            print(
                f"== project {ours['fps']:.1f} fps (p95 {ours['p95_ms']:.1f} ms) vs paper "
                f"{paper['fps']:.1f} fps (p95 {paper['p95_ms']:.1f} ms): {ratio:.2f}x"
            )
            paper_keys = {f"paper_{k}": paper[k] for k in ("fps", "p50_ms", "p95_ms", "rss_mb")}
            print(json.dumps({**ours, **paper_keys, "speedup": round(ratio, 2)}))
            return 0
        if not args.frames:
            raise BenchError("no frames given")
        p = params.resolve(_overrides(args.param))
        params.validate(p)
        if args.quality:
            from person_following.tools.quality import compare_backends

            return compare_backends(args.frames, p)
        frames = load_frames(args.frames, args.topic)
        runner = (
            PaperRunner(p, not args.no_annotate)
            if args.paper
            else ProjectRunner(p, not args.no_annotate)
        )
        result = run(runner, frames, args.warmup, args.min_frames)
        out = summary(result, runner.backend, frame_size(frames))
        if args.raw:
            out["raw"] = result  # for compare(): per-frame times, not a table
        else:
            print_table("paper" if args.paper else "project", result, out)
        print(json.dumps(out))
    except (
        BenchError,
        FrameSetError,
        params.ParamError,
        DetectorError,
        FrameError,
        OSError,
    ) as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
