"""Reading images and writing disparity files: the KITTI 16-bit PNG, PFM and NPY codecs,
depth and confidence maps.

Every writer goes through `atomic_write` (stereo_cli/io/atomic.py), so an interrupted run
never leaves half a file.
"""
from __future__ import annotations

import os
import sys
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from stereo_cli.errors import InputError, one_line
from stereo_cli.io.atomic import atomic_write, write_bytes
from stereo_cli.io.image_header import claimed_size

KITTI_SCALE = 256.0  # a KITTI disparity PNG stores d * 256; 0 = invalid


class ImageError(ValueError):
    """An input file that is missing, unreadable or not an image of a usable kind."""


# The most pixels an input image may claim: a 50-megapixel pair is read (and run downscaled,
# stereo_cli/network/memory.py); a header claiming more is refused before anything is decoded.
MAX_IMAGE_PIXELS = 100_000_000


def read_file_bytes(path: str | os.PathLike) -> np.ndarray:
    """The bytes of an input file, as uint8; ImageError names what is wrong with the path."""
    path = Path(path)
    if path.is_dir():
        raise ImageError(f"{path}: a folder, not an image file")
    if path.is_symlink() and not path.exists():
        raise ImageError(f"{path}: a broken symbolic link (or a loop)")
    if not path.is_file():
        raise ImageError(f"{path}: no such file")
    return np.fromfile(str(path), dtype=np.uint8)


def decode_image(data: np.ndarray, name: str | os.PathLike) -> np.ndarray:
    """Encoded image bytes -> the pixels as stored (any depth and channels; EXIF orientation
    not applied: a rectified view must not be rotated).  The header's claimed size is checked
    against MAX_IMAGE_PIXELS before the decoder allocates it."""
    # the first 64 KiB hold the size in every header we read; a byte more or less only
    # changes how much of a file is scanned: equivalent mutants
    claimed = claimed_size(data[:65536].tobytes())  # pragma: no mutate
    if claimed and claimed[0] * claimed[1] > MAX_IMAGE_PIXELS:
        raise ImageError(f"{name}: the header claims {claimed[0]}x{claimed[1]} pixels, more "
                         f"than {MAX_IMAGE_PIXELS // 1_000_000} megapixels")
    try:
        with decoder_messages_silenced():
            image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    except cv2.error:  # e.g. a header claiming more pixels than OpenCV's limit allows
        raise ImageError(f"{name}: not a readable image (corrupt, or too many pixels)") from None
    if image is None:
        raise ImageError(f"{name}: not a readable image")
    return image


_STDERR_LOCK = threading.Lock()


@contextmanager
def decoder_messages_silenced() -> Iterator[None]:
    """libpng and libjpeg print their warnings and errors on stderr themselves ("libpng
    error: PNG input buffer is incomplete"); the failure is ours to report, in one line."""
    with _STDERR_LOCK:
        sys.stderr.flush()
        try:
            saved = os.dup(2)
        except OSError:  # no stderr at all
            yield
            return
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 2)
        os.close(null)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def read_image_rgb(path: str | os.PathLike) -> np.ndarray:
    """Read a PNG/JPEG (8- or 16-bit; grey, RGB or RGBA) as (H, W, 3) float32 RGB in 0..255."""
    return to_rgb_float(decode_image(read_file_bytes(path), path), bgr=True)


def to_rgb_float(image: np.ndarray, bgr: bool = False) -> np.ndarray:
    """Any (H, W), (H, W, 1|3|4) uint8/uint16/float image -> (H, W, 3) float32 RGB 0..255."""
    image = np.asarray(image)
    if image.dtype == np.uint16:
        image = image.astype(np.float32) / 257.0
    elif image.dtype == np.uint8:
        image = image.astype(np.float32)
    elif np.issubdtype(image.dtype, np.floating):
        image = image.astype(np.float32)
    else:
        raise ImageError(f"unsupported pixel type {image.dtype}")
    if image.ndim == 2:
        image = image[:, :, None]
    if image.ndim != 3 or image.shape[2] not in (1, 3, 4):
        raise ImageError(f"unsupported image shape {image.shape}")
    if image.shape[2] == 1:
        return np.repeat(image, 3, axis=2)
    image = image[:, :, :3]
    return image[:, :, ::-1].copy() if bgr else image


