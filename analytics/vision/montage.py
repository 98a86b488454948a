"""The vision system's step images (Fig. 8 b-e of the abort paper) laid out as one labelled
montage per grasp, and saved under ``derived/vision/steps/``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from grasplog.analytics.vision.evaluation import evaluate_record
from grasplog.analytics.vision.files import STEPS_DIR, vision_dir
from grasplog.analytics.vision.params import (
    STEP_KEYS,
    VisionResult,
)
from grasplog.analytics.vision.results import GraspVision
from grasplog.analytics.vision.truth import frames_of
from grasplog.schemas.ground.errors import DataError, RecordingError, SessionError
from grasplog.schemas.ground.files import atomic_bytes
from grasplog.schemas.recording.layout import grasp_path, load_session
from grasplog.schemas.recording.reader import read_usable

LABEL_HEIGHT = 18  # pixels of the label strip above each montage tile


MARKER_LEGEND = (  # the step-4 drawing of analytics.vision.drawing (RGB)
    ((255, 0, 255), "outline: marker from an edge"),
    ((255, 80, 0), "outline: end-on cluster"),
    ((255, 0, 0), "axis"),
    ((0, 255, 0), "chosen edge"),
)


def _label(width: int, text: str) -> np.ndarray:
    strip = np.zeros((LABEL_HEIGHT, width, 3), np.uint8)
    cv2.putText(
        strip, text, (3, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA
    )
    return strip


def _legend(width: int) -> np.ndarray:
    """A strip with the colours of the step-4 overlay and what each means."""
    strip = np.zeros((LABEL_HEIGHT, width, 3), np.uint8)
    x = 4
    for colour, text in MARKER_LEGEND:
        cv2.rectangle(strip, (x, 5), (x + 10, 13), colour, -1)
        cv2.putText(
            strip,
            text,
            (x + 14, 13),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.38,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
        x += 24 + 7 * len(text)
    return strip


def step_montage(
    frame: np.ndarray, calibration: np.ndarray, result: VisionResult, title: str = ""
) -> np.ndarray:
    """A 2x3 RGB montage: input, calibration, then the four steps (Fig. 8).

    Each tile's label sits in a strip above it (so it never covers what the step drew,
    e.g. the step-4 "count N"), and a strip below names the overlay colours."""
    tiles = [("input " + title, frame), ("calibration", calibration)]
    notes = {"edges": " (cyan: Hough lines)"}
    tiles += [(f"{i + 1}. {k}{notes.get(k, '')}", result.steps[k]) for i, k in enumerate(STEP_KEYS)]
    out = [np.vstack([_label(img.shape[1], name), img]) for name, img in tiles]
    grid = np.vstack([np.hstack(out[:3]), np.hstack(out[3:])])
    return np.vstack([grid, _legend(grid.shape[1])])


def save_step_images(
    session_dir: Path, grasp_ids: Sequence[int], out_dir: Path | None = None
) -> list[tuple[Path, GraspVision]]:
    """Save the step montage of each grasp as PNG; returns (path, result) pairs."""
    session_dir = Path(session_dir)
    load_session(session_dir)
    out_dir = Path(out_dir) if out_dir is not None else vision_dir(session_dir) / STEPS_DIR
    saved = []
    for gid in grasp_ids:
        path = grasp_path(session_dir, gid)
        if not path.is_file():
            raise SessionError(f"{session_dir}: no grasp {gid} ({path.name} not found)")
        record, problem = read_usable(path, images=True)
        if record is None:
            raise RecordingError(f"{path}: {problem}; 'grasplog recover' salvages what is left")
        row, result = evaluate_record(record, keep_steps=True)
        frame, calibration = frames_of(record)
        title = f"grasp {gid}: vision {row.count}, simulator {row.truth_count}"
        img = step_montage(frame, calibration, result, title)
        png = out_dir / f"grasp_{gid:06d}_vision.png"
        out_dir.mkdir(parents=True, exist_ok=True)
        ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        if not ok:
            raise DataError(f"could not encode {png.name}")
        atomic_bytes(png, buf.tobytes())
        saved.append((png, row))
    return saved
