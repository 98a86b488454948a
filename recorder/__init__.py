"""Layer 2, the simulator: MuJoCo hand, bin scene, grasp state machine, task trials,
and recording sessions of them (through the MCAP writer of :mod:`grasplog.schemas.recording`)."""

from __future__ import annotations

import os

# Offscreen rendering on machines without a display; must precede any `import mujoco`.
os.environ.setdefault("MUJOCO_GL", "egl")
