"""The option groups of the commands that run pairs (predict, batch, video, and the commands
still to come), each a dataclass that the click layer (stereo_cli/commands/common.py) builds
once: the inputs and camera (`CameraOptions`), what every such command writes alike
(`OutputOptions`), and the model (`stereo_cli.methods.options.ModelOptions`).  A new option
is one field of one group and one click option beside its group's others."""
from __future__ import annotations

from dataclasses import dataclass

from stereo_cli.cameras import AUTO, Camera, camera_for
from stereo_cli.colormap import Colouring
from stereo_cli.errors import InputError
from stereo_cli.runs.outputs import Calibrations
from stereo_cli.viewer.recording import RecordingTarget


@dataclass(frozen=True)
class CameraOptions:
    """How the inputs hold their views and what gives them geometry: --sbs / --top-bottom
    (frame_layout), --views (an MPO's frames), --rectify and --rectify-alpha (a raw rig, or
    auto), --save-rectification (where --rectify auto's estimate goes), and --calib or
    --focal, --baseline, --doffs, --cx, --cy (the calibration that depth and points need)."""
    frame_layout: str | None = None  # 'sbs', 'top-bottom', or None: two files per pair
    rectify_path: str | None = None
    rectify_alpha: float = 0.0
    calib_path: str | None = None
    focal_px: float | None = None
    baseline_m: float | None = None
    doffs_px: float = 0.0
    cx_px: float | None = None
    cy_px: float | None = None
    photo_views: tuple[int, int] | None = None
    save_rectification_path: str | None = None

    @property
    def explicit_calibration(self) -> dict:
        """--focal, --baseline, --doffs, --cx and --cy as runs.outputs.explicit_or_none's
        keyword arguments."""
        return {"focal_px": self.focal_px, "baseline_m": self.baseline_m,
                "doffs_px": self.doffs_px, "cx_px": self.cx_px, "cy_px": self.cy_px}

    def camera(self, rectified_dir: str | None = None) -> Camera:
        """The Camera that makes each input a rectified pair (its rig read now); InputError
        when the rectified views are to be written (`rectified_dir`) and there is no rig,
        or --save-rectification comes without --rectify auto."""
        if self.save_rectification_path and self.rectify_path != AUTO:
            raise InputError("--save-rectification saves what --rectify auto estimates: give "
                             "--rectify auto")
        camera = camera_for(self.frame_layout, self.rectify_path, self.rectify_alpha,
                            self.photo_views)
        if rectified_dir and not camera.rectifier:
            raise InputError("--write-rectified writes what --rectify makes: give --rectify "
                             "CALIB or --rectify auto")
        return camera

    def calibrations(self, camera: Camera, needed: bool) -> Calibrations:
        """Each pair's calibration; CalibrationError now when `needed` (depth or points are
        asked for) and none is given, or the options contradict each other."""
        return Calibrations(self.calib_path, self.explicit_calibration, needed=needed,
                            camera=camera)


@dataclass(frozen=True)
class OutputOptions:
    """What every command that runs pairs writes alike: the colour images' map, range and
    legend (--colormap, --color-range, --legend), the point cloud's farthest depth
    (--max-depth), the rectified views' folder (--write-rectified), the Rerun recording
    (--rerun, --rerun-connect, --rerun-stride; None without one), and whether it prints
    anything but failures and its summary (-q)."""
    colouring: Colouring = Colouring()
    max_depth_m: float | None = None
    rectified_dir: str | None = None
    quiet: bool = False
    recording: RecordingTarget | None = None