def encode_kitti_png(disparity_px: np.ndarray) -> np.ndarray:
    """(H, W) float px -> (H, W) uint16 as the devkit writes: invalid (NaN, inf, < 0) -> 0,
    else clamp(floor(d * 256), 1, 65535).  So 0 px stays valid (code 1)."""
    d = np.asarray(disparity_px, dtype=np.float64)
    valid = np.isfinite(d) & (d >= 0)
    codes = np.clip(np.floor(np.where(valid, d, 0.0) * KITTI_SCALE), 1, 65535)
    return np.where(valid, codes, 0).astype(np.uint16)


def decode_kitti_png(codes: np.ndarray) -> np.ndarray:
    """(H, W) uint16 codes -> (H, W) float32 px with NaN where the code is 0."""
    codes = np.asarray(codes)
    disparity = codes.astype(np.float32) / KITTI_SCALE
    disparity[codes == 0] = np.nan  # pragma: no mutate (None is NaN in a float array)
    return disparity


def write_kitti_png(path: str | os.PathLike, disparity_px: np.ndarray) -> None:
    """Write a KITTI 16-bit grey disparity PNG, atomically."""
    write_png(path, encode_kitti_png(disparity_px))


def read_kitti_png(path: str | os.PathLike) -> np.ndarray:
    """Read a KITTI disparity PNG -> (H, W) float32 px, NaN = invalid."""
    return kitti_codes_to_disparity(decode_image(read_file_bytes(path), path), path)


def kitti_codes_to_disparity(codes: np.ndarray, name: str | os.PathLike) -> np.ndarray:
    """Decoded pixels of a KITTI disparity PNG -> (H, W) float32 px, NaN = invalid."""
    if codes.dtype != np.uint16 or codes.ndim != 2:
        raise ImageError(f"{name}: not a 16-bit grey KITTI disparity PNG")
    return decode_kitti_png(codes)


