"""Post-grasp task physics: placing, dropping and inserting a held marker in MuJoCo.

The state-parameterised action ``a_p`` of the post-grasp paper (Sec. II) is simulated here:
the robot believes the held marker is at in-hand state ``p`` and moves so that a marker at
``p`` would be on target; the marker really is at ``x``.  :func:`run_trial` says whether the
task succeeded.  State and action, how an action is executed, the release model and the
success criteria: docs/recording.md, "Post-grasp task physics".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco  # recorder/__init__.py has set MUJOCO_GL before this runs
import numpy as np
from grasplog.recorder.config import check_task
from grasplog.recorder.exact import min_jerk, quat_x, quat_z
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.geometry import TASKS_XML, task_marker_geometry
from grasplog.schemas.ground.inhand import wrap_axis

#: the task marker of tasks.xml (metres): cylinder radius and half its length
MARKER_RADIUS = task_marker_geometry().radius
MARKER_HALF_LENGTH = task_marker_geometry().half_length
PLATE_THICKNESS = 0.006  # metres, dropping plate
PLATE_HALF_EXTENT = 0.15  # metres, half-side of the dropping plate
BORE_WALL_THICKNESS = 0.010  # metres, walls of the insertion bore
BORE_TOP = 0.060  # metres, top of the bore walls above the fixture base
BORE_DEPTH = 0.050  # metres, wall top to bore floor
N_BORE_SIDES = 8  # octagonal bore

_TARGET_SITES = {"place": "place_target", "drop": "drop_target", "insert": "insert_target"}


@dataclass(frozen=True)
class TaskParams:
    """Geometry, release and judging parameters of the three tasks.

    Attributes
    ----------
    table_height : float
        Metres, top of the placing table above the floor.
    drop_hole : float
        Metres, side of the square hole in the dropping plate (inscribed diameter).
    insert_clearance : float
        Metres, radial clearance between the marker and the flats of the octagonal bore.
    insert_lip : float
        Metres, radius of the rounded lip on the bore's top edges (acts as a chamfer).
    insert_depth : float
        Metres, how far below the top of the bore walls the marker's lowest point must get.
    release_height : float
        Metres, gap between the believed marker's lower end and the station surface
        (table top, plate top, top of the bore lip) at release.
    min_gap : float
        Metres, smallest gap between the true marker and the surface at release.
    place_duration, drop_duration, insert_duration : float
        Seconds of simulation after release.
    speed_noise : float
        Metres per second, standard deviation of each release velocity component.
    spin_noise : float
        Radians per second, standard deviation of each release angular velocity component.
    upright_tol : float
        Radians, largest tilt of a placed marker's axis from vertical that counts as upright.
    still_speed : float
        Metres per second, a placed marker is still below this centre speed...
    still_spin : float
        Radians per second, ...and below this angular speed.
    """

    table_height: float = 0.10  # m
    drop_hole: float = 0.040  # m
    insert_clearance: float = 0.0015  # m
    insert_lip: float = 0.005  # m
    insert_depth: float = 0.030  # m
    release_height: float = 0.005  # m
    min_gap: float = 0.001  # m
    place_duration: float = 1.5  # s
    drop_duration: float = 0.8  # s
    insert_duration: float = 0.5  # s
    push_stroke: float = 0.045  # m, lip 5 + release 5 + 35 mm into the bore
    push_duration: float = 0.3  # s
    push_lag: float = 0.004  # m, most the gripper frame may lead the marker (force limit)
    insert_compliance: float = 0.003  # m, sideways deflection at which the insertion jams
    speed_noise: float = 0.02  # m/s
    spin_noise: float = 0.3  # rad/s
    upright_tol: float = np.deg2rad(5.0)  # rad
    still_speed: float = 0.01  # m/s
    still_spin: float = 0.1  # rad/s

    def motion_time(self, task: str) -> float:
        """Seconds of simulated motion of an executed ``task`` (:func:`run_trial`): the
        insertion's push, then the task's settle time."""
        settle = float(getattr(self, f"{check_task(task)}_duration"))
        return settle + self.push_duration if task == "insert" else settle

    def __post_init__(self) -> None:
        if not MARKER_RADIUS < self.drop_hole / 2 < PLATE_HALF_EXTENT:
            raise ValueError(
                f"TaskParams: drop_hole must be between {2 * MARKER_RADIUS} and "
                f"{2 * PLATE_HALF_EXTENT} m (got {self.drop_hole})"
            )
        if self.insert_clearance <= 0 or self.insert_lip <= 0 or self.table_height <= 0:
            raise ValueError(
                "TaskParams: insert_clearance, insert_lip and table_height must be positive"
            )
        if not 0 < self.insert_depth <= BORE_DEPTH:
            raise ValueError(f"TaskParams: insert_depth must be in (0, {BORE_DEPTH}] m")


@dataclass
class TrialResult:
    """Outcome of one simulated task trial.

    Attributes
    ----------
    success : bool
    final_pose : ndarray, shape (7,)
        Marker position (m) and quaternion (w x y z) in the world at the end.
    details : dict
        Release errors, the quantities success was judged on, MuJoCo warning counts.
    """

    success: bool
    final_pose: np.ndarray
    details: dict = field(default_factory=dict)
    #: ``(K, 8)`` rows ``(t, x, y, z, qw, qx, qy, qz)``: the marker's world pose sampled
    #: from the release on (empty unless ``run_trial(..., sample_rate=...)``)
    trajectory: np.ndarray = field(default_factory=lambda: np.zeros((0, 8)))


# -- geometry -------------------------------------------------------------------------------
def station_geoms(params: TaskParams) -> dict[str, dict[str, np.ndarray]]:
    """Sizes and poses (in the station body frame) of the parametrised geoms.

    Returns a mapping geom name -> attributes (``size``, ``pos``, ``quat`` or ``fromto``);
    at default parameters these are the numbers written in ``tasks.xml``.
    """
    out: dict[str, dict[str, np.ndarray]] = {}
    h = params.table_height
    out["table_top"] = {"size": np.array([0.2, 0.2, h / 2]), "pos": np.array([0, 0, h / 2])}
    hw, e, zc = params.drop_hole / 2, PLATE_HALF_EXTENT, 0.2 - PLATE_THICKNESS / 2
    t = PLATE_THICKNESS / 2
    for name, sign in (("plate_px", 1), ("plate_nx", -1)):
        out[name] = {
            "size": np.array([(e - hw) / 2, e, t]),
            "pos": np.array([sign * (e + hw) / 2, 0, zc]),
        }
    for name, sign in (("plate_py", 1), ("plate_ny", -1)):
        out[name] = {
            "size": np.array([hw, (e - hw) / 2, t]),
            "pos": np.array([0, sign * (e + hw) / 2, zc]),
        }
    r_in = MARKER_RADIUS + params.insert_clearance  # inscribed radius of the bore
    half_t = BORE_WALL_THICKNESS / 2
    half_w = (r_in + BORE_WALL_THICKNESS) * math.tan(math.pi / N_BORE_SIDES)
    rho = params.insert_lip
    r_corner = (r_in + rho) / math.cos(math.pi / N_BORE_SIDES)
    for k in range(N_BORE_SIDES):
        a = 2 * math.pi * k / N_BORE_SIDES
        c = r_in + half_t
        out[f"bore_wall_{k}"] = {
            "size": np.array([half_t, half_w, BORE_DEPTH / 2]),
            "pos": np.array([c * math.cos(a), c * math.sin(a), BORE_TOP - BORE_DEPTH / 2]),
            "quat": quat_z(a),
        }
        a0, a1 = a - math.pi / N_BORE_SIDES, a + math.pi / N_BORE_SIDES
        out[f"bore_lip_{k}"] = {
            "size": np.array([rho, 0, 0]),
            "fromto": np.array(
                [
                    *(r_corner * math.cos(a0), r_corner * math.sin(a0), BORE_TOP),
                    *(r_corner * math.cos(a1), r_corner * math.sin(a1), BORE_TOP),
                ]
            ),
        }
    return out


def build_task_model(params: TaskParams = TaskParams()) -> mujoco.MjModel:
    """Compile ``tasks.xml`` with the parametrised geoms rewritten from ``params``."""
    spec = mujoco.MjSpec.from_file(str(TASKS_XML))
    for name, attrs in station_geoms(params).items():
        geom = spec.geom(name)
        for key, value in attrs.items():
            setattr(geom, key, value)
    spec.site("place_target").pos = [0, 0, params.table_height]
    return spec.compile()


_MODEL_CACHE: dict[TaskParams, mujoco.MjModel] = {}


def _model(params: TaskParams) -> mujoco.MjModel:
    if params not in _MODEL_CACHE:
        _MODEL_CACHE.clear()  # one parameter set at a time is the common case
        _MODEL_CACHE[params] = build_task_model(params)
    return _MODEL_CACHE[params]


# -- the action -----------------------------------------------------------------------------
def _check_state(v: np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(v, dtype=float)
    if arr.shape != (3,):
        raise DataError(
            f"{what} must be the planar in-hand state (x_palm, y_palm, axis_angle), "
            f"shape (3,); got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{what} must be finite; got {arr}")
    return arr


def release_errors(state: np.ndarray, action: np.ndarray) -> tuple[float, float, float]:
    """World-frame release errors of the true marker relative to the believed one.

    The action error of :func:`grasplog.schemas.ground.inhand.action_error` as the release sees it.

    Returns
    -------
    lateral : float
        Metres along world y (in-palm error across the believed axis).
    down : float
        Metres downward (in-palm error along the believed axis).
    tilt : float
        Radians, tilt of the marker axis from vertical about world x, in ``[-pi/2, pi/2)``.
    """
    # action_error's formula in scalar arithmetic: these numbers go into the simulation,
    # and numpy's cos and sin are not the same in the last bit on every CPU (exact.py)
    dx, dy = float(state[0] - action[0]), float(state[1] - action[1])
    c, s = math.cos(action[2]), math.sin(action[2])
    axial, lateral = dx * c + dy * s, -dx * s + dy * c
    return lateral, axial, float(wrap_axis(state[2] - action[2]))


def _surface_height(task: str, target_z: float, params: TaskParams) -> float:
    """Height of what the marker's lower end meets first (the bore lip for insertion)."""
    return target_z + params.insert_lip if task == "insert" else target_z


