"""``grasplog view``: open a session in the Rerun viewer, save it as .rrd, or serve it on the web.

A thin entry point: it parses the options, opens a Rerun sink and calls
:func:`analytics.view.session.log_session`, which does the logging.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import click

from grasplog.exits import LEFT_OUT_HELP, left_out
from grasplog.options import (
    abort_points_option,
    default_of,
    grasp_ids_option,
    parse_grasp_ids,
    progress_bar,
)
from schemas.ground.errors import ConfigError, GrasplogError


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
            raise GrasplogError("--parts writes files of its own: leave out --save and --web")
        if self.parts is not None and self.parts.suffix == ".rrd":
            raise ConfigError("parts", f"names a directory, not a file (got {self.parts})")
        if self.part_size < 1:
            raise ConfigError("part_size", f"must be at least 1 (got {self.part_size})")
        if self.abort_points is not None and self.abort_points < 1:
            raise ConfigError("abort_points", f"must be at least 1 (got {self.abort_points})")

    @property
    def native(self) -> bool:
        return self.save is None and not self.web and self.parts is None


def _viewer_executable() -> str:
    """The ``rerun`` viewer next to this Python (the venv) or on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if not found:
        raise ViewerError(
            "no Rerun viewer executable ('rerun') found; install rerun-sdk, or use "
            "--save FILE.rrd / --web"
        )
    return found


def _rerun_binary() -> str:
    """The rerun executable itself (not its Python launcher, which would outlive us)."""
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).with_name("rerun")
        if binary.is_file():
            return str(binary)
    except ImportError:
        pass
    return _viewer_executable()


def _die_with_parent() -> None:
    """In the server's process: end when grasplog ends, however it ends (Linux)."""
    import signal

    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # elsewhere atexit stops it on a normal exit