def write_pfm(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write (H, W) or (H, W, 3) float32 as PFM the way Middlebury does: little-endian
    (scale -1), bottom row first; NaN is written as inf (Middlebury's 'invalid')."""
    # Equivalent mutants: the values are written as "<f4" whatever dtype this gives.
    data = np.asarray(image, dtype=np.float32)  # pragma: no mutate
    data = np.where(np.isnan(data), np.float32(np.inf), data)
    header = "Pf" if data.ndim == 2 else "PF"
    if data.ndim == 3 and data.shape[2] != 3:
        raise ValueError("PFM holds 1 or 3 channels")
    height, width = data.shape[:2]
    with atomic_write(path) as temporary:
        with open(temporary, "wb") as handle:
            handle.write(f"{header}\n{width} {height}\n-1\n".encode("ascii"))
            handle.write(np.ascontiguousarray(data[::-1]).astype("<f4").tobytes())


def read_pfm(path: str | os.PathLike) -> np.ndarray:
    """Read a PFM -> (H, W) or (H, W, 3) float32, top row first, inf kept as inf."""
    with open(path, "rb") as handle:
        # Equivalent mutants: the bound only keeps a file without newlines from being read
        # whole; such a header is refused either way.
        header = handle.readline(16).strip()  # pragma: no mutate
        if header not in (b"Pf", b"PF"):
            raise ImageError(f"{path}: not a PFM file")
        words = pfm_header_words(handle, 3)  # width, height and scale, over one or more lines
        try:
            width, height, scale = int(words[0]), int(words[1]), float(words[2])
        except (IndexError, ValueError):
            raise ImageError(f"{path}: a PFM header needs width, height and scale") from None
        if width < 1 or height < 1 or not np.isfinite(scale) or scale == 0:
            raise ImageError(f"{path}: a PFM of {width}x{height}, scale {scale}")
        channels = 1 if header == b"Pf" else 3
        if width * height * channels > 4 * MAX_IMAGE_PIXELS:
            raise ImageError(f"{path}: the header claims {width}x{height} pixels")
        dtype = "<f4" if scale < 0 else ">f4"
        raw = handle.read(width * height * channels * 4)
    if len(raw) != width * height * channels * 4:
        raise ImageError(f"{path}: truncated PFM")
    data = np.frombuffer(raw, dtype=dtype)
    shape = (height, width) if channels == 1 else (height, width, 3)
    return data.reshape(shape)[::-1].astype(np.float32)


def pfm_header_words(handle, count: int) -> list[bytes]:
    """The next `count` whitespace-separated words (fewer at the end of the file)."""
    words: list[bytes] = []
    while len(words) < count:
        line = handle.readline(256)  # pragma: no mutate (a bound, as in read_pfm)
        if not line:
            break
        words += line.split()
    return words[:count]


def write_npy(path: str | os.PathLike, disparity_px: np.ndarray) -> None:
    """Write (H, W) float32 px as .npy, atomically."""
    with atomic_write(path) as temporary:
        with open(temporary, "wb") as handle:
            np.save(handle, np.asarray(disparity_px, dtype=np.float32))


def view_pixels(view: np.ndarray) -> np.ndarray:
    """A view (H, W, 3) float32 RGB 0..255 as uint8 pixels (rounded); uint8 as it is."""
    if view.dtype == np.uint8:
        return view
    return np.clip(np.rint(view), 0, 255).astype(np.uint8)


def write_rgb_png(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 RGB image as PNG, atomically."""
    write_png(path, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Encode `image` (uint8 or uint16; grey or BGR) as PNG whatever the name, atomically."""
    write_bytes(path, encode_png(image))


def encode_png(image: np.ndarray) -> bytes:
    """The PNG file of `image` (uint8 or uint16; grey or BGR), in memory."""
    ok, encoded = cv2.imencode(".png", image)  # pragma: no mutate (OpenCV: any case)
    if not ok:
        # OpenCV's PNG writer fails only where it raises (a dtype PNG cannot hold): the
        # message's mutants cannot be reached
        raise OSError("could not encode PNG")  # pragma: no mutate
    return encoded.tobytes()


DISPARITY_FORMATS = ("png", "pfm", "npy")
DEPTH_SUFFIXES = (".png", ".pfm", ".npy")


def encode_depth_png(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) metres -> uint16 as the KITTI depth benchmark stores depth: round(Z * 256);
    0 = invalid (NaN, inf, <= 0) or beyond what 16 bits hold (255.99 m)."""
    codes = np.rint(np.asarray(depth_m, dtype=np.float64) * KITTI_SCALE)
    valid = np.isfinite(codes) & (codes >= 1) & (codes <= 65535)  # NaN, inf and <= 0 fail
    return np.where(valid, codes, 0).astype(np.uint16)


def write_depth(path: str | os.PathLike, depth_m: np.ndarray) -> None:
    """Depth in metres by the suffix of `path`: .png 16-bit (Z * 256, 0 = invalid), .pfm
    float32 (inf = invalid, as Middlebury's readers expect), .npy float32 (NaN = invalid)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".png":
        write_png(path, encode_depth_png(depth_m))
    elif suffix == ".pfm":
        write_pfm(path, np.where(np.isfinite(depth_m), depth_m, np.inf))
    elif suffix == ".npy":
        # Equivalent mutant: None for NaN (write_npy casts to float32, None -> NaN).
        write_npy(path, np.where(np.isfinite(depth_m), depth_m, np.nan))  # pragma: no mutate
    else:
        raise ImageError(f"{path}: depth goes to .png, .pfm or .npy")


CONFIDENCE_SUFFIXES = (".png", ".pfm", ".npy")
CONFIDENCE_PNG_SCALE = 65535  # a 16-bit confidence PNG holds round(c * 65535)


def check_confidence_path(path: str | os.PathLike) -> Path:
    """`path`, which must end in .png, .pfm or .npy (InputError otherwise)."""
    path = Path(path)
    if path.suffix.lower() not in CONFIDENCE_SUFFIXES:
        raise InputError(f"{path}: a confidence map goes to .png (16-bit), .pfm or .npy")
    return path


def write_confidence(path: str | os.PathLike, confidence: np.ndarray) -> None:
    """(H, W) confidence in [0, 1] by the suffix of `path`, atomically: .png 16-bit grey,
    value / 65535 = the confidence; .pfm / .npy float32."""
    path = check_confidence_path(path)
    values = np.clip(np.nan_to_num(np.asarray(confidence, np.float32), nan=0.0), 0, 1)
    if path.suffix.lower() == ".png":
        write_png(path, np.rint(values * CONFIDENCE_PNG_SCALE).astype(np.uint16))
    elif path.suffix.lower() == ".pfm":
        write_pfm(path, values)
    else:
        write_npy(path, values)


def read_confidence(path: str | os.PathLike) -> np.ndarray:
    """A confidence map written by write_confidence (or any 16-bit / float map of its
    layout) -> (H, W) float32 in [0, 1]."""
    path = check_confidence_path(path)
    if not path.is_file():
        raise ImageError(f"{path}: no such file")
    if path.suffix.lower() == ".png":
        codes = decode_image(read_file_bytes(path), path)
        if codes.dtype != np.uint16 or codes.ndim != 2:
            raise ImageError(f"{path}: not a 16-bit grey confidence PNG")
        return codes.astype(np.float32) / CONFIDENCE_PNG_SCALE
    data = read_pfm(path) if path.suffix.lower() == ".pfm" else read_npy(path)
    if data.ndim != 2:
        raise ImageError(f"{path}: expected a single-channel confidence map")
    return np.where(np.isfinite(data), data, 0.0).astype(np.float32)


def write_disparity(path: str | os.PathLike, disparity_px: np.ndarray, fmt: str) -> None:
    """Write a disparity map as KITTI PNG, PFM or NPY (atomically)."""
    writers = {"png": write_kitti_png, "pfm": write_pfm, "npy": write_npy}
    if fmt not in writers:
        raise ValueError(f"unknown disparity format {fmt!r}")
    writers[fmt](path, disparity_px)


def read_npy(path: Path) -> np.ndarray:
    """A numeric .npy array as float32 (no pickles: a .npy may come from anyone)."""
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as error:  # noqa: BLE001 - a damaged header raises a dozen kinds (the
        # fuzz run met ValueError, EOFError, SyntaxError, tokenize.TokenError...): all one line
        raise ImageError(f"{path}: not a readable .npy ({one_line(error)})") from None
    if not isinstance(data, np.ndarray) or not (np.issubdtype(data.dtype, np.number)
                                                 or data.dtype == bool):
        raise ImageError(f"{path}: a .npy of {getattr(data, 'dtype', type(data))}, not numbers")
    return data.astype(np.float32)


def read_disparity(path: str | os.PathLike) -> np.ndarray:
    """Read a disparity file by its suffix -> (H, W) float32 px, NaN = invalid.

    .png: KITTI 16-bit (0 = invalid); .pfm: inf = invalid; .npy: float array as stored.
    """
    path = Path(path)
    if not path.is_file():
        raise ImageError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".png":
        return read_kitti_png(path)
    if suffix == ".pfm":
        data = read_pfm(path)
    elif suffix == ".npy":
        data = read_npy(path)
    else:
        raise ImageError(f"{path}: unknown disparity file type (use .png, .pfm or .npy)")
    if data.ndim != 2:
        raise ImageError(f"{path}: expected a single-channel disparity map")
    return np.where(np.isfinite(data), data, np.nan).astype(np.float32)
