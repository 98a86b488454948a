"""The vision pipeline run on the fly for its step images (Fig. 8 (b)-(e) of the abort paper).

The pipeline (:mod:`grasplog.analytics.vision.pipeline`, OpenCV) is optional: when it cannot be
imported its panels are left out, and a grasp it fails on is counted, never raised.
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from grasplog.analytics.view.images import decode_rgb
from grasplog.analytics.vision.params import STEP_KEYS
from grasplog.schemas.recording.reader import GraspRecord
from grasplog.schemas.recording.writer import encode_jpeg

STEP_JPEG_QUALITY = 70  # JPEG quality of the vision step images
STEP_MAX_WIDTH = 640  # pixels; wider step images are downscaled

VisionPipeline = Callable[..., object]


def load_vision_pipeline() -> tuple[VisionPipeline | None, str]:
    """``grasplog.analytics.vision.pipeline.run_pipeline`` if it can be imported, else None with the reason."""
    try:
        module = importlib.import_module("grasplog.analytics.vision.pipeline")
        return module.run_pipeline, ""
    except ImportError as e:  # OpenCV missing or broken: the view goes on without the panels
        return (
            None,
            f"vision steps not shown: the vision pipeline is unusable ({type(e).__name__}: {e})",
        )


def encode_step(image: np.ndarray, quality: int = STEP_JPEG_QUALITY) -> bytes:
    """A vision step image as JPEG bytes, downscaled to :data:`STEP_MAX_WIDTH` if wider."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.shape[1] > STEP_MAX_WIDTH:
        h = int(round(img.shape[0] * STEP_MAX_WIDTH / img.shape[1]))
        img = cv2.resize(img, (STEP_MAX_WIDTH, h), interpolation=cv2.INTER_AREA)
    try:
        return encode_jpeg(img, quality)
    except RuntimeError as e:  # the vision step's own error, as the viewer reports it
        raise ValueError("JPEG encoding of a vision step failed") from e


@dataclass
class VisionRun:
    """The pipeline's output for one grasp, reduced to what is logged."""

    count: int
    confidence: float
    markers: list[tuple[float, float, float]]  # x, y (palm, m), axis angle (rad)
    lines_px: list[np.ndarray]  # (2, 2) per marker
    steps: dict[str, bytes]  # step key -> JPEG


def run_vision(pipeline: VisionPipeline, record: GraspRecord, calib_rgb: np.ndarray) -> VisionRun:
    """Run the vision pipeline on one recorded frame and compress its step images."""
    frame = decode_rgb(record.image_jpeg or b"")
    if frame is None:
        raise ValueError("frame is not a decodable JPEG")
    result = pipeline(frame, calib_rgb, record.camera_k, record.camera_pose, record.palm_pose)
    markers = list(getattr(result, "markers", []) or [])
    steps = getattr(result, "steps", {}) or {}
    return VisionRun(
        count=int(result.count),
        confidence=float(getattr(result, "confidence", float("nan"))),
        markers=[
            (float(m.position[0]), float(m.position[1]), float(m.axis_angle)) for m in markers
        ],
        lines_px=[np.asarray(m.line_px, dtype=float).reshape(2, 2) for m in markers],
        steps={k: encode_step(steps[k]) for k in STEP_KEYS if k in steps},
    )


class VisionRunner:
    """The live vision pipeline across batches: calibration cache and failure count."""

    def __init__(self, pipeline: VisionPipeline | None):
        self.pipeline = pipeline
        self.failures: list[tuple[int, str]] = []
        self._calib: tuple[bytes, np.ndarray] | None = None

    def calibration(self, record: GraspRecord) -> np.ndarray | None:
        """The grasp's calibration image as RGB, decoded once per distinct image."""
        jpeg = record.calibration_jpeg or b""
        key = hashlib.sha1(jpeg).digest()
        if self._calib is None or self._calib[0] != key:
            rgb = decode_rgb(jpeg) if jpeg else None
            if rgb is None:
                return None
            self._calib = (key, rgb)
        return self._calib[1]

    def run(self, records: list[GraspRecord]) -> dict[int, VisionRun]:
        """Run the pipeline on a batch of grasps; failures are counted, not raised."""
        if self.pipeline is None:
            return {}
        runs = {}
        for r in records:
            if r.aborted_at is not None:
                continue  # an aborted live attempt never reached the camera
            try:
                calib = self.calibration(r)
                if calib is None:
                    raise ValueError("no decodable calibration image")
                runs[r.grasp_id] = run_vision(self.pipeline, r, calib)
            except Exception as e:  # a pipeline bug must not stop the viewer
                self.failures.append((r.grasp_id, f"{type(e).__name__}: {e}"))
        return runs
