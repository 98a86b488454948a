"""One blind bin-picking grasp in MuJoCo: the grasp state machine and what it observes.

The arm follows a preprogrammed path (Sec. III-A: "a robotic manipulator blindly drives
the hand in and out of the bin"): descend into the markers, close the hand, lift out,
present the palm to the camera, hold still.  Variation comes only from the seed: which
settled bin, which of the bin's eight symmetries, and small noise on the approach (xy
offset, yaw, depth) and on the lighting of the palm camera.

:class:`GraspSimulator` runs grasps and returns :class:`GraspTrace` objects (arrays
only); writing them to MCAP is :mod:`grasplog.recorder.grasp_file`'s job.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import mujoco  # recorder/__init__.py has set MUJOCO_GL before this runs
import numpy as np
from grasplog.recorder.config import SCENE_VERSION, SceneParams
from grasplog.recorder.exact import (
    QUARTER_TURN_QUATS,
    in_frame,
    min_jerk,
    rot_in_frame,
    rotate_xy_quarter_turns,
)
from grasplog.recorder.physics import physics_of, settle_to_rest
from grasplog.recorder.scene import (
    BIN_HALF_INNER,
    BIN_WALL_TOP,
    HAND_HOME,
    ModelIndex,
    build_model,
    marker_centres,
    park_hand,
)
from grasplog.schemas.ground.inhand import in_hold
from grasplog.schemas.recording.decisions import LiveDecision, LiveTaskDecision

STATION_X = 0.38  # metres, x of the palm camera station
STATION_Z = 0.33  # metres, wrist height over the camera


class Phase(enum.IntEnum):
    """Phases of the grasp state machine (Fig. 2 a-b)."""

    DESCEND = 1
    CLOSE = 2
    LIFT = 3
    PRESENT = 4
    STILL = 5
    DONE = 6


@dataclass
class HeldMarker:
    """Ground-truth pose of one held marker in the palm frame."""

    marker: int  # index of the marker body in the scene
    position: np.ndarray  # (3,) metres, palm frame
    quaternion: np.ndarray  # (4,) w x y z, palm frame
    r: float  # metres, distance of the marker centre from the palm axis
    theta: float  # radians, polar angle of the marker centre in the palm plane
    axis_angle: float  # radians in [0, pi), direction of the marker axis in the palm plane
    tilt: float  # radians, angle between the marker axis and the palm plane


T_ABORT_BACK = 0.4  # seconds, an abort moves the closed hand back over the bin, up...
T_ABORT_OPEN = 0.3  # seconds, ...then opens it: the abort motion, the abort cost R


@dataclass
class GraspTrace:
    """Everything the simulator observed during one grasp (arrays, no I/O)."""

    grasp_id: int
    t: np.ndarray  # (S,) seconds since grasp start, encoder sample times
    position: np.ndarray  # (S, 5) encoder readings, radians (motor, finger_0..3)
    velocity: np.ndarray  # (S, 5) rad/s
    effort: np.ndarray  # (S, 5) motor torque, finger coupling torques, N m
    hand_pose: np.ndarray  # (S, 7) wrist position (m) and quaternion w x y z, world
    palm_pose: np.ndarray  # (7,) palm frame in world at imaging time
    palm_in_wrist: np.ndarray  # (7,) fixed pose of the palm frame in the wrist frame
    phases: list[tuple[float, Phase]]  # (start time, phase)
    marker_t: np.ndarray  # (F,) seconds, times of marker pose snapshots
    marker_poses: np.ndarray  # (F, n_markers, 7) world poses
    held: list[HeldMarker]
    image: np.ndarray  # (H, W, 3) uint8 RGB palm-camera frame after the lift
    image_time: float  # seconds
    camera_pose: np.ndarray  # (7,) camera frame in world (optical: +z forward, +y down)
    approach: dict = field(default_factory=dict)  # the noise drawn for this grasp
    decisions: list[LiveDecision] = field(default_factory=list)  # live attempts only
    task: LiveTaskDecision | None = None  # live attempts with a post-grasp task only
    aborted_at: float | None = None  # seconds, t_i of the abort (None: ran to the end)
    bin: dict | None = None  # sequential bins: the rule and state at the start (recorder/bin.py)

    @property
    def n_held(self) -> int:
        return len(self.held)

    @property
    def success(self) -> bool:
        """Singulation: exactly one marker held after the lift (never for an aborted attempt)."""
        return self.n_held == 1 and self.aborted_at is None

    @property
    def duration(self) -> float:
        """Simulated seconds the attempt took (up to imaging, or to the end of the abort)."""
        return float(self.t[-1])


def grasp_rng(seed: int, grasp_id: int) -> np.random.Generator:
    """The random stream of one grasp: independent of workers and of other grasps."""
    return np.random.default_rng([seed, 0x6A, grasp_id])


def _symmetry(qpos: np.ndarray, index: ModelIndex, k: int) -> np.ndarray:
    """Apply symmetry k (0..7) of the square bin to the markers: k%4 quarter turns, mirror if k>=4."""
    qpos = qpos.copy()
    pos = qpos[index.marker_qpos[:, :3]]
    quat = qpos[index.marker_qpos[:, 3:]]
    if k >= 4:  # mirror in the plane x = 0; capsules are mirror-symmetric
        pos[:, 0] *= -1
        quat = quat * np.array([1.0, 1.0, -1.0, -1.0])
    turns = k % 4
    if turns:
        pos[:, :2] = rotate_xy_quarter_turns(pos[:, :2], turns)
        rz = QUARTER_TURN_QUATS[turns]
        quat = np.array([_quat_mul(rz, q) for q in quat])
    qpos[index.marker_qpos[:, :3]] = pos
    qpos[index.marker_qpos[:, 3:]] = quat
    return qpos


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


def _mat_to_quat(mat: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_mat2Quat(out, np.ascontiguousarray(mat, dtype=float).ravel())
    return out


class GraspSimulator:
    """Runs grasps of one scene from one session seed and a settled bin pool.

    Parameters
    ----------
    params : SceneParams
    seed : int
        Session seed; grasp ``i`` draws from ``grasp_rng(seed, i)`` only.
    bin_pool : ndarray, shape (pool, nq)
        Settled bin states from :func:`grasplog.recorder.scene.settle_bin_pool`.
    render : bool
        Render the palm-camera frame (off for pure physics benchmarks).
    scene_version : int
        The simulation (:mod:`grasplog.recorder.physics`): a session's own version.
    """

    def __init__(
        self,
        params: SceneParams,
        seed: int,
        bin_pool: np.ndarray,
        render: bool = True,
        scene_version: int = SCENE_VERSION,
    ):
        self.params = params
        self.seed = seed
        self.scene_version = scene_version
        self.physics = physics_of(scene_version)
        self.model = build_model(params, scene_version)
        if bin_pool.shape[1] != self.model.nq:
            raise ValueError("bin pool does not match the scene (different number of markers?)")
        self.bin_pool = bin_pool
        self.data = mujoco.MjData(self.model)
        self.index = ModelIndex.of(self.model)
        dt = self.model.opt.timestep
        self.substeps = int(round(1.0 / (params.encoder_rate * dt)))
        if self.substeps < 1 or abs(self.substeps * dt * params.encoder_rate - 1) > 1e-6:
            raise ValueError("encoder_rate must divide the simulation rate")
        self.control_dt = self.substeps * dt
        self.n_ticks = int(round(params.total_duration / self.control_dt))
        self._renderer = None
        self._render = render
        self._key_diffuse = self.model.light_diffuse[self.index.key_light].copy()
        self._key_dir = self.model.light_dir[self.index.key_light].copy()
        self._tendon_k = self.model.tendon_stiffness[self.index.tendon_ids].copy()

    # -- the preprogrammed path -------------------------------------------------------
    def schedule(self, approach: dict) -> tuple[np.ndarray, np.ndarray]:
        """Control targets at every control tick: arm (x, y, z, yaw) and motor angle.

        Returns ``(t, targets)`` with ``targets`` of shape (ticks, 5).
        """
        p = self.params
        t = np.arange(self.n_ticks) * self.control_dt
        t1 = p.t_descend
        t2 = t1 + p.t_close
        t3 = t2 + p.t_lift
        t3 + p.t_present
        dx, dy = approach["dx"], approach["dy"]
        z_bottom = approach["palm_height"] + 0.006 - HAND_HOME[2]  # palm face 6 mm below wrist
        z_top = 0.02
        z_station = STATION_Z - HAND_HOME[2]
        down = min_jerk(t / t1)
        up = min_jerk((t - t2) / p.t_lift)
        over = min_jerk((t - t3) / p.t_present)
        x = dx + (STATION_X - dx) * over
        y = dy * (1 - over)
        z = z_bottom * down * (1 - up) + z_top * up
        z = z + (z_station - z_top) * over
        yaw = approach["yaw"] * (1 - over)  # presented at yaw 0, like the calibration image
        motor = p.close_angle * min_jerk((t - t1) / p.t_close)
        return t, np.stack([x, y, z, yaw, motor], axis=1)

    def phase_starts(self) -> list[tuple[float, Phase]]:
        p = self.params
        starts = np.cumsum([0.0, p.t_descend, p.t_close, p.t_lift, p.t_present, p.t_still])
        return [(float(s), ph) for s, ph in zip(starts, Phase, strict=True)]

    def draw_approach(self, rng: np.random.Generator) -> dict:
        """Draw the per-grasp variation: bin, symmetry, approach noise, lighting."""
        p = self.params
        return {
            "bin": int(rng.integers(len(self.bin_pool))),
            "symmetry": int(rng.integers(8)),
            "dx": float(rng.uniform(-p.approach_noise, p.approach_noise)),
            "dy": float(rng.uniform(-p.approach_noise, p.approach_noise)),
            "yaw": float(rng.uniform(0.0, np.pi / 2)),
            "palm_height": float(p.palm_depth + rng.uniform(-p.depth_noise, p.depth_noise)),
            "light_gain": float(1.0 + rng.uniform(-p.light_variation, p.light_variation)),
            "light_tilt": [float(v) for v in rng.uniform(-0.3, 0.3, 2)],
        }

    # -- running ----------------------------------------------------------------------
    def reset(self, approach: dict, keep_bin: bool = False) -> None:
        """Start from the drawn settled bin with the hand at home, fingers open.

        With ``keep_bin`` the markers stay where they are (at rest: velocities are zeroed)
        and only the hand goes home.  Where the scene version sleeps, the markers start
        asleep where they lie (MuJoCo's ``sleep="init"`` trees, reset at this pose).
        """
        m, d, ix = self.model, self.data, self.index
        if keep_bin:
            markers = d.qpos[ix.marker_qpos].copy()
        else:
            start = _symmetry(self.bin_pool[approach["bin"]], ix, approach["symmetry"])
            markers = start[ix.marker_qpos]
        if self.physics.sleep:  # asleep at the start pose: qpos0 is where a reset puts them
            m.qpos0[ix.marker_qpos] = markers
        mujoco.mj_resetData(m, d)
        if keep_bin:
            d.qpos[ix.marker_qpos] = markers
        else:
            d.qpos[:] = start
        arm_joints = m.actuator_trnid[ix.arm_act, 0]
        d.qpos[m.jnt_qposadr[arm_joints]] = [approach["dx"], approach["dy"], 0.0, approach["yaw"]]
        d.ctrl[ix.arm_act] = d.qpos[m.jnt_qposadr[arm_joints]]
        mujoco.mj_forward(m, d)

    @property
    def control_ids(self) -> np.ndarray:
        """The actuators that the targets of :meth:`schedule` drive, in their order."""
        return np.append(self.index.arm_act, self.index.motor_act)

    def start(
        self, grasp_id: int, keep_bin: bool = False
    ) -> tuple[np.random.Generator, dict, np.ndarray, np.ndarray]:
        """Reset for grasp ``grasp_id``: ``(rng, approach, t, targets)``.

        ``rng`` is the grasp's random stream after the approach was drawn from it,
        ``approach`` the drawn variation (:meth:`draw_approach`), ``t, targets`` its
        control schedule (:meth:`schedule`); ``keep_bin`` as in :meth:`reset`.
        """
        rng = grasp_rng(self.seed, grasp_id)
        approach = self.draw_approach(rng)
        self.reset(approach, keep_bin=keep_bin)
        t, targets = self.schedule(approach)
        return rng, approach, t, targets

    def run(
        self,
        grasp_id: int,
        decide=None,
        checkpoints: tuple[int, ...] = (),
        keep_bin: bool = False,
    ) -> GraspTrace:
        """Simulate grasp ``grasp_id`` and return what was observed.

        Parameters
        ----------
        grasp_id : which grasp of the session (its random stream).
        decide : live abort and retry: ``decide(i, prefix) -> (p_i, pi_i)`` is called at
            each abort point, after ``checkpoints[i]`` encoder samples, with the encoded
            signature so far ``prefix`` (1, L, C), exactly what the recorded file will
            hold.  When ``p_i < pi_i`` the grasp is aborted: the closed hand moves back
            over the bin and up (:data:`T_ABORT_BACK`), opens (:data:`T_ABORT_OPEN`), and
            the attempt ends there.  Without ``decide`` the grasp runs to the end.
        checkpoints : encoder samples at each abort point (increasing).
        keep_bin : start from the markers as they are (a bin that is not reset between
            attempts) instead of the drawn settled bin.
        """
        rng, approach, t, targets = self.start(grasp_id, keep_bin=keep_bin)
        m, d, ix = self.model, self.data, self.index
        n = self.n_ticks
        # The encoder noise of the whole grasp, drawn where the recorder always drew it
        # (no other draw happens during the motion), so a live attempt that is never
        # aborted is the plain recording of the same grasp, bit for bit.
        noise = rng.normal(0.0, self.params.encoder_noise, (n, 5))
        abort_ticks = int(round((T_ABORT_BACK + T_ABORT_OPEN) / self.control_dt))
        cap = n + abort_ticks
        pos = np.empty((cap, 5))
        vel = np.empty((cap, 5))
        eff = np.empty((cap, 5))
        hand = np.empty((cap, 7))
        snap_every = max(1, int(round(0.1 / self.control_dt)))
        marker_t, marker_poses = [], []
        ctrl_ids = self.control_ids
        xquat = d.xquat
        decisions: list[LiveDecision] = []
        checks = {int(L): i for i, L in enumerate(checkpoints)} if decide is not None else {}
        aborted_at = None
        end = n
        k = 0
        while k < end:
            d.ctrl[ctrl_ids] = targets[k]
            mujoco.mj_step(m, d, nstep=self.substeps)
            pos[k] = d.sensordata[ix.sensor_adr]
            vel[k] = d.qvel[ix.sig_qvel_adr]
            eff[k, 0] = d.actuator_force[ix.motor_act]
            eff[k, 1:] = self._tendon_k * (d.ten_length[ix.tendon_ids])
            hand[k, :3] = d.xpos[ix.hand_body]
            hand[k, 3:] = xquat[ix.hand_body]
            if k % snap_every == 0:
                marker_t.append((k + 1) * self.control_dt)
                marker_poses.append(self.marker_world_poses())
            k += 1
            i = checks.get(k)
            if i is not None and aborted_at is None:
                prefix = self._encode(pos[:k], noise[:k])[None]
                p_i, pi_i = decide(i, prefix)
                abort = bool(p_i < pi_i)
                decisions.append(
                    LiveDecision(k * self.control_dt, i + 1, len(checkpoints), p_i, pi_i, abort)
                )
                if abort and k < n:  # at t_n = T the grasp is over: rejected, not aborted
                    aborted_at = k * self.control_dt
                    targets = np.concatenate(
                        [targets[:k], self._abort_targets(targets[k - 1], approach, abort_ticks)]
                    )
                    extra = rng.normal(0.0, self.params.encoder_noise, (abort_ticks, 5))
                    noise = np.concatenate([noise, extra])
                    end = k + abort_ticks
        t = (np.arange(end) + 1) * self.control_dt
        pos, vel, eff, hand = pos[:end], vel[:end], eff[:end], hand[:end]
        if marker_t[-1] < t[-1]:  # a last snapshot at the imaging time
            marker_t.append(float(t[-1]))
            marker_poses.append(self.marker_world_poses())
        pos = self._encode(pos, noise[:end])
        held = self.held_markers()
        palm_pose = self._site_pose(ix.palm_site)
        image = None  # an aborted attempt never reaches the camera
        if aborted_at is None:
            image = (
                self.render_frame(approach, rng) if self._render else np.zeros((1, 1, 3), np.uint8)
            )
        phases = self.phase_starts()
        if aborted_at is not None:
            phases = [(s, ph) for s, ph in phases if s < aborted_at]
        return GraspTrace(
            grasp_id=grasp_id,
            t=t,
            position=pos,
            velocity=vel,
            effort=eff,
            hand_pose=hand,
            palm_pose=palm_pose,
            palm_in_wrist=np.concatenate([m.site_pos[ix.palm_site], m.site_quat[ix.palm_site]]),
            phases=phases,
            marker_t=np.asarray(marker_t),
            marker_poses=np.asarray(marker_poses),
            held=held,
            image=image,
            image_time=float(t[-1]),
            camera_pose=self.camera_pose(),
            approach=approach,
            decisions=decisions,
            aborted_at=aborted_at,
        )

    def _abort_targets(self, last: np.ndarray, approach: dict, ticks: int) -> np.ndarray:
        """Control targets of the abort motion from the last target ``last`` (x, y, z, yaw,
        motor): back over the approach point and up to the lift height with the hand still
        closed, then open the hand (markers fall back into the bin)."""
        back = int(round(T_ABORT_BACK / self.control_dt))
        s = (np.arange(ticks) + 1) / max(back, 1)
        move = min_jerk(s)[:, None]
        goal = np.array([approach["dx"], approach["dy"], 0.02, approach["yaw"]])
        arm = last[:4] + (goal - last[:4]) * move
        opening = min_jerk((np.arange(ticks) + 1 - back) / max(ticks - back, 1))
        motor = last[4] * (1.0 - opening)
        return np.column_stack([arm, motor])

    def _encode(self, q: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """Absolute encoders: additive noise, then quantisation to the encoder resolution."""
        res = 2 * np.pi / 2**self.params.encoder_resolution_bits
        return np.round((q + noise) / res) * res

    # -- a bin that is not reset between attempts ---------------------------------------
    def fill_bin(self, pool_index: int, symmetry: int) -> None:
        """Put settled bin ``pool_index`` (under ``symmetry``) into the scene."""
        qpos = _symmetry(self.bin_pool[pool_index], self.index, symmetry)
        self.set_markers(qpos[self.index.marker_qpos])

    def settle_bin(self) -> bool:
        """Let the markers come to rest with the hand parked above the bin, as between two
        grasps of a bin that is not reset (scene versions with a rest criterion; the
        others keep the markers where the grasp left them).  Returns whether they did."""
        if not self.physics.rests:
            return True
        m, d, ix = self.model, self.data, self.index
        markers = d.qpos[ix.marker_qpos].copy()
        mujoco.mj_resetData(m, d)  # the hand home and open, nothing moving, no warm start:
        d.qpos[ix.marker_qpos] = markers  # what follows depends on the markers alone
        park_hand(m, d, ix)
        mujoco.mj_forward(m, d)
        rested = settle_to_rest(m, d, marker_centres(ix), self.physics, 0.0)
        self.set_markers(d.qpos[ix.marker_qpos].copy())
        return rested

    def set_markers(self, marker_qpos: np.ndarray) -> None:
        """Place every marker: (n_markers, 7) positions and quaternions (w x y z), at rest."""
        self.data.qpos[self.index.marker_qpos] = marker_qpos
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def marker_world_poses(self) -> np.ndarray:
        """(n_markers, 7) world poses as ``/bin/markers`` records them (x y z qw qx qy qz)."""
        ix = self.index
        return np.concatenate([self.data.xpos[ix.marker_body], self.data.xquat[ix.marker_body]], 1)

    def markers_in_bin(self) -> np.ndarray:
        """Bool per marker: inside the bin's walls, below their top."""
        p = self.data.xpos[self.index.marker_body]
        return (
            (np.abs(p[:, 0]) < BIN_HALF_INNER)
            & (np.abs(p[:, 1]) < BIN_HALF_INNER)
            & (p[:, 2] < BIN_WALL_TOP)
        )

    def set_aside(self, markers: np.ndarray) -> None:
        """Move the given markers out of the world's way (a row on the floor beyond the bin)."""
        q = self.data.qpos[self.index.marker_qpos].copy()
        for i in np.flatnonzero(markers):
            q[i] = [0.6 + 0.03 * (i % 10), -0.5 + 0.12 * (i // 10), 0.01, 0.7071, 0.7071, 0, 0]
        self.set_markers(q)

    # -- ground truth -------------------------------------------------------------------
    def _site_pose(self, site: int) -> np.ndarray:
        d = self.data
        return np.concatenate([d.site_xpos[site], _mat_to_quat(d.site_xmat[site])])

    def held_markers(self) -> list[HeldMarker]:
        """Markers lifted out of the bin and still by the palm, posed in the palm frame."""
        d, ix = self.data, self.index
        origin = d.site_xpos[ix.palm_site]
        rot = d.site_xmat[ix.palm_site].reshape(3, 3)  # columns: palm axes in world
        held = []
        for i, body in enumerate(ix.marker_body):
            p_world = d.xpos[body]
            if p_world[2] < BIN_WALL_TOP:
                continue
            p = in_frame(rot, origin, p_world)
            if not in_hold(p):
                continue
            r = math.hypot(p[0], p[1])
            r_palm = rot_in_frame(rot, d.xmat[body].reshape(3, 3))
            axis = r_palm[:, 2]  # capsule axis in the palm frame
            axis_angle = math.atan2(axis[1], axis[0]) % math.pi
            held.append(
                HeldMarker(
                    marker=i,
                    position=p.copy(),
                    quaternion=_mat_to_quat(r_palm),
                    r=r,
                    theta=math.atan2(p[1], p[0]),
                    axis_angle=axis_angle,
                    tilt=math.asin(min(abs(float(axis[2])), 1.0)),
                )
            )
        return held

    # -- palm camera ----------------------------------------------------------------------
    def camera_pose(self) -> np.ndarray:
        """Camera pose in world in the optical convention (+z forward, +x right, +y down)."""
        d, cam = self.data, self.index.camera
        mat = d.cam_xmat[cam].reshape(3, 3)
        optical = mat @ np.diag([1.0, -1.0, -1.0])  # MuJoCo cameras look along -z, +y up
        return np.concatenate([d.cam_xpos[cam], _mat_to_quat(optical)])

    def intrinsics(self) -> np.ndarray:
        """Pinhole matrix K (3x3) of the palm camera for the configured image size."""
        p = self.params
        fovy = np.deg2rad(self.model.cam_fovy[self.index.camera])
        f = 0.5 * p.image_height / np.tan(fovy / 2)
        return np.array([[f, 0, p.image_width / 2], [0, f, p.image_height / 2], [0, 0, 1.0]])

    def _renderer_for(self):
        if self._renderer is None:
            p = self.params
            self._renderer = mujoco.Renderer(self.model, p.image_height, p.image_width)
        return self._renderer

    def render_frame(self, approach: dict, rng: np.random.Generator) -> np.ndarray:
        """Render the palm camera with this grasp's lighting and add sensor noise."""
        m, ix = self.model, self.index
        m.light_diffuse[ix.key_light] = np.clip(self._key_diffuse * approach["light_gain"], 0, 1)
        tilt = approach["light_tilt"]
        direction = self._key_dir + np.array([tilt[0], tilt[1], 0.0])
        m.light_dir[ix.key_light] = direction / np.linalg.norm(direction)
        renderer = self._renderer_for()
        renderer.update_scene(self.data, camera=ix.camera)
        img = renderer.render().astype(np.float32)
        m.light_diffuse[ix.key_light] = self._key_diffuse
        m.light_dir[ix.key_light] = self._key_dir
        img += rng.normal(0.0, self.params.image_noise, img.shape).astype(np.float32)
        return np.clip(img, 0, 255).astype(np.uint8)

    def render_calibration(self) -> np.ndarray:
        """The empty-hand calibration image (Sec. VI-B): hand closed at the station, no markers."""
        m, d, ix = self.model, self.data, self.index
        mujoco.mj_resetData(m, d)
        d.qpos[ix.marker_qpos[:, 2]] = -1.0  # markers out of sight, below the floor
        d.qpos[ix.marker_qpos[:, 3]] = 1.0
        arm_joints = m.actuator_trnid[ix.arm_act, 0]
        d.qpos[m.jnt_qposadr[arm_joints]] = [STATION_X, 0.0, STATION_Z - HAND_HOME[2], 0.0]
        hand_joints = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
            for n in ("motor", "finger_0", "finger_1", "finger_2", "finger_3")
        ]
        for j in hand_joints:
            d.qpos[m.jnt_qposadr[j]] = min(self.params.close_angle, m.jnt_range[j, 1])
        mujoco.mj_forward(m, d)
        renderer = self._renderer_for()
        renderer.update_scene(d, camera=ix.camera)
        img = renderer.render().astype(np.float32)
        rng = np.random.default_rng([self.seed, 0xCA])
        img += rng.normal(0.0, self.params.image_noise, img.shape).astype(np.float32)
        return np.clip(img, 0, 255).astype(np.uint8)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
