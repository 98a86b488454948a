"""The bin-state prediction of a live run from a replay of a sequential session.

Reads the held-out grasps of a replay run on a sequential-bin session (their p_i, and from
their files the bin state each started in and what it left) and hands them to
:mod:`grasplog.replay.dependent`: the renewal over bin states, and Prop. 1 of the same
grasps as if independent, each with a CI from resampling whole refill cycles.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from grasplog.recorder.bin import RefillRule
from grasplog.replay.chain import abort_indices
from grasplog.replay.dependent import BinGrasps, DependentEstimate, dependent_estimate, grasp_ends
from grasplog.schemas.ground.geometry import bin_geometry
from grasplog.schemas.recording.layout import SESSION_FILE, grasp_path, load_session


def policy_session(policy) -> Path | None:
    """The session a replay run in its default place (``SESSION/derived/replay``) was run
    on, if that session is a sequential one; else None."""
    here = Path(policy.path).resolve().parent
    session = here.parent.parent
    if here.name != "replay" or not (session / SESSION_FILE).is_file():
        return None
    return session if load_session(session).get("bin") else None


def markers_inside(poses: np.ndarray) -> int:
    """Markers inside the bin (within its walls, below their top) in world poses (K, 7)."""
    g = bin_geometry()
    inside = (np.abs(poses[:, :2]).max(axis=1) < g.half_inner) & (poses[:, 2] < g.wall_top)
    return int(inside.sum())


def held_out_bin_grasps(
    session_dir: Path, p: np.ndarray, success: np.ndarray, grasp_ids, cutoffs: np.ndarray
) -> BinGrasps:
    """The held-out grasps (``p`` (K, n), ``success``, ``grasp_ids``) of a sequential
    session as :class:`BinGrasps` under ``cutoffs``."""
    from grasplog.schemas.recording.reader import read_grasp

    n = p.shape[1]
    left, after, cycle = [], [], []
    for g in grasp_ids:
        rec = read_grasp(grasp_path(session_dir, int(g)), images=False)
        state = json.loads(rec.metadata["bin"])
        left.append(state["markers_left"])
        after.append(markers_inside(rec.final_marker_poses))
        cycle.append(state["chain"] * 1_000_000 + state["refills"])
    end = grasp_ends(abort_indices(p, cutoffs), success, n)
    return BinGrasps(end, np.array(left), np.array(after), np.array(cycle))


def sequential_prediction(
    policy, n: int, R: float, rule: RefillRule, bootstrap: int, seed: int = 0
) -> tuple[DependentEstimate | None, str]:
    """``(estimate, why not)`` of a live sequential run under ``rule`` with ``policy``'s
    ``n`` cut-offs (``R`` in units of T): None with the reason when it cannot be made."""
    from grasplog.replay.artifacts import read_probabilities
    from grasplog.replay.live import holdout_probabilities

    session = policy_session(policy)
    if session is None:
        return None, "the policy's replay is not in a sequential session's derived/replay"
    if rule.kind != "below":
        return None, f"the refill rule {rule} needs the grasps since a refill as a state"
    got = holdout_probabilities(policy, n)
    if got is None:
        return None, "the replay has no held-out grasps"
    frame = read_probabilities(policy.path.parent, n=n, split="holdout")
    frame = frame.sort("session_id", "grasp_id", "abort_point")
    ids = frame["grasp_id"].to_numpy().reshape(-1, n)[:, 0]
    g = held_out_bin_grasps(session, *got, ids, policy.cutoffs[n])
    N = int(load_session(session)["scene"]["n_markers"])

    def due(m: int) -> bool:
        return rule.due(m, 0, N)

    return dependent_estimate(g, n, 1.0 / n, R, N, due, bootstrap, seed), ""
