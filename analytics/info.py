"""``grasplog info``: what a session holds, and which of its files are damaged."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from grasplog.analytics.stats import wilson_interval
from grasplog.recorder.config import SceneParams, session_scene_version
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.provenance import engine
from grasplog.schemas.recording.layout import (
    GRASP_DIR,
    PARTIAL_DIR,
    grasp_files,
    is_imported,
    load_session,
    pending_grasps,
)
from grasplog.schemas.recording.reader import read_usable
from grasplog.schemas.recording.summary import Glance, glance, summary_intact


@dataclass
class SessionInfo:
    path: Path
    session: dict
    planned: int
    complete: int
    histogram: dict[str, int]  # "0", "1", "2", "3+"
    success_rate: float
    success_ci: tuple[float, float]
    grasp_duration: float  # T, seconds of signature
    sim_seconds: float  # simulated seconds per grasp
    topics: list[tuple[str, str, int]] = field(default_factory=list)  # name, schema, count
    damaged: list[tuple[str, str]] = field(default_factory=list)
    #: complete files whose MCAP summary is gone (the data intact): counted, but other MCAP
    #: tools cannot open them
    unindexed: list[str] = field(default_factory=list)
    missing: list[int] = field(default_factory=list)
    partials: int = 0
    aborted: int = 0  # live runs: attempts aborted before T (not counted as grasps above)
    run_seconds: float = 0.0  # live runs: simulated seconds of all attempts
    size_bytes: int = 0  # grasp files on disk
    derived_bytes: int = 0  # derived/ results on disk
    bin_states: list[dict] = field(default_factory=list)  # sequential bins: each file's state


def session_info(session_dir: Path, progress: Progress | None = None) -> SessionInfo:
    """Scan a session directory: every grasp file is opened and checked.

    An intact file is counted through its MCAP summary
    (:func:`grasplog.schemas.recording.summary.glance`: every chunk decompressed and CRC-checked,
    the messages found by the index); any other is read whole, which says what is wrong.
    ``progress(done, total)`` is called before each grasp file is read."""
    session_dir = Path(session_dir)
    session = load_session(session_dir)
    counts = []
    damaged = []
    unindexed: list[str] = []
    durations = []
    first_ok = None
    aborted = 0
    run_seconds = 0.0
    files = grasp_files(session_dir)
    size = 0
    bin_states = []
    for done, path in enumerate(files, start=1):
        report(progress, done, len(files))
        size += path.stat().st_size
        seen = glance(path, session.get("session_id"))
        if seen is None:  # not provably intact through the summary: read it whole
            rec, problem = read_usable(path, images=False, session_id=session.get("session_id"))
            if rec is None:
                damaged.append((path.name, problem))
                continue
            if not summary_intact(path):
                unindexed.append(path.name)
            seen = Glance.of_record(rec)
        run_seconds += seen.duration
        if "bin" in seen.metadata:
            bin_states.append(json.loads(seen.metadata["bin"]))
        if seen.aborted:
            aborted += 1
            continue
        counts.append(seen.n_markers)
        durations.append(seen.duration)
        first_ok = first_ok or seen
    counts = np.asarray(counts, dtype=int)
    k = len(counts)
    hist = {
        "0": int((counts == 0).sum()),
        "1": int((counts == 1).sum()),
        "2": int((counts == 2).sum()),
        "3+": int((counts >= 3).sum()),
    }
    successes = hist["1"]
    partial_dir = session_dir / GRASP_DIR / PARTIAL_DIR
    return SessionInfo(
        path=session_dir,
        session=session,
        planned=session["grasps"],
        complete=k,
        histogram=hist,
        success_rate=successes / k if k else float("nan"),
        success_ci=wilson_interval(successes, k),
        grasp_duration=signature_duration(session),
        sim_seconds=float(np.mean(durations)) if durations else float("nan"),
        topics=first_ok.topic_counts if first_ok else [],
        damaged=damaged,
        unindexed=unindexed,
        missing=pending_grasps(session_dir, session["grasps"]),
        partials=len(list(partial_dir.iterdir())) if partial_dir.is_dir() else 0,
        aborted=aborted,
        run_seconds=run_seconds,
        size_bytes=size,
        derived_bytes=sum(
            f.stat().st_size for f in (session_dir / "derived").rglob("*") if f.is_file()
        ),
        bin_states=bin_states,
    )


def bin_line(info: SessionInfo) -> str | None:
    """``grasplog info``'s line on a sequential bin (None for fresh bins)."""
    states = info.bin_states
    if not states:
        return None
    left = np.array([s["markers_left"] for s in states])
    cycles = {(s["chain"], s["refills"]) for s in states}
    rule = states[0]["refill"]
    return (
        f"bin       sequential, refill {rule['kind']}:{rule['value']:g}, "
        f"{len({s['chain'] for s in states})} chain(s), {len(cycles)} refill cycles; markers "
        f"left at the start: mean {left.mean():.1f} (min {left.min()}, max {left.max()})"
    )


