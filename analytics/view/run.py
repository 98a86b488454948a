"""What ``grasplog view`` does: point a Rerun recording at its sinks and log a session.

:class:`ViewConfig` says where the session goes (the native viewer, an .rrd file, the
web viewer, or several .rrd files); :func:`run_view` opens those sinks (the viewer
executable, the ``rerun --serve-web`` server bound to localhost) and calls
:func:`grasplog.analytics.view.session.log_session` or :func:`~grasplog.analytics.view.session.log_parts`.
Nothing here prints: :class:`ViewRun` says what was done.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from grasplog.schemas.ground.errors import ConfigError, GrasplogError
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.layout import check_directory


class ViewerError(GrasplogError):
    """No Rerun viewer can be opened here (no display, no viewer executable)."""


@dataclass(frozen=True)
class ViewConfig:
    """What ``grasplog view`` was asked to do."""

    session: Path  # session directory
    save: Path | None = None  # write the recording to this .rrd file
    web: bool = False  # serve the web viewer on localhost
    grasps: tuple[int, ...] | None = None  # grasp ids to show; None = all
    abort_points: int | None = None  # n of the replay models shown; None = largest
    vision_steps: bool = True  # run the vision pipeline for its step images
    world: bool = True  # log the 3D world
    web_port: int = 9090  # HTTP port of the web viewer
    grpc_port: int = 9876  # port of the gRPC server the web viewer reads from
    parts: Path | None = None  # write the session as several .rrd files into this directory
    part_size: int = 50  # grasps per file with ``parts``

    def __post_init__(self) -> None:
        if self.save is not None and self.save.suffix != ".rrd":
            raise ConfigError("save", f"writes a Rerun recording: name it *.rrd (got {self.save})")
        if self.parts is not None and (self.save is not None or self.web):
            raise ConfigError("parts", "writes files of its own", leave_out=("save", "web"))
        if self.parts is not None and self.parts.suffix == ".rrd":
            raise ConfigError("parts", f"names a directory, not a file (got {self.parts})")
        if self.part_size < 1:
            raise ConfigError("part_size", f"must be at least 1 (got {self.part_size})")
        if self.abort_points is not None and self.abort_points < 1:
            raise ConfigError("abort_points", f"must be at least 1 (got {self.abort_points})")

    @property
    def native(self) -> bool:
        """Shown in the native Rerun viewer (no file, no web viewer)."""
        return self.save is None and not self.web and self.parts is None


@dataclass
class ViewRun:
    """What :func:`run_view` logged and where it went."""

    summary: object  # analytics.view.session.ViewSummary
    seconds: float
    url: str | None = None  # the web viewer's address (``web``)
    files: list[Path] = field(default_factory=list)  # the recordings written (``parts``)
    recording: object = None  # the open rr.RecordingStream (``web``: keep it while serving)

    def left_out(self, session: Path) -> list[tuple[Path, str]]:
        """The grasp files left out as unreadable, with the reason."""
        from grasplog.schemas.recording.layout import grasp_path

        return [(grasp_path(session, gid), why) for gid, why in self.summary.skipped]


def viewer_executable() -> str:
    """The ``rerun`` viewer next to this Python (the venv) or on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if not found:
        raise ViewerError(
            "no Rerun viewer executable ('rerun') found; install rerun-sdk",
            use={"save": "FILE.rrd", "web": True},
        )
    return found


def rerun_binary() -> str:
    """The rerun executable itself (not its Python launcher, which would outlive us)."""
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).with_name("rerun")
        if binary.is_file():
            return str(binary)
    except ImportError:
        pass
    return viewer_executable()


def _die_with_parent() -> None:
    """In the server's process: end when grasplog ends, however it ends (Linux)."""
    import signal

    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # elsewhere atexit stops it on a normal exit


