"""The layers over the recordings: statistics, vision, post-grasp, the Rerun view and
the session tools (report, info, export)."""

from __future__ import annotations