def _start_web_server(cfg: ViewConfig) -> None:
    """``rerun --serve-web`` on 127.0.0.1 (web viewer + gRPC proxy), stopped at exit."""
    import atexit
    import socket
    import subprocess

    for port in (cfg.web_port, cfg.grpc_port):
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                raise ViewerError(f"port {port} is in use; pick another --web-port/--grpc-port")
    server = subprocess.Popen(
        [_rerun_binary(), "--serve-web", "--bind", "127.0.0.1", "--port",
         str(cfg.grpc_port), "--web-viewer-port", str(cfg.web_port)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=_die_with_parent,
    )  # fmt: skip
    atexit.register(server.terminate)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and server.poll() is None:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", cfg.grpc_port)) == 0:
                return
        time.sleep(0.1)
    server.terminate()
    raise ViewerError("the Rerun web server did not start; use --save FILE.rrd instead")


def _check_display() -> None:
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise ViewerError(
            "cannot open the Rerun viewer: no display (DISPLAY/WAYLAND_DISPLAY unset); "
            "use --save FILE.rrd to open it elsewhere, or --web to serve it to a browser"
        )


def _open_sinks(cfg: ViewConfig, rec) -> str | None:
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
        _start_web_server(cfg)
        sinks.append(rr.GrpcSink(grpc_url))
        url = f"http://127.0.0.1:{cfg.web_port}/?url={grpc_url}"
    if sinks:
        rr.set_sinks(*sinks, recording=rec)
    if cfg.native:
        _check_display()
        try:
            rr.spawn(executable_path=_viewer_executable(), recording=rec)
        except Exception as e:  # the SDK's errors here are not ours to let through raw
            raise ViewerError(
                f"could not start the Rerun viewer ({type(e).__name__}: {e}); "
                "use --save FILE.rrd or --web"
            ) from e
    return url


def run_view(cfg: ViewConfig) -> None:
    """Log the session to the sinks ``cfg`` asks for, and report what was shown."""
    import rerun as rr

    from analytics.view.session import APP_ID, log_session
    from analytics.view.sources import plan_view

    started = time.perf_counter()
    # check the session and its results before any viewer is opened
    plan = plan_view(cfg.session, cfg.grasps, cfg.abort_points, cfg.vision_steps, cfg.world)
    if cfg.parts is not None:
        _write_parts(cfg, plan, started)
        return
    rec = rr.RecordingStream(APP_ID)
    url = _open_sinks(cfg, rec)
    with progress_bar("logging") as progress:
        progress(0, len(plan.files))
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
    seconds = time.perf_counter() - started
    msg = f"{cfg.session}: {len(summary.grasps)} grasps logged in {seconds:.1f} s"
    if summary.skipped:
        msg += f", {len(summary.skipped)} unreadable skipped"
    if cfg.save is not None:
        msg += f"; wrote {cfg.save} ({cfg.save.stat().st_size / 1e6:.1f} MB)"
    click.echo(msg)
    for note in summary.notes:
        click.echo(f"  note: {note}")
    if url:
        click.echo(f"web viewer: {url}  (Ctrl-C to stop)")
        _serve_forever()
    from schemas.recording.layout import grasp_path

    left_out([(grasp_path(cfg.session, gid), why) for gid, why in summary.skipped], "the recording")


def _write_parts(cfg: ViewConfig, plan, started: float) -> None:
    """``--parts DIR``: the session as recordings of ``--part-size`` grasps, progress shown."""
    from analytics.view.session import log_parts

    with progress_bar("logging") as progress:
        progress(0, len(plan.files))
        summary, files = log_parts(
            cfg.session, cfg.parts, part_size=cfg.part_size, plan=plan, progress=progress
        )
    seconds = time.perf_counter() - started
    size = sum(f.stat().st_size for f in files) / 1e6
    msg = (
        f"{cfg.session}: {len(summary.grasps)} grasps logged in {seconds:.1f} s; wrote "
        f"{len(files)} recording(s) to {cfg.parts} ({size:.1f} MB)"
    )
    if summary.skipped:
        msg += f", {len(summary.skipped)} unreadable skipped"
    click.echo(msg)
    for note in summary.notes:
        click.echo(f"  note: {note}")


def _serve_forever() -> None:
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass


@click.command("view", epilog=LEFT_OUT_HELP)
@click.argument("session", type=click.Path(path_type=Path))
@click.argument("more_grasps", nargs=-1, metavar="")
@click.option(
    "--save",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Write the recording to FILE.rrd (open it later with 'rerun FILE.rrd').",
)
@grasp_ids_option(
    "grasp_specs", "Only these grasps: --grasp 12 40, --grasp 12,40 or --grasp 0-199."
)
@click.option(
    "--web",
    is_flag=True,
    help="Serve the web viewer instead, bound to 127.0.0.1 only (reach it from another "
    "machine through an SSH tunnel).",
)
@click.option(
    "--parts",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    metavar="DIR",
    help="Write the session as several recordings into DIR (grasps_000000-000049.rrd ...).",
)
@click.option(
    "--part-size",
    type=int,
    default=default_of(ViewConfig, "part_size"),
    show_default=True,
    help="Grasps per recording with --parts (1: one per grasp, on its own grasp_time).",
)
@abort_points_option("Show p(t) of the replay models with N abort points [default: the largest N].")
@click.option(
    "--vision-steps/--no-vision-steps",
    default=default_of(ViewConfig, "vision_steps"),
    show_default=True,
    help="Run the vision pipeline on the frames to show its step images.",
)
@click.option("--no-3d", "no_world", is_flag=True, help="Leave out the 3D hand and markers.")
@click.option(
    "--web-port", type=click.IntRange(1, 65535), default=default_of(ViewConfig, "web_port"),
    show_default=True, help="Web viewer port.",
)  # fmt: skip
@click.option(
    "--grpc-port", type=click.IntRange(1, 65535), default=default_of(ViewConfig, "grpc_port"),
    show_default=True, help="gRPC port.",
)  # fmt: skip
def command(
    session,
    more_grasps,
    save,
    grasp_specs,
    web,
    parts,
    part_size,
    abort_points,
    vision_steps,
    no_world,
    web_port,
    grpc_port,
) -> None:
    """Open SESSION in the Rerun viewer: signature, frames, vision steps, p(t), overview."""
    if more_grasps and not grasp_specs:
        raise click.UsageError(f"unexpected argument(s) {' '.join(more_grasps)}")
    cfg = ViewConfig(
        session=session,
        save=save,
        web=web,
        grasps=parse_grasp_ids(tuple(grasp_specs) + tuple(more_grasps)),
        abort_points=abort_points,
        vision_steps=vision_steps,
        world=not no_world,
        web_port=web_port,
        grpc_port=grpc_port,
        parts=parts,
        part_size=part_size,
    )
    run_view(cfg)
