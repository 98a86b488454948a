"""The simulated world: model building and the settled bin pool.

The scene parameters (:class:`~grasplog.recorder.config.SceneParams`) live in :mod:`grasplog.recorder.config`.

The MJCF assets in ``schemas/ground/assets`` describe the hand (``p2_hand.xml``) and the bin
scene (``scene.xml``).  Markers are added here because their number is a parameter.

Grasps are independent trials (the Markov assumption of Sec. IV), so every grasp starts
from a *settled* bin state.  Settling is the expensive part of a reset, so a session
settles a small pool of bins once (:func:`settle_bin_pool`) and each grasp starts from one
of them, transformed by one of the eight symmetries of the square bin, with noise on the
approach (:mod:`grasplog.recorder.grasp`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco  # recorder/__init__.py has set MUJOCO_GL before this runs
import numpy as np
from grasplog.recorder.config import SCENE_VERSION, SceneParams
from grasplog.recorder.exact import quat_z
from grasplog.recorder.physics import apply_physics, physics_of, settle_to_rest
from grasplog.schemas.ground.errors import SessionError
from grasplog.schemas.ground.geometry import SCENE_XML, bin_geometry

#: Encoder channels of the grasp signature, in order (motor first, as in Sec. III-A).
SIGNATURE_JOINTS = ("motor", "finger_0", "finger_1", "finger_2", "finger_3")
ARM_ACTUATORS = ("arm_x", "arm_y", "arm_z", "arm_yaw")

#: the bin of scene.xml (metres): half the inner side, floor top and wall top
BIN_HALF_INNER = bin_geometry().half_inner
BIN_FLOOR_TOP = bin_geometry().floor_top
BIN_WALL_TOP = bin_geometry().wall_top
_MAX_DROPS = 20  # re-drops allowed when a marker spills out of the bin
HAND_HOME = np.array([0.0, 0.0, 0.30])  # metres, wrist position at zero arm joints


def build_spec(params: SceneParams, version: int = SCENE_VERSION) -> mujoco.MjSpec:
    """Load ``scene.xml`` (which includes the hand), add ``params.n_markers`` markers and
    give them the physics of scene ``version`` (:mod:`grasplog.recorder.physics`)."""
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    marker_class = spec.find_default("marker")
    for i in range(params.n_markers):
        body = spec.worldbody.add_body(name=f"marker_{i}", pos=[0.0, 0.0, 0.5 + 0.03 * i])
        body.add_freejoint(name=f"marker_{i}")
        body.add_geom(marker_class, name=f"marker_{i}")
    apply_physics(spec, physics_of(version), params.n_markers)
    return spec


def build_model(params: SceneParams, version: int = SCENE_VERSION) -> mujoco.MjModel:
    """Compile the scene of ``version`` with its markers."""
    return build_spec(params, version).compile()


@dataclass(frozen=True)
class ModelIndex:
    """Addresses into a compiled model that the simulation needs every step."""

    sensor_adr: np.ndarray  # (5,) sensordata addresses of the encoders, SIGNATURE_JOINTS order
    sig_qvel_adr: np.ndarray  # (5,) dof addresses of the signature joints
    tendon_ids: np.ndarray  # (4,) coupling tendons, finger order
    arm_act: np.ndarray  # (4,) actuator ids x, y, z, yaw
    motor_act: int
    marker_qpos: np.ndarray  # (n, 7) qpos addresses of each marker's free joint
    marker_qvel: np.ndarray  # (n, 6)
    marker_body: np.ndarray  # (n,)
    palm_site: int
    hand_body: int
    camera: int
    key_light: int

    @classmethod
    def of(cls, model: mujoco.MjModel) -> ModelIndex:
        def jid(name):
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

        def aid(name):
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

        sensor_adr = []
        for name in SIGNATURE_JOINTS:
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"enc_{name}")
            sensor_adr.append(model.sensor_adr[sid])
        markers = [jid(f"marker_{i}") for i in range(model.njnt) if jid(f"marker_{i}") >= 0]
        qpos = np.array([model.jnt_qposadr[j] + np.arange(7) for j in markers], dtype=int)
        qvel = np.array([model.jnt_dofadr[j] + np.arange(6) for j in markers], dtype=int)
        return cls(
            sensor_adr=np.array(sensor_adr, dtype=int),
            sig_qvel_adr=np.array([model.jnt_dofadr[jid(n)] for n in SIGNATURE_JOINTS]),
            tendon_ids=np.array(
                [
                    mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, f"couple_{k}")
                    for k in range(4)
                ]
            ),
            arm_act=np.array([aid(n) for n in ARM_ACTUATORS], dtype=int),
            motor_act=aid("motor"),
            marker_qpos=qpos.reshape(-1, 7),
            marker_qvel=qvel.reshape(-1, 6),
            marker_body=np.array([model.jnt_bodyid[j] for j in markers], dtype=int),
            palm_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "palm"),
            hand_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "hand"),
            camera=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "palm_camera"),
            key_light=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "key"),
        )


def _drop_markers(model, data, index: ModelIndex, rng: np.random.Generator) -> None:
    """Stack markers in crossed layers above the bin floor and give them a random kick.

    Layers alternate between x- and y-aligned markers (five per layer, 32 mm apart) so no
    two markers start interpenetrating; random yaw jitter, offsets and velocities make the
    settled pile a jumble.
    """
    per_layer = 5
    for i in range(len(index.marker_body)):
        layer, slot = divmod(i, per_layer)
        across = (slot - 2) * 0.032 + rng.uniform(-0.003, 0.003)
        along = rng.uniform(-0.02, 0.02)
        x, y = (along, across) if layer % 2 == 0 else (across, along)
        yaw = (0.0 if layer % 2 == 0 else np.pi / 2) + rng.uniform(-0.1, 0.1)
        z = BIN_FLOOR_TOP + 0.012 + 0.022 * layer
        # capsule axis is local z: lay it along x (rotate about y), then yaw about world z
        lay = np.array([math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0])  # a quarter turn about y
        turn = quat_z(yaw)
        q = np.empty(4)
        mujoco.mju_mulQuat(q, turn, lay)
        adr = index.marker_qpos[i]
        data.qpos[adr[:3]] = (x, y, z)
        data.qpos[adr[3:]] = q
        vel = index.marker_qvel[i]
        data.qvel[vel[:3]] = rng.uniform(-0.08, 0.08, 3)
        data.qvel[vel[3:]] = rng.uniform(-1.5, 1.5, 3)


def park_hand(model, data, index: ModelIndex, lift: float = 0.25) -> None:
    """Put the hand ``lift`` metres above home, out of the way, and hold it there."""
    z_joint = model.actuator_trnid[index.arm_act[2], 0]
    data.qpos[model.jnt_qposadr[z_joint]] = lift
    data.ctrl[index.arm_act[2]] = lift


def marker_centres(index: ModelIndex):
    """``centres(data)``: the (n, 3) marker centres of ``data`` (a free joint's qpos is its
    world pose)."""
    return lambda data: data.qpos[index.marker_qpos[:, :3]]


def settle_bin_pool(
    params: SceneParams,
    seed: int,
    model: mujoco.MjModel | None = None,
    version: int = SCENE_VERSION,
) -> np.ndarray:
    """Settle ``params.bin_pool`` bins of markers; return their qpos, shape (pool, nq).

    Each pooled bin is dropped from a seed-derived lattice and simulated with the hand
    parked at home: for ``params.settle_time`` (scene version 4), or for at least that
    and then until it is at rest (version 5, :func:`grasplog.recorder.physics.settle_to_rest`).
    A bin that spilled a marker, or did not come to rest, is dropped again.
    Deterministic in ``seed``.
    """
    physics = physics_of(version)
    model = model or build_model(params, version)
    index = ModelIndex.of(model)
    data = mujoco.MjData(model)
    n_steps = int(round(params.settle_time / model.opt.timestep))
    centres = marker_centres(index)
    pool = np.empty((params.bin_pool, model.nq))
    for b in range(params.bin_pool):
        restless = 0
        for attempt in range(_MAX_DROPS):
            rng = np.random.default_rng([seed, 0xB1, b, attempt])
            mujoco.mj_resetData(model, data)
            park_hand(model, data, index)
            _drop_markers(model, data, index, rng)
            mujoco.mj_forward(model, data)
            if physics.rests:
                rested = settle_to_rest(model, data, centres, physics, params.settle_time)
            else:
                mujoco.mj_step(model, data, nstep=n_steps)
                rested = True
            restless += not rested
            xy = data.qpos[index.marker_qpos[:, :2]]
            if rested and np.all(np.abs(xy) < BIN_HALF_INNER):
                break  # every marker stayed in the bin, and the bin is at rest
        else:
            why = (
                f"did not come to rest within {physics.settle_cap:g} s in {restless}"
                if restless
                else "kept spilling out of the bin in"
            )
            raise SessionError(
                f"markers {why} of {_MAX_DROPS} drops; "
                f"n_markers={params.n_markers} is probably too many for the bin"
            )
        data.qvel[:] = 0.0
        pool[b] = data.qpos
    return pool
