"""3D photos: one file holding both views, as 3D cameras save them.

- MPO (Multi Picture Object, CIPA DC-007), from the Fujifilm FinePix REAL 3D, the Nintendo
  3DS and others: JPEG frames one after another, the first the left view.  Pillow reads its
  frames; `views` picks two of a file with more (I, J: left, right).
- JPS (JPEG Stereo): one JPEG holding the views side by side, the right view in the left
  half (the cross-eyed convention of the format).

Both are told by their suffix: an ordinary JPEG may carry MPO frames of its own (a phone's
depth or gain map), which are not a second view.
"""
from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from stereo_cli.errors import InputError
from stereo_cli.io.files import (MAX_IMAGE_PIXELS, ImageError, read_file_bytes,
                                 read_image_rgb, to_rgb_float)
from stereo_cli.cameras.frames import split_frame

STEREO_PHOTO_SUFFIXES = (".mpo", ".jps")


def is_stereo_photo(path: str | os.PathLike) -> bool:
    """Whether `path` names a 3D photo (.mpo or .jps, any case)."""
    return Path(path).suffix.lower() in STEREO_PHOTO_SUFFIXES


def parse_views(text: str | None) -> tuple[int, int] | None:
    """'I,J' -> (I, J): an MPO's frames to take as left and right; InputError otherwise."""
    if text is None:
        return None
    parts = text.split(",")
    try:
        views = tuple(int(part) for part in parts)
    except ValueError:
        views = ()
    if len(views) != 2 or min(views) < 0 or views[0] == views[1]:
        raise InputError(f"--views {text}: give two different frame numbers I,J (from 0), "
                         "the left view first")
    return views


def read_mpo(path: str | os.PathLike, views: tuple[int, int] | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) (H, W, 3) float32 RGB 0..255 of an MPO file: its frames 0 and 1, or
    `views`; ImageError for a damaged file or one with a single frame, InputError for
    `views` out of range."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    data = read_file_bytes(path)  # read once; the path's own errors in our words
    try:
        with Image.open(io.BytesIO(data.tobytes())) as photo:
            width, height = photo.size
            if width * height > MAX_IMAGE_PIXELS:
                raise ImageError(f"{path}: each view claims {width}x{height} pixels, more "
                                 f"than {MAX_IMAGE_PIXELS // 1_000_000} megapixels")
            count = getattr(photo, "n_frames", 1)
            if count < 2:
                raise ImageError(f"{path}: an MPO 3D photo holds two views or more, this one "
                                 f"holds {count}")
            left_index, right_index = views or (0, 1)
            if max(left_index, right_index) >= count:
                raise InputError(f"--views {left_index},{right_index}: {path.name} holds "
                                 f"{count} views (0 to {count - 1})")
            frames = []
            for index in (left_index, right_index):
                photo.seek(index)
                frames.append(np.asarray(photo.convert("RGB")))
    except (ImageError, InputError):
        raise  # ours, above: already one line
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, EOFError) as error:
        raise ImageError(f"{path}: not a readable MPO 3D photo ({error})") from None
    if frames[0].shape != frames[1].shape:
        raise ImageError(f"{path}: its views differ in size ({frames[0].shape[1]}x"
                         f"{frames[0].shape[0]} and {frames[1].shape[1]}x{frames[1].shape[0]})")
    return to_rgb_float(frames[0]), to_rgb_float(frames[1])


def read_jps(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) of a JPS file: its halves side by side, the right view first."""
    right, left = split_frame(read_image_rgb(path), "sbs", str(path))
    return left, right


def read_stereo_photo(path: str | os.PathLike, views: tuple[int, int] | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) of an MPO or JPS file (`views`: an MPO's frames)."""
    if Path(path).suffix.lower() == ".jps":
        if views is not None:
            raise InputError(f"--views picks the frames of an MPO file; {Path(path).name} is "
                             "a JPS, whose two views are its halves")
        return read_jps(path)
    return read_mpo(path, views)
