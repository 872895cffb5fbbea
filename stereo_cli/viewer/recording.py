"""One run's recording for the Rerun viewer: to OUT.rrd, written under a temporary name
beside it and renamed when the run ends (a run that fails leaves no file; Ctrl-C leaves a
valid one holding the steps done), or streamed to a running viewer (--rerun-connect).
rerun-sdk is imported here only, when a run asks for a recording."""
from __future__ import annotations

import importlib.util
import os
import socket
import threading
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np

from stereo_cli.errors import InputError
from stereo_cli.io.atomic import new_temporary
from stereo_cli.io.files import view_pixels
from stereo_cli.viewer import layout
from stereo_cli.viewer.layout import PairView

VIEWER_EXTRA = "pip install 'stereo-disp[viewer]'"
APPLICATION_ID = "stereo-disp"
# `rerun` and `rerun --serve-web` listen here; --rerun-connect alone streams to it
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"
CONNECT_CHECK_S = 2.0  # how long a viewer's port may take to answer before the run starts
FLUSH_TIMEOUT_S = 60.0  # how long the end of a run waits for a viewer to take what is left


@dataclass(frozen=True)
class RecordingTarget:
    """Where a run's recording goes (--rerun PATH, or --rerun-connect URL) and the point
    cloud's stride (--rerun-stride)."""
    path: str | None = None
    connect_url: str | None = None
    cloud_stride: int = layout.DEFAULT_CLOUD_STRIDE

    @property
    def name(self) -> str:
        """The file, or the viewer's address, as a summary line names it."""
        return self.path or self.connect_url

    def for_shard(self, shard) -> RecordingTarget:
        """A shard's own file: OUT-K-of-N.rrd beside OUT.rrd (a stream is shared)."""
        if shard is None or not self.path:
            return self
        path = Path(self.path)
        return replace(self, path=str(path.with_name(
            f"{path.stem}-{shard.index}-of-{shard.count}{path.suffix}")))


MISSING_EXTRA = f"--rerun and --rerun-connect need rerun-sdk: {VIEWER_EXTRA}"
# rerun-sdk and its blueprint classes take over a second to import on two cores: a run that
# records starts importing them in this thread while its model loads (start_import)
importing: list[threading.Thread] = []


def start_import() -> None:
    """Import rerun-sdk in the background, once; InputError now where it is not installed."""
    if importlib.util.find_spec("rerun") is None:
        raise InputError(MISSING_EXTRA)
    if not importing:
        importing.append(threading.Thread(target=import_quietly, daemon=True))
        importing[0].start()


def import_quietly() -> None:
    try:
        import rerun.blueprint  # noqa: F401 (imported for its import's time)
    except ImportError:
        pass  # import_rerun reports it


def import_rerun():
    """The rerun module (once start_import's import is done), or InputError saying how to
    install it."""
    for thread in importing:
        thread.join()
    try:
        import rerun
        import rerun.blueprint  # noqa: F401 (blueprint() uses it)
    except ImportError:
        raise InputError(MISSING_EXTRA) from None
    return rerun


def check_path(path: str) -> Path:
    """--rerun's path: a .rrd file in a folder that exists (InputError otherwise)."""
    path = Path(path)
    if path.suffix.lower() != ".rrd":
        raise InputError(f"{path}: a Rerun recording ends in .rrd")
    if path.is_dir():
        raise InputError(f"{path}: is a folder")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{path}: output folder {folder} does not exist")
    return path


VIEWER_PORT = 9876  # where a viewer listens when its URL names no port


def viewer_address(url: str) -> tuple[str, int]:
    """(host, port) of a viewer's URL (rerun+http://HOST[:PORT]/proxy); InputError for a URL
    that is not a viewer's."""
    parts = urlsplit(url)
    if not parts.scheme.startswith("rerun") or not parts.hostname:
        raise InputError(f"--rerun-connect {url}: a viewer's address looks like "
                         f"{DEFAULT_CONNECT_URL}")
    return parts.hostname, parts.port or VIEWER_PORT


def check_reachable(url: str) -> None:
    """OSError in one line unless something listens at the viewer URL's host and port."""
    address = viewer_address(url)
    try:
        socket.create_connection(address, CONNECT_CHECK_S).close()
    except OSError:
        raise OSError(f"--rerun-connect: no Rerun viewer at {url} (start one with `rerun`, "
                      "or `rerun --serve-web` on a machine without a display)") from None


def check_target(target: RecordingTarget | None) -> None:
    """What opening the recording would refuse, refused now (before anything is written):
    no rerun-sdk, a bad path, no viewer listening; and rerun-sdk's import begun."""
    if target is None:
        return
    start_import()
    if target.path:
        check_path(target.path)
    else:
        check_reachable(target.connect_url)


def blueprint(rr):
    """The viewer's first layout: the 3D scene beside the left view, disparity, depth and
    confidence, and the seconds per pair."""
    rrb = rr.blueprint
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin=layout.WORLD, name="3D"),
        rrb.Vertical(
            rrb.Grid(rrb.Spatial2DView(origin=layout.LEFT_VIEW, name="left view"),
                     rrb.Spatial2DView(origin=layout.DISPARITY, name="disparity"),
                     rrb.Spatial2DView(origin=layout.DEPTH, name="depth"),
                     rrb.Spatial2DView(origin=layout.CONFIDENCE, name="confidence")),
            rrb.TimeSeriesView(origin=layout.SECONDS, name="seconds per pair"),
            row_shares=[3, 1]),
        column_shares=[3, 2]), collapse_panels=True)