def start_web_server(web_port: int, grpc_port: int) -> None:
    """``rerun --serve-web`` on 127.0.0.1 (web viewer + gRPC proxy), stopped at exit."""
    import atexit
    import socket
    import subprocess

    for option, port in (("web_port", web_port), ("grpc_port", grpc_port)):
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                raise ConfigError(option, f"{port} is in use: pick another port")
    server = subprocess.Popen(
        [rerun_binary(), "--serve-web", "--bind", "127.0.0.1", "--port",
         str(grpc_port), "--web-viewer-port", str(web_port)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=_die_with_parent,
    )  # fmt: skip
    atexit.register(server.terminate)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and server.poll() is None:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", grpc_port)) == 0:
                return
        time.sleep(0.1)
    server.terminate()
    raise ViewerError("the Rerun web server did not start", use={"save": "FILE.rrd"})


def check_display() -> None:
    """A native viewer needs a display (Linux: DISPLAY or WAYLAND_DISPLAY)."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise ViewerError(
            "cannot open the Rerun viewer: no display (DISPLAY/WAYLAND_DISPLAY unset); save "
            "a recording to open elsewhere, or serve it to a browser",
            use={"save": "FILE.rrd", "web": True},
        )


def open_sinks(cfg: ViewConfig, rec) -> str | None:
    """Point the recording at the file, web server and/or viewer; returns the web URL."""
    import rerun as rr

    sinks = []
    url = None
    if cfg.save is not None:
        cfg.save.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(cfg.save)))
    if cfg.web:
        # rr.serve_web_viewer has no bind address (it listens on every interface), so the
        # web viewer and its gRPC proxy are the rerun CLI's, bound to localhost only
        grpc_url = f"rerun+http://127.0.0.1:{cfg.grpc_port}/proxy"
        start_web_server(cfg.web_port, cfg.grpc_port)
        sinks.append(rr.GrpcSink(grpc_url))
        url = f"http://127.0.0.1:{cfg.web_port}/?url={grpc_url}"
    if sinks:
        rr.set_sinks(*sinks, recording=rec)
    if cfg.native:
        check_display()
        try:
            rr.spawn(executable_path=viewer_executable(), recording=rec)
        except Exception as e:  # the SDK's errors here are not ours to let through raw
            raise ViewerError(
                f"could not start the Rerun viewer ({type(e).__name__}: {e})",
                use={"save": "FILE.rrd", "web": True},
            ) from e
    return url


def run_view(cfg: ViewConfig, progress: Progress | None = None) -> ViewRun:
    """Log the session to the sinks ``cfg`` asks for (``progress(done, total)`` per grasp).

    The session and its results are checked before any viewer is opened.  With ``web``
    the recording stays connected: keep the returned :class:`ViewRun` while serving.
    """
    check_directory(cfg.session)  # a wrong path answers before Rerun and the models load
    import rerun as rr
    from grasplog.analytics.view.session import APP_ID, log_parts, log_session
    from grasplog.analytics.view.sources import plan_view

    started = time.perf_counter()
    plan = plan_view(cfg.session, cfg.grasps, cfg.abort_points, cfg.vision_steps, cfg.world)
    if cfg.parts is not None:
        report(progress, 0, len(plan.files))
        summary, files = log_parts(
            cfg.session, cfg.parts, part_size=cfg.part_size, plan=plan, progress=progress
        )
        return ViewRun(summary, time.perf_counter() - started, files=files)
    rec = rr.RecordingStream(APP_ID)
    url = open_sinks(cfg, rec)
    report(progress, 0, len(plan.files))
    summary = log_session(
        cfg.session,
        cfg.grasps,
        cfg.abort_points,
        recording=rec,
        vision_steps=cfg.vision_steps,
        world=cfg.world,
        plan=plan,
        progress=progress,
    )
    rec.flush()
    if not cfg.web:
        rec.disconnect()  # closes the file (footer written) and the viewer connection
    return ViewRun(summary, time.perf_counter() - started, url=url, recording=rec)
