"""Stereo video in and colour video out, through OpenCV's FFmpeg backend: one video whose
frames hold both views (side by side, top and bottom), or two synchronised videos; the output
written under a temporary name and put in place whole (also when the run is interrupted, so
the frames done so far make a playable video)."""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from stereo_cli.errors import InputError
from stereo_cli.io.files import decoder_messages_silenced, to_rgb_float
from stereo_cli.io.atomic import current_umask, temporary_prefix

# The codecs of opencv-python-headless's FFmpeg build, by the output's suffix.
VIDEO_CODECS = {".mp4": "mp4v", ".avi": "MJPG"}
FALLBACK_FPS = 30.0  # for the containers that do not say


@dataclass(frozen=True)
class VideoInfo:
    """What a video's container says: frame size (px), frames per second, frame count."""
    width: int
    height: int
    fps: float
    frame_count: int


def open_video(path: Path) -> tuple[cv2.VideoCapture, VideoInfo]:
    """An opened capture of `path` and its VideoInfo; InputError when OpenCV cannot read it."""
    if not path.is_file():
        raise InputError(f"{path}: no such video file")
    with decoder_messages_silenced():
        capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise InputError(f"{path}: not a video OpenCV can open")
    info = VideoInfo(int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
                     int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
                     float(capture.get(cv2.CAP_PROP_FPS)) or FALLBACK_FPS,
                     int(capture.get(cv2.CAP_PROP_FRAME_COUNT)))
    if info.width <= 0 or info.height <= 0 or info.frame_count <= 0:
        capture.release()
        raise InputError(f"{path}: not a video OpenCV can open (no frames)")
    return capture, info


class StereoVideo:
    """The frames of one video (each frame holding both views) or of two synchronised ones,
    as (H, W, 3) float32 RGB 0..255."""

    def __init__(self, path, right_path=None):
        self.paths = [Path(path)] + ([Path(right_path)] if right_path else [])
        self.captures, infos = [], []
        try:
            for one in self.paths:
                capture, info = open_video(one)
                self.captures.append(capture)
                infos.append(info)
            if len(infos) == 2:
                check_synchronised(*self.paths, *infos)
        except BaseException:
            self.close()
            raise
        self.info = infos[0]

    def frames(self, start: int = 0, end: int | None = None, every: int = 1
               ) -> Iterator[tuple[int, np.ndarray, np.ndarray | None]]:
        """(index, left, right) for frames start, start + every, ... before `end`; right is
        None for a single video (its frames hold both views)."""
        end = self.info.frame_count if end is None else min(end, self.info.frame_count)
        for index in range(end):
            wanted = index >= start and (index - start) % every == 0
            images = [self.next_frame(capture, path, index, decode=wanted)
                      for capture, path in zip(self.captures, self.paths)]
            if wanted:
                yield index, images[0], images[1] if len(images) == 2 else None

    def next_frame(self, capture, path: Path, index: int, decode: bool) -> np.ndarray | None:
        """The capture's next frame, None when not `decode`d (read in order: seeking is not
        exact in every codec)."""
        grabbed = capture.grab()
        ok, frame = capture.retrieve() if grabbed and decode else (grabbed, None)
        if not ok:
            raise InputError(f"{path}: ends at frame {index}, its header said "
                             f"{self.info.frame_count}")
        return to_rgb_float(frame, bgr=True) if decode else None

    def close(self) -> None:
        for capture in self.captures:
            capture.release()


def check_synchronised(left_path: Path, right_path: Path, left: VideoInfo,
                       right: VideoInfo) -> None:
    """InputError unless the two videos have the same frame size and number of frames."""
    if (left.width, left.height) != (right.width, right.height):
        raise InputError(f"{left_path} is {left.width}x{left.height}, {right_path} is "
                         f"{right.width}x{right.height}: two views must have one size")
    if left.frame_count != right.frame_count:
        raise InputError(f"{left_path} has {left.frame_count} frames, {right_path} "
                         f"{right.frame_count}: two views must have as many")


def check_video_output(path: Path) -> str:
    """The FourCC for `path` by its suffix; InputError for a suffix we cannot write."""
    codec = VIDEO_CODECS.get(path.suffix.lower())
    if codec is None:
        raise InputError(f"{path}: the video goes to .mp4 or .avi")
    if not path.parent.is_dir() and str(path.parent):
        raise InputError(f"{path}: output folder {path.parent} does not exist")
    return codec


class VideoOutput:
    """A colour video written frame by frame to a temporary file beside `path`, put in place
    by finish() (whole and playable), or removed by abandon()."""

    def __init__(self, path, fps: float):
        self.path, self.fps = Path(path), fps
        self.codec = check_video_output(self.path)
        self.writer: cv2.VideoWriter | None = None
        self.temporary: Path | None = None
        self.frames_written = 0

    def write(self, rgb: np.ndarray) -> None:
        """Append one (H, W, 3) uint8 RGB frame (the first one fixes the size)."""
        if self.writer is None:
            self.open(rgb.shape[1], rgb.shape[0])
        self.writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self.frames_written += 1

    def open(self, width: int, height: int) -> None:
        folder = self.path.parent if str(self.path.parent) else Path(".")
        handle, name = tempfile.mkstemp(prefix=temporary_prefix(self.path),
                                        suffix=self.path.suffix, dir=folder)
        os.close(handle)
        self.temporary = Path(name)
        self.writer = cv2.VideoWriter(name, cv2.VideoWriter_fourcc(*self.codec), self.fps,
                                      (width, height))
        if not self.writer.isOpened():
            self.abandon()
            raise InputError(f"{self.path}: OpenCV cannot write {self.codec} video here")

    def finish(self) -> bool:
        """Close the video and put it in place; False when no frame was written (no file)."""
        if self.writer is None or not self.frames_written:
            self.abandon()
            return False
        self.writer.release()
        os.chmod(self.temporary, 0o666 & ~current_umask())
        os.replace(self.temporary, self.path)
        self.writer = self.temporary = None
        return True

    def abandon(self) -> None:
        """Close the video and remove what was written."""
        if self.writer is not None:
            self.writer.release()
        if self.temporary is not None:
            self.temporary.unlink(missing_ok=True)
        self.writer = self.temporary = None