class Recording:
    """A run's recording, open: `log` one step per pair, then `finish` (or `abandon`).
    Open it before any pair runs, its target checked first (check_target: a writable folder,
    a listening viewer).  Steps may be logged from any thread, each one whole."""

    def __init__(self, target: RecordingTarget, max_depth_m: float | None = None):
        rr = import_rerun()
        self.rr, self.target, self.max_depth_m = rr, target, max_depth_m
        self.path = Path(target.path) if target.path else None
        self.temporary: Path | None = None
        self.stream = rr.RecordingStream(APPLICATION_ID)
        if self.path:
            self.temporary = new_temporary(self.path)
            try:
                self.stream.save(self.temporary, default_blueprint=blueprint(rr))
            except BaseException:
                self.temporary.unlink(missing_ok=True)
                raise
        else:
            self.stream.connect_grpc(target.connect_url, default_blueprint=blueprint(rr))
        self.stream.log(layout.WORLD, rr.ViewCoordinates.RDF, static=True)
        self.lock = threading.Lock()
        self.steps = 0

    def log(self, index: int, view: PairView, stamp_ns: int | None = None) -> None:
        """One step: the pair's views and results at `index` of the frame timeline (and its
        stamp, nanoseconds, on the stamp timeline)."""
        rr, stream = self.rr, self.stream
        with self.lock:
            self.set_time(index, stamp_ns)
            stream.log(layout.LEFT_VIEW, rr.Image(view_pixels(view.left_rgb)))
            stream.log(layout.DISPARITY, rr.Image(view.colour_rgb))
            if view.calibration is not None:
                height, width = view.disparity_px.shape
                stream.log(layout.CAMERA, rr.Pinhole(
                    image_from_camera=layout.pinhole_matrix(view.calibration),
                    resolution=[width, height]))
                stream.log(layout.DEPTH, rr.DepthImage(
                    layout.viewer_depth(view.disparity_px, view.calibration), meter=1.0))
                points, colours = layout.viewer_cloud(view, self.max_depth_m,
                                                      self.target.cloud_stride)
                stream.log(layout.POINTS, rr.Points3D(points, colors=colours))
            if view.confidence is not None:
                stream.log(layout.CONFIDENCE, rr.Image(layout.confidence_grey(view.confidence),
                                                       color_model="L"))
            stream.log(layout.SECONDS, rr.Scalars(view.seconds))
            stream.log(layout.LOG, rr.TextLog(layout.log_line(view)))
            self.steps += 1

    def log_failure(self, index: int, name: str, message: str) -> None:
        """A pair that failed, as an error line at its step."""
        with self.lock:
            self.set_time(index, None)
            self.stream.log(layout.LOG, self.rr.TextLog(f"{name}: failed: {message}",
                                                        level="ERROR"))

    def set_time(self, index: int, stamp_ns: int | None) -> None:
        self.stream.set_time(layout.FRAME_TIMELINE, sequence=index)
        if stamp_ns is not None:
            self.stream.set_time(layout.STAMP_TIMELINE,
                                 timestamp=np.datetime64(int(stamp_ns), "ns"))

    def finish(self) -> None:
        """Everything logged, flushed: the file renamed into place (OSError in one line if
        it could not be written whole), or the stream handed to the viewer."""
        where = str(self.path) if self.path else f"--rerun-connect {self.target.connect_url}"
        try:
            self.stream.flush(timeout_sec=FLUSH_TIMEOUT_S)
            self.stream.disconnect()
        except RuntimeError as error:  # the viewer went away, or the disk filled up
            self.abandon()
            raise OSError(f"{where}: {error}") from None
        if self.temporary is None:
            return
        if not self.rr.bindings.check_for_rrd_footer(str(self.temporary)):
            self.abandon()
            raise OSError(f"{where}: the recording could not be written whole (is the disk "
                          "full?)")
        os.replace(self.temporary, self.path)
        self.temporary = None

    def abandon(self) -> None:
        """Stop recording and remove the unfinished file."""
        try:
            self.stream.disconnect()
        finally:
            if self.temporary is not None:
                self.temporary.unlink(missing_ok=True)
                self.temporary = None


@contextmanager
def recording_for(target: RecordingTarget | None, max_depth_m: float | None = None,
                  keep_on_interrupt: bool = True):
    """A Recording for the block (None without a target): finished when the block ends,
    also by an exit or (where `keep_on_interrupt`) Ctrl-C, keeping the steps done so far;
    abandoned on any other error."""
    if target is None:
        yield None
        return
    recording = Recording(target, max_depth_m)
    try:
        yield recording
    except (KeyboardInterrupt, SystemExit) as stop:
        if isinstance(stop, KeyboardInterrupt) and not keep_on_interrupt:
            recording.abandon()
        else:
            recording.finish()
        raise
    except BaseException:
        recording.abandon()
        raise
    recording.finish()
