"""What a recording is asked to be: :class:`SceneParams` and :class:`RecordConfig`.

The one home of their defaults and limits.  Light on purpose: it imports the standard
library and :mod:`grasplog.schemas.ground` only, so ``grasplog record --help`` shows the defaults
without importing MuJoCo or numpy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from grasplog.recorder.bin import BIN_MODES, DEFAULT_REFILL, RefillRule
from grasplog.schemas.ground.errors import ConfigError

#: the post-grasp tasks the simulator has stations for (schemas/ground/assets/tasks.xml)
TASKS = ("place", "drop", "insert")


def check_task(task: str, setting: str = "task") -> str:
    """``task`` if the simulator has a station for it; else a :class:`ConfigError` of
    ``setting`` (the one "unknown task" check of the simulator, the evaluation and the
    CLI)."""
    if task not in TASKS:
        raise ConfigError(
            setting, f"names an unknown task {task!r}; choose from {', '.join(TASKS)}"
        )
    return task


#: Version of the scene's recorded meaning, written into every grasp file and session.json.
#: 1: the signature spanned descend + close + lift (T = 2.5 s), although the outcome is
#: counted 0.9 s later, after presenting the hand to the camera.  2: the signature spans
#: the whole motion up to the imaging instant, when the outcome is counted (T = 3.4 s).
#: 3: the same world and motion as 2, with every input of the simulation (the arm's path,
#: the bin's symmetries, the drop poses, the task stations) computed so that it has the
#: same bits on every CPU (recorder/exact.py): under version 2, numpy's CPU-dispatched
#: kernels made a grasp differ between an AVX2 and an AVX-512 machine.
#: 4: MuJoCo 4.2.0 instead of 4.0.1 (the same seed gives other grasps), and an insertion
#: that jams counts as failed: the force-limited push lets go there, and under 4.2.0 the
#: lip guides the released marker in, so that ignoring the jam made the 1.5 mm-clearance
#: bore accept 4 mm errors (perturbed insertion trials: 0.53 -> 0.79 success; with the
#: jam counted, 0.49 under both engines).
#: 5: a pile at rest before the hand arrives (issue 22): stiffer marker contacts (solref
#: 0.01 s instead of 0.02 s: capsules no longer sink 4-11 mm into each other under the
#: pile's weight), every settled bin settled until it is at rest by
#: a rest criterion (not for a fixed 1.5 s), and each grasp starting with the pile asleep
#: (MuJoCo's sleeping islands), so that it lies still until the hand touches it.  The
#: friction model is version 4's (recorder/physics.py says why).
#: Files without the key are version 1 and keep their recorded T.
SCENE_VERSION = 5
#: the versions this grasplog can simulate, hence record and resume (versions 1 to 3 were
#: simulated by MuJoCo 4.0.1, which the lock no longer installs; their files still read)
RECORDABLE_VERSIONS = (4, 5)


def check_scene_version(version: int, setting: str = "scene_version") -> int:
    """``version`` if this grasplog can simulate it, else a :class:`ConfigError`."""
    if version not in RECORDABLE_VERSIONS:
        known = " and ".join(str(v) for v in RECORDABLE_VERSIONS)
        older = " (versions 1-3 were simulated by MuJoCo 4.0.1; their files still read)"
        raise ConfigError(
            setting,
            f"must be a scene version this grasplog simulates, {known} (got {version})"
            + (older if 1 <= version <= 3 else ""),
        )
    return version


MAX_GRASPS = 1_000_000  # per session
MAX_MARKERS = 60  # 100 no longer settle in the 20 cm bin


def session_scene_version(session: dict) -> int:
    """The scene version a ``session.json`` was recorded with (absent: version 1)."""
    return int(session.get("scene_version", 1))


@dataclass(frozen=True)
class SceneParams:
    """Everything that defines the simulated world and the blind grasp path.

    Every field is recorded in each grasp file's metadata, so a file stands alone.
    """

    n_markers: int = 30  # markers in the bin
    bin_pool: int = 16  # settled bin states per session (times 8 symmetries)
    settle_time: float = 1.5  # seconds of simulated settling per pooled bin
    approach_noise: float = 0.03  # metres, half-width of the uniform xy approach noise
    depth_noise: float = 0.012  # metres, half-width of the uniform descent-depth noise
    palm_depth: float = 0.12  # metres, nominal palm height above the floor at the bottom
    close_angle: float = 1.85  # radians, final motor angle
    t_descend: float = 0.7  # seconds, above the bin -> into the markers
    t_close: float = 1.0  # seconds, motor ramp
    t_lift: float = 0.8  # seconds, out of the bin
    t_present: float = 0.6  # seconds, move over the palm camera
    t_still: float = 0.3  # seconds, hold still before counting and imaging
    encoder_rate: float = 100.0  # Hz, encoder sampling = control rate
    encoder_resolution_bits: int = 14  # absolute encoder resolution per turn
    encoder_noise: float = 0.0005  # radians, std of encoder noise
    image_width: int = 320  # pixels
    image_height: int = 240  # pixels
    image_noise: float = 4.0  # grey levels, std of sensor noise
    light_variation: float = 0.35  # relative, half-width of key-light intensity variation
    jpeg_quality: int = 90

    @property
    def grasp_duration(self) -> float:
        """T: the span of the grasp signature, seconds.

        "The entire grasp motion" (Sec. III-A): descend, close, lift, present and hold
        still, up to the imaging instant at which the outcome is counted (scene version 2).
        """
        return self.total_duration

    @property
    def total_duration(self) -> float:
        """Simulated seconds per grasp, up to counting and imaging the held markers."""
        return self.t_descend + self.t_close + self.t_lift + self.t_present + self.t_still

    def signature_duration(self, scene_version: int = SCENE_VERSION) -> float:
        """T as recorded by a session of ``scene_version`` (version 1 stopped at the lift)."""
        if scene_version >= 2:
            return self.total_duration
        return self.t_descend + self.t_close + self.t_lift

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> SceneParams:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown scene parameters: {sorted(unknown)}")
        return cls(**d)

    def __post_init__(self) -> None:
        if self.n_markers < 1:
            raise ConfigError("n_markers", "must be at least 1")
        if self.bin_pool < 1:
            raise ConfigError("bin_pool", "must be at least 1")
        if self.encoder_rate <= 0:
            raise ConfigError("encoder_rate", "must be positive")

    @classmethod
    def for_recording(cls, n_markers: int | None = None) -> SceneParams:
        """The scene of a new session: the defaults, ``n_markers`` markers if given
        (at most :data:`MAX_MARKERS`, the most that settle in the bin)."""
        if n_markers is None:
            return cls()
        if n_markers > MAX_MARKERS:
            raise ConfigError(
                "n_markers", f"the bin holds at most {MAX_MARKERS} markers (got {n_markers})"
            )
        return cls(n_markers=n_markers)


@dataclass(frozen=True)
class RecordConfig:
    """What ``grasplog record`` was asked to do."""

    out: Path  # session directory
    grasps: int = 200  # number of grasps in the session
    seed: int = 0  # session seed; grasp i is a function of (seed, i) only
    workers: int = 0  # worker processes; 0 means one per core
    scene: SceneParams = SceneParams()
    bin: str = "fresh"  # "fresh": every grasp from a settled bin; "sequential": see recorder/bin.py
    refill: str = DEFAULT_REFILL  # sequential: the refill rule (recorder/bin.py)
    chains: int = 4  # sequential: independent bin chains, grasp i in chain i % chains
    scene_version: int = SCENE_VERSION  # the simulation (recorder/physics.py)

    def __post_init__(self) -> None:
        check_scene_version(self.scene_version)
        if self.bin not in BIN_MODES:
            raise ConfigError("bin", f"must be one of {', '.join(BIN_MODES)}")
        RefillRule.parse(self.refill)  # a ConfigError if it is not a rule
        if self.bin == "fresh" and self.refill != DEFAULT_REFILL:
            raise ConfigError("refill", "belongs to a sequential bin", add={"bin": "sequential"})
        if self.chains < 1:
            raise ConfigError("chains", f"must be at least 1 (got {self.chains})")
        if self.bin == "sequential" and self.chains > self.grasps:
            raise ConfigError(
                "chains", f"at most one per grasp ({self.chains} chains for {self.grasps} grasps)"
            )
        if self.grasps < 1:
            raise ConfigError("grasps", f"must be at least 1 (got {self.grasps})")
        if self.grasps > MAX_GRASPS:
            raise ConfigError(
                "grasps", f"at most {MAX_GRASPS} per session (got {self.grasps}); record several"
            )
        if self.workers < 0:
            raise ConfigError("workers", f"must be 0 (all cores) or more (got {self.workers})")
        if self.seed < 0:
            raise ConfigError("seed", f"must be a non-negative integer (got {self.seed})")

    @property
    def bin_record(self) -> dict | None:
        """What ``session.json`` records of the bin: None for fresh bins (as it always was)."""
        if self.bin == "fresh":
            return None
        rule = RefillRule.parse(self.refill)
        return {"mode": self.bin, "refill": rule.to_dict(), "chains": self.chains}
