"""The physics of each scene version: the marker contacts, how a bin comes to rest, and
whether a grasp starts with the pile asleep.

Version 4 is ``scene.xml`` as it is: a pooled bin settles for ``settle_time`` (1.5 s) and
every grasp starts from it with the markers awake.  Measured from its files, that pile is
still sliding when the hand arrives (median 2.5 mm/s, 90th percentile 16-22 mm/s in the
first 0.1 s of a grasp, ``bench/bench_rest.py``), and its markers sink 4-11 mm into each
other under the pile's weight (``bench/bench_settle.py``).

Version 5 (issue 22) changes three things, each for the real bin's sake:

* **Stiffer marker contacts**: ``solref`` 0.01 s instead of MuJoCo's 0.02 s (0.01 s is
  twice the 5 ms step, the stiffest MuJoCo advises).  A contact's steady penetration
  scales with the square of that time constant, so hard plastic capsules under the pile
  no longer overlap by a quarter of their radius (deepest penetration in settled piles:
  4-11 mm before, under 1 mm after).
* **A bin at rest**: a pooled bin settles for at least ``settle_time`` and then until the
  rest criterion holds: every marker's centre moves less than :attr:`rest_speed` x
  :attr:`rest_window` over a window of :attr:`rest_window` (2 mm/s over 0.1 s, the way
  the files are measured).  A bin not at rest after :attr:`settle_cap` is dropped again,
  as a bin that spilled is.  A sequential bin settles the same way between two grasps.
* **Sleeping islands**: each grasp starts with the markers asleep where the settled bin
  left them (MuJoCo's ``sleep="init"`` at that pose), so the pile lies exactly still until
  something awake touches it.  A marker the hand touches wakes its island, the pile.

What version 5 keeps: the friction model (pyramidal cones, impratio 1).  MuJoCo's
modelling guide advises elliptic cones with a large impratio against slip, and under
them a settled pile does come to rest (``bench/bench_settle.py``); but the same 40 grasps
then hold 2 or more markers in 26 against 5 and come up empty in 5 against 18
(``bench/bench_solver.py --grasps 40 --seed 1``, version 5's contacts, elliptic cones with
impratio 10 against pyramidal), which the real hand's mix of both failure kinds
contradicts.  Under pyramidal cones MuJoCo's soft friction never quite stops a loaded
pile creeping (restarted awake from rest, a settled version-5 pile creeps at 0.41 mm/s
median, 1.4 mm/s p90), which is why the rest criterion is 2 mm/s and not lower, and why
the pile is put to sleep once it holds: asleep, it does not creep.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from grasplog.recorder.config import check_scene_version


@dataclass(frozen=True)
class ScenePhysics:
    """What a scene version simulates beyond ``scene.xml`` (see the module docstring)."""

    version: int
    marker_solref: tuple[float, float] | None = None  # None: scene.xml's (MuJoCo's 0.02 s, 1)
    rest_speed: float | None = None  # m/s; None: a bin settles for settle_time, no criterion
    rest_window: float = 0.1  # seconds the rest speed is measured over
    settle_cap: float = 10.0  # seconds of settling after which a bin counts as not at rest
    sleep: bool = False  # grasps start with the markers asleep (MuJoCo's sleeping islands)

    @property
    def rests(self) -> bool:
        """Whether bins settle until the rest criterion holds."""
        return self.rest_speed is not None


PHYSICS = {
    4: ScenePhysics(4),
    5: ScenePhysics(5, marker_solref=(0.01, 1.0), rest_speed=0.002, sleep=True),
}


def physics_of(version: int) -> ScenePhysics:
    """The physics of scene ``version`` (a :class:`ConfigError` if it is not simulated)."""
    return PHYSICS[check_scene_version(version)]


def apply_physics(spec: mujoco.MjSpec, physics: ScenePhysics, n_markers: int) -> None:
    """Give the markers of ``spec`` (``marker_0`` ...) the contacts and sleep policy of
    ``physics`` and enable MuJoCo's sleeping where it asks for it."""
    for i in range(n_markers):
        if physics.marker_solref is not None:
            spec.geom(f"marker_{i}").solref = list(physics.marker_solref)
        if physics.sleep:
            spec.body(f"marker_{i}").sleep = mujoco.mjtSleepPolicy.mjSLEEP_INIT
    if physics.sleep:
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)


def window_speeds(before: np.ndarray, after: np.ndarray, window: float) -> np.ndarray:
    """Speed of each marker centre (m/s) from its positions ``before`` and ``after`` a
    window of ``window`` seconds, (n, 3) each: how the recorded poses measure it."""
    return np.linalg.norm(after - before, axis=1) / window


def settle_to_rest(
    model: mujoco.MjModel, data: mujoco.MjData, centres, physics: ScenePhysics, min_time: float
) -> bool:
    """Simulate ``data`` for ``min_time`` s and then, by windows of ``physics.rest_window``,
    until no marker centre (``centres(data)``, (n, 3)) moved faster than
    ``physics.rest_speed`` over the last window, at most ``physics.settle_cap`` s in all.

    Sleeping is off while settling (the criterion, not MuJoCo's, decides what is at rest).
    Returns whether the bin came to rest.
    """
    sleep = int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    flags = model.opt.enableflags
    model.opt.enableflags = flags & ~sleep
    try:
        dt = model.opt.timestep
        mujoco.mj_step(model, data, nstep=int(round(min_time / dt)))
        window = int(round(physics.rest_window / dt))
        budget = int(round(max(physics.settle_cap - min_time, 0.0) / dt))
        before = centres(data).copy()
        for _ in range(max(1, budget // window)):
            mujoco.mj_step(model, data, nstep=window)
            after = centres(data).copy()
            if window_speeds(before, after, window * dt).max() < physics.rest_speed:
                return True
            before = after
        return False
    finally:
        model.opt.enableflags = flags
