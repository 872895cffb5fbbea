"""Finding left/right pairs in a folder tree, in every layout users bring.

Layouts: KITTI 2015 (image_2/image_3), KITTI 2012 (colored_0/colored_1, image_0/image_1),
Middlebury scenes (im0/im1), `*_left.*`/`*_right.*` files, `left/`/`right/` folders, and
3D photos (`*.mpo`, `*.jps`: one file holding the pair, named as its left and right).
Each pair gets a `key`: the relative output path without extension, unique within the run.
Folders of frames that hold both views (side by side, top and bottom): `find_frames`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from stereo_cli.cameras.stereo_photos import is_stereo_photo
from stereo_cli.evaluation.kitti_layout import KITTI

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".bmp", ".tif", ".tiff"}
FOLDER_PAIRS = (*(views for layout in KITTI.values() for views in layout.views),
                ("left", "right"))


@dataclass(frozen=True)
class Pair:
    left: Path
    right: Path
    key: str  # relative output path without extension, e.g. 'training/000000_10'


def is_image(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in IMAGE_SUFFIXES


def find_pairs(root: str | Path) -> list[Pair]:
    """Every pair under `root`, sorted by key; keys never collide (a clash falls back to the
    left file's own relative path)."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: not a folder")
    found: list[tuple[Path, Path, PurePosixPath]] = []
    for folder in sorted([root, *[p for p in root.rglob("*") if p.is_dir()]]):
        found += pairs_in_folder(root, folder)
    pairs, taken = [], set()
    for left, right, key in found:
        text = key.as_posix()
        if text in taken:
            text = left.relative_to(root).with_suffix("").as_posix()
        taken.add(text)
        pairs.append(Pair(left, right, text))
    return sorted(pairs, key=lambda p: p.key)


def pairs_in_folder(root: Path, folder: Path) -> list[tuple[Path, Path, PurePosixPath]]:
    """Pairs whose left image lives directly in `folder` (or in its left-view subfolder)."""
    relative = PurePosixPath(folder.relative_to(root).as_posix())
    found = []
    for left_name, right_name in FOLDER_PAIRS:
        left_dir, right_dir = folder / left_name, folder / right_name
        if left_dir.is_dir() and right_dir.is_dir():
            for left in sorted(p for p in left_dir.iterdir() if is_image(p)):
                right = matching_file(right_dir, left.stem)
                if right:
                    found.append((left, right, relative / left.stem))
    im0 = matching_file(folder, "im0")
    im1 = matching_file(folder, "im1")
    if im0 and im1:  # Middlebury scene folder
        found.append((im0, im1, relative / "disp0"))
    for left in sorted(p for p in folder.iterdir() if is_image(p) and p.stem.endswith("_left")):
        stem = left.stem[: -len("_left")]
        right = matching_file(folder, stem + "_right")
        if right:
            found.append((left, right, relative / stem))
    for photo in sorted(p for p in folder.iterdir() if p.is_file() and is_stereo_photo(p)):
        found.append((photo, photo, relative / photo.stem))
    return found


def matching_file(folder: Path, stem: str) -> Path | None:
    """The image in `folder` named `stem` with any image suffix (PNG preferred)."""
    candidates = sorted((p for p in folder.glob(stem + ".*") if is_image(p)),
                        key=lambda p: (p.suffix.lower() != ".png", p.name))
    return candidates[0] if candidates else None


def find_frames(root: str | Path) -> list[Pair]:
    """Every image under `root` as one frame holding both views (its Pair names the frame
    as left and right), keyed by its relative path without suffix, sorted by key; an image
    whose key another already took (a.png beside a.jpg) keeps its suffix in the key."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: not a folder")
    frames, taken = [], set()
    for path in sorted(p for p in root.rglob("*") if is_image(p)):
        key = path.relative_to(root).with_suffix("").as_posix()
        if key in taken:
            key = path.relative_to(root).as_posix()
        taken.add(key)
        frames.append(Pair(path, path, key))
    return sorted(frames, key=lambda p: p.key)
