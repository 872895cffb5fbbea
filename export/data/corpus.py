"""The image corpus for training: photos, object cut-outs and material textures from Debian's
packages, fetched and extracted reproducibly.

    python -m export.data.corpus DIR [--max-side 1024]

DIR gets `photos/` (wallpaper photographs and artwork, JPEG), `objects/` (cut-outs with their
own alpha silhouettes, RGBA PNG), `textures/` (walls, metal, wood, stone; JPEG), `licences/`
(each package's copyright file) and `corpus.json` (package versions and file counts).  The
.deb files are kept under DIR/debs, so a second run downloads nothing and gives the same
files.  Needs `apt-get` and `dpkg-deb` (run `apt-get update` once first); no root.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import cv2
import numpy as np

# package -> the role of its images in the corpus
PACKAGES = {
    "gnome-backgrounds": "photos",
    "mate-backgrounds": "photos",
    "plasma-workspace-wallpapers": "photos",
    "lomiri-wallpapers-16.04": "photos",
    "lomiri-wallpapers-20.04": "photos",
    "ukui-wallpapers": "photos",
    "tuxpaint-stamps-default": "objects",
    "openarena-081-textures": "textures",
}
RASTER_SUFFIXES = {".jpg", ".jpeg", ".png", ".webp"}
ROLES = ("photos", "objects", "textures")


class CorpusError(Exception):
    """A tool or package the corpus needs is missing."""


def run(command: list[str], cwd: Path | None = None) -> str:
    """Run a command; CorpusError with its last line of stderr when it fails."""
    if shutil.which(command[0]) is None:
        raise CorpusError(f"{command[0]} not found: the corpus is built from Debian packages "
                          "(apt-get and dpkg-deb)")
    done = subprocess.run(command, cwd=cwd, capture_output=True, text=True)
    if done.returncode:
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise CorpusError(f"{' '.join(command)} failed: {last} (run 'apt-get update' first?)")
    return done.stdout


def fetch_package(name: str, debs: Path) -> Path:
    """The package's .deb in `debs`, downloaded with apt-get when not already there."""
    debs.mkdir(parents=True, exist_ok=True)
    found = sorted(debs.glob(f"{name}_*.deb"))
    if not found:
        run(["apt-get", "download", name], cwd=debs)
        found = sorted(debs.glob(f"{name}_*.deb"))
    if not found:
        raise CorpusError(f"apt-get download {name} left no .deb in {debs}")
    return found[-1]


def fit_within(image: np.ndarray, max_side: int) -> np.ndarray:
    """Shrink (area-averaged) so that neither side exceeds max_side; never enlarge."""
    scale = max_side / max(image.shape[:2])
    if scale >= 1.0:
        return image
    size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def has_alpha_silhouette(image: np.ndarray) -> bool:
    """An RGBA image with both transparent and opaque pixels (a cut-out, not a rectangle)."""
    if image.ndim != 3 or image.shape[2] != 4:
        return False
    opaque = image[:, :, 3] > 127
    return 0.02 < opaque.mean() < 0.98


def package_images(role: str, root: Path) -> list[tuple[str, bytes]]:
    """(name, encoded image) of the files of one extracted package that serve `role`."""
    files = sorted(p for p in root.rglob("*") if p.is_file())
    if role == "textures":
        found = []
        for pk3 in (p for p in files if p.suffix == ".pk3"):
            with zipfile.ZipFile(pk3) as archive:
                for entry in sorted(archive.namelist()):
                    if Path(entry).suffix.lower() in {".jpg", ".jpeg"}:
                        found.append((entry, archive.read(entry)))
        return found
    rasters = [p for p in files if p.suffix.lower() in RASTER_SUFFIXES
               and "screenshot" not in p.name and "/doc/" not in p.as_posix()]
    if role == "photos":
        rasters = largest_per_folder(rasters)
    return [(p.relative_to(root).as_posix(), p.read_bytes()) for p in rasters]


def largest_per_folder(paths: list[Path]) -> list[Path]:
    """Wallpaper packages keep one picture at several resolutions in a folder of their own
    (contents/images/WxH.png): keep the largest file of each such folder."""
    chosen: dict[Path, Path] = {}
    singles = []
    for path in paths:
        if path.parent.name == "images":
            best = chosen.get(path.parent)
            if best is None or path.stat().st_size > best.stat().st_size:
                chosen[path.parent] = path
        else:
            singles.append(path)
    return sorted(singles + list(chosen.values()))


def store(role: str, package: str, name: str, data: bytes, out: Path, max_side: int) -> bool:
    """Decode, shrink and write one image of the corpus; False when it is not usable."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 3 or min(image.shape[:2]) < 32:
        return False
    if image.dtype != np.uint8:
        image = (image / 257).astype(np.uint8)
    stem = f"{package}__{Path(name).with_suffix('').as_posix().replace('/', '_')}"
    image = fit_within(image, max_side)
    if role == "objects":
        if not has_alpha_silhouette(image):
            return False
        return cv2.imwrite(str(out / f"{stem}.png"), image)
    return cv2.imwrite(str(out / f"{stem}.jpg"), image[:, :, :3], [cv2.IMWRITE_JPEG_QUALITY, 92])


def build_corpus(folder: str | Path, max_side: int = 1024,
                 packages: dict[str, str] = PACKAGES) -> dict:
    """Fetch, extract and write the corpus under `folder`; returns what corpus.json holds."""
    folder = Path(folder)
    for role in ROLES:
        (folder / role).mkdir(parents=True, exist_ok=True)
    (folder / "licences").mkdir(parents=True, exist_ok=True)
    record = {"max_side": max_side, "packages": {}}
    for package, role in packages.items():
        deb = fetch_package(package, folder / "debs")
        version = run(["dpkg-deb", "-f", str(deb), "Version"]).strip()
        with tempfile.TemporaryDirectory() as temporary:
            root = Path(temporary)
            run(["dpkg-deb", "-x", str(deb), str(root)])
            for licence in root.glob(f"usr/share/doc/{package}/copyright"):
                shutil.copyfile(licence, folder / "licences" / f"{package}.copyright")
            written = sum(store(role, package, name, data, folder / role, max_side)
                          for name, data in package_images(role, root))
        record["packages"][package] = {"version": version, "role": role, "images": written}
        print(f"{package} {version}: {written} {role}", flush=True)
    record["counts"] = {role: len(list((folder / role).iterdir())) for role in ROLES}
    (folder / "corpus.json").write_text(json.dumps(record, indent=2) + "\n")
    return record


def corpus_files(folder: str | Path, role: str) -> list[Path]:
    """The corpus's files of one role, sorted (empty when the folder has none)."""
    return sorted((Path(folder) / role).glob("*.*"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder", help="where the corpus goes (e.g. runs/corpus)")
    parser.add_argument("--max-side", type=int, default=1024,
                        help="images are shrunk to at most this many pixels a side")
    args = parser.parse_args(argv)
    try:
        record = build_corpus(args.folder, args.max_side)
    except CorpusError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(json.dumps(record["counts"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
