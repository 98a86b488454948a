"""Where things live in a session directory, and reading its ``session.json``.

A session directory holds::

    session.json        what was asked for: seed, grasp count, scene, versions, session id
    bin_pool.npz        the settled bins every grasp starts from (derived from the seed)
    grasps/             one complete MCAP file per grasp, grasp_000000.mcap ...
    grasps/.partial/    files being written; moved into grasps/ only when complete
    derived/            what the analysis commands computed from the grasps
"""

from __future__ import annotations

import json
from pathlib import Path

from grasplog.schemas import check_version
from grasplog.schemas.ground.errors import SessionError

DERIVED = "derived"

SESSION_FILE = "session.json"
BIN_POOL_FILE = "bin_pool.npz"
GRASP_DIR = "grasps"
GRASP_GLOB = "grasp_*.mcap"

#: ``kind`` of a session imported from a real robot's recording (``grasplog import``):
#: no scene, no seed that means anything, no simulator to continue it; a simulated
#: session has no ``kind``
IMPORTED_KIND = "imported"
#: the scene version in an imported session's grasp files: there is no scene
IMPORTED_SCENE_VERSION = 0


def is_imported(session: dict) -> bool:
    """Whether a ``session.json`` is of an imported session (a real robot's grasps)."""
    return session.get("kind") == IMPORTED_KIND


def grasp_path(session_dir: Path, grasp_id: int) -> Path:
    return Path(session_dir) / GRASP_DIR / f"grasp_{grasp_id:06d}.mcap"


def grasp_id_of(path: Path) -> int | None:
    """The grasp id encoded in a grasp file name, or None if the name is not ours."""
    stem = Path(path).name.removesuffix(".mcap")
    if not stem.startswith("grasp_"):
        return None
    digits = stem[len("grasp_") :]
    return int(digits) if digits.isdigit() else None


def check_directory(path: Path) -> Path:
    """``path`` if it is a directory; else the one-line error a command gives (cheap: what
    a command checks before it loads its libraries)."""
    path = Path(path)
    if not path.exists():
        raise SessionError(f"{path}: no such directory")
    if not path.is_dir():
        raise SessionError(f"{path}: not a directory")
    return path


def load_session(session_dir: Path) -> dict:
    """Read ``session.json``; a clear error if the directory is not a session."""
    session_dir = check_directory(session_dir)
    path = session_dir / SESSION_FILE
    if not path.exists():
        raise SessionError(
            f"{session_dir}: not a grasplog session (no {SESSION_FILE}); "
            "record one with 'grasplog record --out DIR'"
        )
    try:
        session = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SessionError(f"{path}: damaged session file ({e})") from e
    if not isinstance(session, dict):
        raise SessionError(f"{path}: damaged session file (not a JSON object)")
    check_version(path, session.get("schema_version", 1))
    check_session_fields(path, session)
    return session


#: the keys of ``session.json`` every reader relies on, with the JSON type each must have
#: (``scene`` is not required of an imported session, which has no simulated scene)
SESSION_FIELDS: dict[str, tuple[type, str]] = {
    "session_id": (str, "a string"),
    "grasps": (int, "a whole number >= 0"),
    "seed": (int, "a whole number"),
    "scene": (dict, "an object"),
}
#: optional keys, checked where present
OPTIONAL_FIELDS: dict[str, tuple[type, str]] = {
    "scene_version": (int, "a whole number >= 1"),
    "created": (str, "a string"),
    "kind": (str, "a string"),
    "versions": (dict, "an object"),
    "machine": (dict, "an object"),
    "live": (dict, "an object"),
}


def check_session_fields(path: Path, session: dict) -> None:
    """The one check of ``session.json``'s values: each key readers use is there and of its
    type, so no reader meets a ``null`` or a list where it expects a number.

    Raises
    ------
    SessionError
        Naming the first key that is missing or of the wrong type.
    """
    required = dict(SESSION_FIELDS)
    if session.get("kind") == "imported":
        required.pop("scene")
    for key, (kind, what) in [*required.items(), *OPTIONAL_FIELDS.items()]:
        if key not in session:
            if key in required:
                raise SessionError(f"{path}: damaged session file ({key!r} is missing)")
            continue
        value = session[key]
        if value is None and key == "machine":  # a CPU that could not be named
            continue
        ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
        if ok and key == "grasps":
            ok = value >= 0
        if ok and key == "scene_version":  # 0: an imported session, of no simulated scene
            ok = value >= (0 if session.get("kind") == "imported" else 1)
        if not ok:
            raise SessionError(
                f"{path}: damaged session file ({key!r} must be {what}, "
                f"not {json.dumps(value)[:40]})"
            )


def create_session_dir(out: Path) -> None:
    """Make ``out/grasps``: refused if ``out`` already holds a session or is a file."""
    out = Path(out)
    if (out / SESSION_FILE).exists():
        raise SessionError(
            f"{out} already holds a session: continue it, or choose another directory",
            use={"resume": True},
        )
    if out.exists() and not out.is_dir():
        raise SessionError(f"{out} exists and is not a directory")
    try:
        (out / GRASP_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SessionError(f"cannot create {out}: {e.strerror}") from e


def pending_grasps(session_dir: Path, n_grasps: int) -> list[int]:
    """Grasp ids in ``range(n_grasps)`` with no complete file yet."""
    done = {grasp_id_of(p) for p in (Path(session_dir) / GRASP_DIR).glob(GRASP_GLOB)}
    return [i for i in range(n_grasps) if i not in done]


def clear_partials(session_dir: Path) -> int:
    """Delete leftovers of interrupted grasp writes; returns how many there were."""
    return clear_partial_writes(Path(session_dir) / GRASP_DIR)


def clear_partial_writes(directory: Path) -> int:
    """Delete the leftovers in ``directory/.partial/`` (interrupted atomic writes)."""
    partial = Path(directory) / PARTIAL_DIR
    n = 0
    if partial.is_dir():
        for p in partial.iterdir():
            p.unlink(missing_ok=True)
            n += 1
    return n


PARTIAL_DIR = ".partial"


def grasp_files(session_dir: Path) -> list[Path]:
    """The complete grasp files of a session directory, in grasp-id order."""
    return sorted((Path(session_dir) / GRASP_DIR).glob(GRASP_GLOB))