def signature_duration(session: dict) -> float:
    """T of a session: its scene's, or an imported session's (``signature.grasp_duration``)."""
    if is_imported(session):
        return float(session["signature"]["grasp_duration"])
    return SceneParams.from_dict(session["scene"]).signature_duration(
        session_scene_version(session)
    )


def _source_lines(s: dict, info: SessionInfo) -> list[str]:
    """The lines of an imported session in place of the scene and engine lines."""
    src, sig = s.get("source", {}), s.get("signature", {})
    return [
        f"source    ROS 2 bag {src.get('path')} ({src.get('storage')} storage, sha256 "
        f"{str(src.get('sha256'))[:12]}): joints {', '.join(src.get('joints', []))} at "
        f"{float(src.get('source_rate', float('nan'))):.1f} Hz",
        f"imported  T = {info.grasp_duration:.2f} s signature on a "
        f"{float(sig.get('encoder_rate', float('nan'))):g} Hz grid (linear interpolation); "
        "no scene, no simulator",
    ]


def _ranges(ids: list[int]) -> str:
    out, start, prev = [], None, None
    for i in ids:
        if start is None:
            start = prev = i
        elif i == prev + 1:
            prev = i
        else:
            out.append(f"{start}" if start == prev else f"{start}-{prev}")
            start = prev = i
    if start is not None:
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
    return ", ".join(out)


def render_info(info: SessionInfo) -> str:
    """Human-readable report of :func:`session_info`."""
    s = info.session
    # an imported session has no simulation seed (session.json holds a placeholder 0)
    origin = "imported" if is_imported(s) else f"seed {s['seed']}"
    lines = [
        f"session   {info.path}  (id {s['session_id']}, {origin}, "
        f"schema v{s['schema_version']}, created {s.get('created', '?')})",
        (
            f"attempts  {info.complete + info.aborted}: {info.complete} ran to the end, "
            f"{info.aborted} aborted"
            if s.get("live")
            else f"grasps    {info.complete} complete of {info.planned} planned"
        )
        + (f", {len(info.damaged)} damaged" if info.damaged else ""),
        f"scene     v{session_scene_version(s)}, {s.get('scene', {}).get('n_markers')} markers, "
        f"T = {info.grasp_duration:.2f} s signature, "
        f"{info.sim_seconds:.2f} s simulated per grasp, "
        f"{info.complete * info.sim_seconds / 60:.1f} min in total",
    ]
    if is_imported(s):
        lines[2:] = _source_lines(s, info)
    else:
        lines.append(f"engine    {engine_line(s)}")
    if (line := bin_line(info)) is not None:
        lines.append(line)
    live = s.get("live")
    if live:
        pol = live.get("policy", {})
        what = (
            "never abort"
            if pol.get("kind") == "never"
            else f"n = {pol.get('n')} {pol.get('name', '')} from {pol.get('path')}"
        )
        lines.append(
            f"live run  policy: {what}; bin: {live.get('bin')}; {info.aborted} attempts aborted "
            f"before T (not in the outcomes below); {info.run_seconds / 60:.1f} min simulated"
        )
    if info.complete:
        lo, hi = info.success_ci
        h = info.histogram
        lines += [
            "outcomes  markers held:  0: {}  1: {}  2: {}  3+: {}".format(
                h["0"], h["1"], h["2"], h["3+"]
            ),
            f"success   f = {info.success_rate:.3f}  (95% CI {lo:.3f}-{hi:.3f}, exactly one marker)"
            f"; baseline tau/T = 1/f = {1 / info.success_rate:.2f}"
            if info.success_rate > 0
            else "success   f = 0 (no grasp singulated a marker)",
        ]
    lines.append(
        f"on disk   {info.size_bytes / 1e6:.1f} MB of grasp files"
        + (f" ({info.size_bytes / 1e3 / files_of(info):.0f} kB each)" if files_of(info) else "")
        + f", {info.derived_bytes / 1e6:.1f} MB derived"
    )
    if info.topics:
        lines.append("topics")
        width = max(len(t[0]) for t in info.topics)
        for name, schema, n in info.topics:
            lines.append(f"  {name:<{width}}  {schema:<28} {n:>5} msgs/grasp")
    if info.missing:
        lines.append(
            f"missing   {len(info.missing)} grasp(s) not recorded yet: {_ranges(info.missing)}"
            f"  -> 'grasplog record --out {info.path} --resume'"
        )
    if info.partials:
        lines.append(
            f"partial   {info.partials} interrupted write(s) in {GRASP_DIR}/{PARTIAL_DIR} "
            "(never counted; resuming discards and redoes them)"
        )
    if info.unindexed:
        lines.append(
            f"no summary {len(info.unindexed)} file(s) end without their MCAP summary (the data "
            f"is intact, so they are counted): other MCAP tools cannot open them; "
            f"'grasplog recover {info.path} --in-place' rewrites them: " + ", ".join(info.unindexed)
        )
    for name, why in info.damaged:
        lines.append(f"DAMAGED   {name}: {why}")
    return "\n".join(lines)