def release_pose(
    task: str, target: np.ndarray, state: np.ndarray, action: np.ndarray, params: TaskParams
) -> tuple[np.ndarray, np.ndarray, dict]:
    """World position and quaternion of the true marker at release, and the errors."""
    lateral, down, tilt = release_errors(state, action)
    surface = _surface_height(task, float(target[2]), params)
    # vertical extent of the tilted cylinder below its centre
    reach = MARKER_HALF_LENGTH * math.cos(tilt) + MARKER_RADIUS * abs(math.sin(tilt))
    z = surface + params.release_height + MARKER_HALF_LENGTH - down
    z_min = surface + params.min_gap + reach
    pos = np.array([target[0], target[1] + lateral, max(z, z_min)])
    quat = quat_x(tilt)  # about world x
    errors = {"lateral": lateral, "down": down, "tilt": tilt, "raised": bool(z < z_min)}
    return pos, quat, errors


class _Sampler:
    """Steps the simulation and keeps the marker pose every ``every`` steps (0: never)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, every: int) -> None:
        self.model, self.data, self.every = model, data, every
        self.rows: list[np.ndarray] = []
        self._k = 0
        self._keep()

    def _keep(self) -> None:
        if self.every and self._k % self.every == 0:
            self.rows.append(np.concatenate([[self.data.time], self.data.qpos[:7]]))

    def step(self, n: int = 1) -> None:
        if not self.every:
            mujoco.mj_step(self.model, self.data, nstep=n)
            return
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)
            self._k += 1
            self._keep()

    def trajectory(self) -> np.ndarray:
        return np.array(self.rows).reshape(-1, 8)


def _push(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    pos: np.ndarray,
    quat: np.ndarray,
    p: TaskParams,
    sampler: _Sampler,
) -> None:
    """Insertion stroke: the gripper holds the marker compliantly and pushes it straight down.

    The gripper frame starts at the marker's release pose and moves down by ``push_stroke``
    (minimum-jerk, ``push_duration``); then the grip opens and :func:`run_trial` lets the
    marker settle for ``insert_duration``. The wrist is compliant but not endlessly:

    * force limit: the gripper frame never runs more than ``push_lag`` below the marker
      (a spring pushing with bounded force), so a marker sitting on the lip is pressed,
      not driven through it;
    * jam: if the lip deflects the marker's lower end more than ``insert_compliance``
      sideways from where the gripper frame holds it (by shifting or tilting the
      marker), the stroke stops and the hand lets go (a force/torque-limited insertion
      aborts there).

    Returns ``(jammed, depth the gripper frame reached below its start)``.
    """
    grip = model.equality("grip").id
    mocap = model.body("gripper").mocapid[0]
    data.mocap_pos[mocap], data.mocap_quat[mocap] = pos, quat
    data.eq_active[grip] = 1
    n = int(round(p.push_duration / model.opt.timestep))
    held_end = np.empty(9)
    mujoco.mju_quat2Mat(held_end, quat)
    end_offset = -MARKER_HALF_LENGTH * held_end.reshape(3, 3)[:, 2]  # lower end, gripper frame
    marker = np.empty(9)
    jammed = False
    for k in range(n):
        target = pos[2] - p.push_stroke * min_jerk((k + 1) / n)
        data.mocap_pos[mocap, 2] = max(target, data.qpos[2] - p.push_lag)
        sampler.step()
        mujoco.mju_quat2Mat(marker, data.qpos[3:7])
        end = data.qpos[:3] - MARKER_HALF_LENGTH * marker.reshape(3, 3)[:, 2]
        if (
            math.hypot(*(end[:2] - data.mocap_pos[mocap, :2] - end_offset[:2]))
            > p.insert_compliance
        ):
            jammed = True
            break
    data.eq_active[grip] = 0
    return jammed, float(pos[2] - data.mocap_pos[mocap, 2])


# -- the trial ------------------------------------------------------------------------------
def trial_rng(seed: int) -> np.random.Generator:
    """The random stream of one trial (release velocity noise)."""
    return np.random.default_rng([int(seed), 0x7A5C])


def _axis_tilt(quat: np.ndarray) -> float:
    """Radians between the marker axis and the vertical (axis direction ignored)."""
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    return float(np.arccos(np.clip(abs(mat[8]), 0.0, 1.0)))


def _judge(task: str, data: mujoco.MjData, target: np.ndarray, params: TaskParams) -> dict:
    pos, quat = data.qpos[:3], data.qpos[3:7]
    tilt = _axis_tilt(quat)
    low = pos[2] - MARKER_HALF_LENGTH * np.cos(tilt) - MARKER_RADIUS * np.sin(tilt)
    out = {"final_tilt": tilt, "lowest_point": float(low)}
    if task == "place":
        speed = float(np.linalg.norm(data.qvel[:3]))
        spin = float(np.linalg.norm(data.qvel[3:6]))
        height = float(pos[2] - target[2] - MARKER_HALF_LENGTH)
        out |= {"speed": speed, "spin": spin, "height_error": height}
        out["success"] = bool(
            tilt < params.upright_tol
            and abs(height) < 0.002  # metres: standing on its end on the table
            and speed < params.still_speed
            and spin < params.still_spin
        )
    elif task == "drop":
        out["success"] = bool(pos[2] < target[2] - PLATE_THICKNESS)
    else:
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, quat)
        axis = mat.reshape(3, 3)[:, 2]
        end = pos - np.sign(axis[2] or 1.0) * MARKER_HALF_LENGTH * axis  # lower end centre
        off_axis = float(np.linalg.norm(end[:2] - target[:2]))
        depth = float(target[2] - low)
        out |= {"inserted_depth": depth, "end_off_axis": off_axis}
        out["success"] = bool(
            depth >= params.insert_depth
            and off_axis < MARKER_RADIUS + params.insert_clearance  # inside the bore
        )
    return out


def run_trial(
    task: str,
    state: np.ndarray,
    action: np.ndarray,
    seed: int,
    params: TaskParams = TaskParams(),
    sample_rate: float | None = None,
) -> TrialResult:
    """Execute the action ``a_p`` for a marker truly at ``state`` and judge the outcome.

    Deterministic: equal arguments give equal results.

    Parameters
    ----------
    task : {"place", "drop", "insert"}
    state : ndarray, shape (3,)
        True in-hand state ``(x_palm, y_palm, axis_angle)``: metres, metres, radians
        (the angle is periodic in ``[0, pi)``; any real value is accepted).
    action : ndarray, shape (3,)
        The state ``p`` the robot believes, in the same units.
    seed : int
        Seeds the release velocity noise; equal inputs give equal results.
    params : TaskParams
    sample_rate : float, optional
        Hertz; when given, :attr:`TrialResult.trajectory` holds the marker pose at this
        rate (time from the release), for recording.

    Returns
    -------
    TrialResult

    Raises
    ------
    schemas.ground.errors.ConfigError
        Unknown task.
    schemas.ground.errors.DataError
        ``state`` or ``action`` not a finite (3,) vector.
    """
    check_task(task)
    state = _check_state(state, "state")
    action = _check_state(action, "action")
    model = _model(params)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    target = data.site_xpos[model.site(_TARGET_SITES[task]).id].copy()

    pos, quat, errors = release_pose(task, target, state, action, params)
    rng = trial_rng(seed)
    data.qpos[:3], data.qpos[3:7] = pos, quat
    data.qvel[:3] = rng.normal(0.0, params.speed_noise, 3)
    data.qvel[3:6] = rng.normal(0.0, params.spin_noise, 3)
    duration = getattr(params, f"{task}_duration")  # the settle time (motion_time: the whole)
    every = 0
    if sample_rate is not None:
        if not sample_rate > 0:
            raise ValueError(f"sample_rate must be positive, got {sample_rate}")
        every = max(1, int(round(1.0 / (sample_rate * model.opt.timestep))))
    sampler = _Sampler(model, data, every)
    if task == "insert":
        errors["jammed"], errors["push_depth"] = _push(model, data, pos, quat, params, sampler)
    sampler.step(int(round(duration / model.opt.timestep)))

    warnings = {
        mujoco.mjtWarning(i).name: int(data.warning[i].number)
        for i in range(len(data.warning))
        if data.warning[i].number
    }
    judged = _judge(task, data, target, params)
    # a jammed insertion is an aborted one (the force/torque-limited push let go): whatever
    # the released marker does afterwards is not the action succeeding (scene version 4)
    success = judged.pop("success") and not warnings and not errors.get("jammed", False)
    details = {"task": task, "release_pos": pos, **errors, **judged, "warnings": warnings}
    return TrialResult(
        success=success,
        final_pose=data.qpos[:7].copy(),
        details=details,
        trajectory=sampler.trajectory(),
    )
