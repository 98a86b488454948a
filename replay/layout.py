"""The layout of the grasp signatures a replay run's models were fitted on (abort paper,
Sec. V): scene version, T, samples and channels. A saved policy re-applies only to
grasps of the same layout."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Layout:
    """What a policy's models were fitted on; grasps evaluated with them must match."""

    scene_version: int
    grasp_duration: float  # T, seconds
    n_samples: int  # S
    channels: tuple[str, ...]

    def describe(self) -> str:
        return (
            f"scene version {self.scene_version}, T = {self.grasp_duration:g} s, "
            f"{self.n_samples} samples x {len(self.channels)} channels"
        )


def layout_of(data) -> Layout:
    """The :class:`Layout` of a :class:`grasplog.schemas.recording.reader.SessionData`."""
    return Layout(
        scene_version=int(data.scene_version),
        grasp_duration=float(data.grasp_duration),
        n_samples=int(data.signature.shape[1]),
        channels=tuple(data.channels),
    )