def engine_line(session: dict) -> str:
    """The engine and machine a session was simulated with, for ``grasplog info``."""
    v = session.get("versions", {})
    m = session.get("machine")
    where = f"on {m['cpu']} (CPU class {m['cpu_class']})" if m else "on a CPU not recorded"
    return (
        f"{engine(v)}, numpy {v.get('numpy', '?')}, Python {v.get('python', '?')}, "
        f"MJCF assets {v.get('mjcf_assets_sha256', '?')} {where}"
    )


def files_of(info: SessionInfo) -> int:
    """Grasp files counted in ``info`` (complete, aborted and damaged)."""
    return info.complete + info.aborted + len(info.damaged)


def info_dict(info: SessionInfo) -> dict:
    """:func:`session_info` as plain JSON-ready values (``grasplog info --json``)."""
    s = info.session
    return {
        "path": str(info.path),
        "session_id": s.get("session_id"),
        "seed": None if is_imported(s) else s.get("seed"),
        "created": s.get("created"),
        "scene_version": session_scene_version(s),
        **({"kind": s["kind"], "source": s.get("source")} if "kind" in s else {}),
        "versions": s.get("versions", {}),
        "machine": s.get("machine"),
        "planned": info.planned,
        "complete": info.complete,
        "aborted": info.aborted,
        "histogram": info.histogram,
        "success_rate": info.success_rate if info.complete else None,
        "success_ci": list(info.success_ci) if info.complete else None,
        "grasp_duration": info.grasp_duration,
        "sim_seconds": info.sim_seconds if info.complete else None,
        "size_bytes": info.size_bytes,
        "derived_bytes": info.derived_bytes,
        "topics": [{"topic": t, "schema": sc, "messages": n} for t, sc, n in info.topics],
        "missing": info.missing,
        "partials": info.partials,
        "damaged": [{"file": f, "why": why} for f, why in info.damaged],
        "unindexed": info.unindexed,
        **({"bin": s["bin"]} if "bin" in s else {}),
    }


#: the feature sets of :func:`signature_auc`, and how ``grasplog info --auc`` names them
AUC_FEATURES = {"angles": "encoder angles", "angles_and_squares": "angles and squared angles"}


def signature_auc(data) -> dict[str, dict[str, float]]:
    """Held-out AUC of logistic regression on signature prefixes (``info --auc``):
    ``{features: {fraction of T: AUC}}`` for the keys of :data:`AUC_FEATURES`.

    ``data`` is a :class:`~grasplog.schemas.recording.reader.SessionData`; see
    :func:`grasplog.analytics.realism.auc_over_time` (it needs 5 successes and 5 failures)."""
    from grasplog.analytics.realism import auc_over_time

    return {
        name: {
            str(f): a
            for f, a in auc_over_time(data.signature, data.success, quadratic=quadratic).items()
        }
        for name, quadratic in (("angles", False), ("angles_and_squares", True))
    }


def info_json(doc: dict) -> str:
    """A summary dict (:func:`info_dict`, perhaps with more keys) as JSON text (NaN and
    infinities as null)."""
    import json

    from grasplog.replay.artifacts import json_safe

    return json.dumps(json_safe(doc), indent=2)
