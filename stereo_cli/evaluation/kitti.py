"""KITTI stereo submissions: which frames, the zip's exact layout, and its checks."""
from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np

from stereo_cli.errors import one_line
from stereo_cli.io.files import (ImageError, decode_image, encode_kitti_png, encode_png,
                                read_file_bytes)
from stereo_cli.io.atomic import atomic_write
from stereo_cli.evaluation.kitti_layout import KITTI

BENCHMARKS = tuple(KITTI)


class SubmissionError(ValueError):
    """A testing folder or submission that the KITTI server would not accept."""


@dataclass(frozen=True)
class Frame:
    name: str  # '000000_10.png'
    left: Path
    right: Path
    size: tuple[int, int]  # (width, height) of the left test image


def expected_names(benchmark: str) -> list[str]:
    count = KITTI[benchmark].test_frames
    return [f"{i:06d}_10.png" for i in range(count)]


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) of an image file."""
    try:
        image = decode_image(read_file_bytes(path), path)
    except ImageError as error:
        raise SubmissionError(str(error)) from None
    return image.shape[1], image.shape[0]


def testing_frames(testing_dir: str | Path, benchmark: str) -> list[Frame]:
    """Every `_10` frame of a KITTI testing folder; refuses an incomplete folder."""
    testing_dir = Path(testing_dir)
    if not testing_dir.is_dir():
        raise SubmissionError(f"{testing_dir}: not a folder")
    folders = KITTI[benchmark].views
    for left_name, right_name in folders:
        left_dir, right_dir = testing_dir / left_name, testing_dir / right_name
        if left_dir.is_dir() and right_dir.is_dir():
            break
    else:
        wanted = " or ".join(f"{l}/ and {r}/" for l, r in folders)
        raise SubmissionError(f"{testing_dir}: no {wanted} for KITTI {benchmark}")
    missing = [n for n in expected_names(benchmark)
               if not (left_dir / n).is_file() or not (right_dir / n).is_file()]
    if missing:
        raise SubmissionError(f"{testing_dir}: {len(missing)} of {len(expected_names(benchmark))}"
                              f" test pairs missing (first: {missing[0]})")
    return [Frame(n, left_dir / n, right_dir / n, image_size(left_dir / n))
            for n in expected_names(benchmark)]


def png_bytes(disparity_px: np.ndarray) -> bytes:
    """The KITTI 16-bit PNG of a disparity map, in memory."""
    return encode_png(encode_kitti_png(disparity_px))


def check_entries(entries: dict[str, bytes], benchmark: str,
                  sizes: dict[str, tuple[int, int]] | None = None) -> None:
    """Raise SubmissionError unless `entries` (zip member name -> PNG bytes) is exactly
    what the server wants: every name, nothing else, 16-bit grey, sizes of the test images."""
    prefix = KITTI[benchmark].submission_prefix
    wanted = [prefix + n for n in expected_names(benchmark)]
    missing = [n for n in wanted if n not in entries]
    if missing:
        raise SubmissionError(f"{len(missing)} of {len(wanted)} files missing "
                              f"(first: {missing[0]})")
    extra = sorted(set(entries) - set(wanted))
    if extra:
        raise SubmissionError(f"unexpected entries in the submission (first: {extra[0]})")
    for member in wanted:
        try:
            image = decode_image(np.frombuffer(entries[member], np.uint8), member)
        except ImageError:
            raise SubmissionError(f"{member}: not a PNG") from None
        if image.dtype != np.uint16 or image.ndim != 2:
            channels = 1 if image.ndim == 2 else image.shape[2]
            raise SubmissionError(f"{member}: must be 16-bit greyscale, is {image.dtype}, "
                                  f"{channels} channel(s)")
        name = member[len(prefix):]
        if sizes is not None and (image.shape[1], image.shape[0]) != sizes[name]:
            raise SubmissionError(f"{member}: is {image.shape[1]}x{image.shape[0]}, its test "
                                  f"image is {sizes[name][0]}x{sizes[name][1]}")


def write_submission(path: str | Path, entries: dict[str, bytes], benchmark: str,
                     sizes: dict[str, tuple[int, int]]) -> None:
    """Check, then write the zip atomically (no wrapper folder)."""
    check_entries(entries, benchmark, sizes)
    with atomic_write(path) as temporary:
        with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as archive:
            for member in sorted(entries):
                archive.writestr(member, entries[member])


# A submission holds at most a few hundred PNGs of well under a megabyte each.
MAX_ENTRIES = 10_000
MAX_ENTRY_BYTES = 64 * 2 ** 20


def read_submission(path: str | Path) -> dict[str, bytes]:
    """Zip member name -> bytes (folders left out).  SubmissionError for a damaged or
    encrypted zip, an entry whose name leaves the archive's root (zip slip: '../x.png',
    '/x.png'), a name given twice, or sizes no submission has (a zip bomb)."""
    try:
        archive = zipfile.ZipFile(path)
    except Exception as error:  # noqa: BLE001 - zipfile meets damaged bytes with many kinds
        raise SubmissionError(f"{path}: not a readable zip ({one_line(error)})") from None
    with archive:
        infos = archive.infolist()
        if any(not info.filename for info in infos):
            raise SubmissionError(f"{path}: an entry without a name")
        members = [info for info in infos if not info.is_dir()]
        check_members(members)
        try:
            return {info.filename: archive.read(info) for info in members}
        except Exception as error:  # noqa: BLE001 - bad CRC, zlib.error, EOFError, encrypted...
            raise SubmissionError(f"{path}: not a readable zip "
                                  f"({one_line(error)})") from None


def check_members(members: list[zipfile.ZipInfo]) -> None:
    if len(members) > MAX_ENTRIES:
        raise SubmissionError(f"{len(members)} entries: no submission has more than "
                              f"{MAX_ENTRIES}")
    seen = set()
    for info in members:
        name = info.filename
        parts = PurePosixPath(name.replace("\\", "/")).parts
        if name.startswith(("/", "\\")) or ".." in parts or (parts and ":" in parts[0]):
            raise SubmissionError(f"{name}: an entry outside the archive's root")
        if name in seen:
            raise SubmissionError(f"{name}: two entries of that name")
        seen.add(name)
        if info.file_size > MAX_ENTRY_BYTES:
            raise SubmissionError(f"{name}: {info.file_size} bytes uncompressed, more than a "
                                  "disparity PNG can be")


def entry_name(frame: Frame, benchmark: str) -> str:
    return KITTI[benchmark].submission_prefix + frame.name


def sizes_of(frames: list[Frame]) -> dict[str, tuple[int, int]]:
    return {f.name: f.size for f in frames}


__all__ = ["SubmissionError", "Frame", "testing_frames", "png_bytes", "check_entries",
           "write_submission", "read_submission", "entry_name", "sizes_of", "BENCHMARKS"]
