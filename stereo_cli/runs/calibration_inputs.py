"""The views `stereo-disp calibrate` reads: a folder of pairs (any layout `batch` reads, and
OpenCV's sample naming left01.jpg + right01.jpg), two folders matched by name, a folder of
frames holding both views (side by side, top and bottom), one such video, or two
synchronised videos.  Each view comes as (name, left, right), RGB float32, read when it is
reached (so that a progress bar runs over reading and detection alike)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

from stereo_cli.cameras.frames import split_frame
from stereo_cli.cameras.video import StereoVideo
from stereo_cli.errors import InputError
from stereo_cli.io.files import read_image_rgb
from stereo_cli.runs.pairs import Pair, find_frames, find_pairs, is_image, matching_file

SAMPLE_LEFT, SAMPLE_RIGHT = "left", "right"  # OpenCV's samples: left01.jpg, right01.jpg


@dataclass(frozen=True)
class CalibrationInput:
    """`count` views (an estimate for a video read --every N frames), and `views()`: the
    iterator of (name, left, right)."""
    count: int
    views: Callable[[], Iterator[tuple]]


def sample_named_pairs(folder: Path) -> list[Pair]:
    """OpenCV's sample naming in one folder: leftNN.ext with rightNN.ext."""
    pairs = []
    for left in sorted(p for p in folder.iterdir()
                       if is_image(p) and p.stem.lower().startswith(SAMPLE_LEFT)):
        rest = left.stem[len(SAMPLE_LEFT):]
        partner = (SAMPLE_RIGHT.capitalize() if left.stem[0].isupper() else SAMPLE_RIGHT) + rest
        right = matching_file(folder, partner)
        if right is not None and rest:
            pairs.append(Pair(left, right, left.stem))
    return pairs


def folder_pairs(folder: Path) -> list[Pair]:
    """The pairs of one folder: the layouts `batch` reads, else OpenCV's sample naming."""
    pairs = find_pairs(folder)
    if not pairs:
        pairs = sample_named_pairs(folder)
        for sub in sorted(p for p in folder.rglob("*") if p.is_dir()):
            pairs += sample_named_pairs(sub)
    if not pairs:
        raise InputError(f"{folder}: no stereo pairs in it (left/ + right/, *_left + *_right, "
                         "left01 + right01, KITTI or Middlebury layouts); a folder of frames "
                         "holding both views needs --sbs or --top-bottom")
    return pairs


def two_folder_pairs(left_folder: Path, right_folder: Path) -> list[Pair]:
    """The images of two folders, matched by name (the same file stem in each)."""
    lefts = sorted(p for p in left_folder.iterdir() if is_image(p))
    rights = {p.stem: p for p in sorted(right_folder.iterdir()) if is_image(p)}
    if len(lefts) != len(rights):
        raise InputError(f"{left_folder} holds {len(lefts)} images and {right_folder} "
                         f"{len(rights)}: the two folders of a rig hold one image per view "
                         "each")
    unmatched = [p.name for p in lefts if p.stem not in rights]
    if unmatched:
        raise InputError(f"{unmatched[0]}: no image of that name in {right_folder} (the "
                         "two folders' images are matched by name)")
    return [Pair(p, rights[p.stem], p.stem) for p in lefts]


def pair_views(pairs: list[Pair], layout: str | None) -> Iterator[tuple]:
    for pair in pairs:
        left = read_image_rgb(pair.left)
        if layout:
            yield (pair.key, *split_frame(left, layout, pair.left.name))
        else:
            yield pair.key, left, read_image_rgb(pair.right)


def video_views(path: Path, right_path: Path | None, layout: str | None, every: int
                ) -> Iterator[tuple]:
    video = StereoVideo(path, right_path)
    try:
        for index, left, right in video.frames(every=every):
            name = f"frame {index:06d}"
            yield (name, *split_frame(left, layout, name)) if right is None else \
                (name, left, right)
    finally:
        video.close()


def calibration_input(path, right_path=None, layout: str | None = None, every: int = 1
                      ) -> CalibrationInput:
    """What `path` (and `right_path`) hold, as views; InputError for what is not one of the
    inputs above (a single video or frame folder without --sbs / --top-bottom, a missing
    path, folders that do not match)."""
    path = Path(path)
    right = Path(right_path) if right_path else None
    if layout and right is not None:
        raise InputError(f"--{layout} takes frames holding both views: give one folder or "
                         "video, not two")
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    if right is not None and not right.exists():
        raise InputError(f"{right}: no such file or folder")
    if path.is_dir():
        if right is not None:
            if not right.is_dir():
                raise InputError(f"{right}: give two folders, or two videos")
            pairs = two_folder_pairs(path, right)
        elif layout:
            pairs = find_frames(path)
        else:
            pairs = folder_pairs(path)
        return CalibrationInput(len(pairs), lambda: pair_views(pairs, layout))
    if right is None and not layout:
        raise InputError(f"{path}: one video holds both views only with --sbs or "
                         "--top-bottom; or give the right camera's video too")
    video = StereoVideo(path, right)  # checks it opens (and that two are synchronised)
    frames = video.info.frame_count
    video.close()
    count = -(-frames // every)
    return CalibrationInput(count, lambda: video_views(path, right, layout, every))
