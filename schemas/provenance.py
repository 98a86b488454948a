"""What made a recording: the package versions, the MJCF assets and the machine.

A grasp depends on its seed, its id and the scene -- and on the physics engine that
simulates it and, in the last bits, on the CPU (see ``recorder/exact.py``). So
``session.json`` and every grasp file carry :func:`package_versions` and
:func:`machine`, and a session is only ever continued under the engine it was recorded
with (:func:`check_resume`): bit for bit on the same engine and CPU class, the same
outcome distribution elsewhere (docs/recording.md, "What is reproduced where").
"""

from __future__ import annotations

import functools
import hashlib
import platform
from collections.abc import Mapping

from grasplog.schemas.ground.errors import SessionError
from grasplog.schemas.ground.geometry import HAND_XML, SCENE_XML

#: the packages whose versions every session and grasp file records
RECORDED_PACKAGES = ("grasplog", "mujoco", "numpy", "mcap", "protobuf", "opencv-python-headless")

#: what a session's grasps are simulated by: a resume under another value is refused
ENGINE_KEYS = ("mujoco", "mjcf_assets_sha256")


def package_versions() -> dict[str, str]:
    """Versions that determine the outcomes (packages and the MJCF assets), in every file."""
    from importlib.metadata import PackageNotFoundError, version

    digest = hashlib.sha256(HAND_XML.read_bytes() + SCENE_XML.read_bytes()).hexdigest()
    out = {"python": platform.python_version(), "mjcf_assets_sha256": digest[:16]}
    for name in RECORDED_PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "unknown"
    return out


@functools.cache
def machine() -> dict:
    """The machine the simulation runs on, as far as it can change the bits.

    ``cpu`` is the processor's model name, ``arch`` the instruction set, ``simd`` the
    kernels numpy dispatches to on it (of those it was built with: ``X86_V3`` is AVX2 and
    FMA, ``X86_V4`` AVX-512), ``blas`` the OpenBLAS kernel. ``cpu_class`` joins ``arch``
    and ``simd``: two machines of one class compute the same bits.
    """
    arch = platform.machine() or "unknown"
    simd: list[str] = []
    try:  # numpy's own record of what it dispatches to here
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

        simd = [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]
    except ImportError:  # pragma: no cover - another numpy layout
        pass
    return {
        "cpu": _cpu_model(),
        "arch": arch,
        "simd": simd,
        "blas": _blas_kernel(),
        "cpu_class": " ".join([arch, *simd]),
    }


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(("model name", "Model Name", "Hardware")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _blas_kernel() -> str:
    try:
        from threadpoolctl import threadpool_info

        for info in threadpool_info():
            if info.get("user_api") == "blas":
                return str(info.get("architecture") or info.get("internal_api") or "unknown")
    except Exception:  # noqa: BLE001 - an optional, best-effort detail
        pass
    return "unknown"


def engine(versions: Mapping) -> str:
    """``"MuJoCo 4.0.1"``: the engine of a ``versions`` record (``"MuJoCo unknown"``)."""
    return f"MuJoCo {versions.get('mujoco', 'unknown')}"


def check_resume(where, session: Mapping) -> list[str]:
    """Refuse to continue ``session`` under another engine; notes for lesser differences.

    Raises :class:`SessionError` when the engine (the MuJoCo version or the MJCF assets)
    differs from this environment's; returns one-line notes when the CPU class or another
    recorded package differs (the new grasps are then of the same distribution, not bit
    for bit what the recording machine would have simulated).
    """
    was = session.get("versions", {})
    now = package_versions()
    for key in ENGINE_KEYS:
        if key in was and was[key] != now[key]:
            what = engine(was) + f" and this environment has {engine(now)}"
            if key != "mujoco":
                what = f"MJCF assets {was[key]} and these are {now[key]}"
            raise SessionError(
                f"{where} was recorded with {what}; continuing it would mix grasps of two "
                "simulations: install the session's engine (the lock it was recorded "
                "with) or record a new session"
            )
    notes = []
    recorded = session.get("machine", {}).get("cpu_class")
    here = machine()["cpu_class"]
    if recorded and recorded != here:
        notes.append(
            f"{where} was recorded on a CPU of class '{recorded}', this one is '{here}': "
            "the grasps recorded now follow the same distribution but are not bit for bit "
            "what the first machine would have simulated"
        )
    others = [
        f"{k} {was[k]} -> {now[k]}"
        for k in sorted(was)
        if k not in ENGINE_KEYS and k in now and was[k] != now[k]
    ]
    if others:
        notes.append(f"{where} was recorded with other package versions ({', '.join(others)})")
    return notes


def mixed_engines(sessions: Mapping[str, Mapping]) -> str | None:
    """One line when ``sessions`` (name -> ``session.json``) were simulated by different
    engines, else None: their grasps are then not one experiment."""
    by_engine: dict[str, list[str]] = {}
    for name, session in sessions.items():
        by_engine.setdefault(engine(session.get("versions", {})), []).append(str(name))
    if len(by_engine) < 2:
        return None
    parts = "; ".join(f"{e}: {', '.join(names)}" for e, names in sorted(by_engine.items()))
    return f"these sessions were simulated by different engines ({parts}); their grasps differ by more than chance"


def engine_notes(sessions: Mapping[str, Mapping], simulating: bool = False) -> list[str]:
    """One-line notes for work over ``sessions`` (name -> ``session.json``): when they were
    simulated by different engines, and (``simulating``: the work simulates more, e.g.
    post-grasp trials) when this environment's engine is not theirs."""
    notes = [n for n in [mixed_engines(sessions)] if n]
    if simulating:
        here = engine(package_versions())
        other = sorted({engine(s.get("versions", {})) for s in sessions.values()} - {here})
        if other:
            notes.append(
                f"the sessions were recorded under {', '.join(other)} and what is simulated "
                f"now runs under {here}"
            )
    return notes
