"""A second set of real pairs without ground truth, for the selection rules' photometric
proxy beside the OAK-D pairs: OpenCV's own stereo-calibration views (a person holding a
chessboard in an office, 13 raw pairs at 640x480, grey), from Debian's `opencv-doc` package
(examples/data, listed in its stereo_calib.xml), calibrated by our `calibrate` (a 9x6
chessboard) and rectified by our Rectifier.

    python -m bench.board_pairs [--deb FILE] [--out runs/boards]

The board itself, held close, lies at 100-200 px of disparity and its squares repeat: every
method mismatches most of it, so most of it fails the proxy's left-right check, and the
proxy measures the rest of the office scene (docs/experiments.md, the seventeenth A/B).

Without --deb it fetches the package with `apt-get download` (Debian's registry), so the
pairs can be made again on any machine; the package's copyright file goes beside them.  No
choice has seen these pairs before the seventeenth surface A/B (docs/experiments.md); no
model is trained on them.
"""
from __future__ import annotations

import argparse
import subprocess
import tempfile
from pathlib import Path
from xml.etree import ElementTree

import cv2
import numpy as np

from bench.variants import BOARD_PAIRS
from stereo_cli.cameras.boards import Board
from stereo_cli.cameras.rectify import Rectifier
from stereo_cli.cameras.rig_calibration import calibrate

PACKAGE = "opencv-doc"
EXAMPLES = Path("usr/share/doc/opencv-doc/examples/data")
COPYRIGHT = Path("usr/share/doc/opencv-doc/copyright")
BOARD = Board(cols=9, rows=6)  # the sample's chessboard: 9x6 inner corners


def listed_views(examples: Path) -> list[tuple[str, Path, Path]]:
    """(name, left file, right file) of each pair stereo_calib.xml lists, in its order (the
    list alternates left, right)."""
    listed = ElementTree.parse(examples / "stereo_calib.xml").find("imagelist")
    names = [] if listed is None else [name.strip('"') for name in (listed.text or "").split()]
    if not names or len(names) % 2:
        raise SystemExit(f"{examples / 'stereo_calib.xml'}: no list of left, right pairs")
    return [(Path(left).stem.removeprefix("left"), examples / left, examples / right)
            for left, right in zip(names[::2], names[1::2])]


def rectified_pairs(views: list[tuple[str, np.ndarray, np.ndarray]]
                    ) -> tuple[list[tuple[str, np.ndarray, np.ndarray]], object]:
    """([(name, rectified left, rectified right) grey uint8], the report) of raw board
    views (name, left, right) grey uint8: the rig calibrated from all of them, each pair
    rectified by it (pixels no raw pixel reaches are 0)."""
    rig, report = calibrate(views, BOARD)
    rectifier = Rectifier(rig)
    pairs = []
    for name, left, right in views:  # the grey views as they are (remap is per channel)
        rectified = rectifier.rectify(left.astype(np.float32), right.astype(np.float32))
        pairs.append((name, *(np.clip(np.rint(view), 0, 255).astype(np.uint8)
                              for view in rectified)))
    return pairs, report


def write_pairs(pairs, out: Path) -> None:
    """boardNAME_left.png / _right.png in `out` (the layout stereo_cli.runs.pairs finds)."""
    out.mkdir(parents=True, exist_ok=True)
    for name, left, right in pairs:
        for side, view in (("left", left), ("right", right)):
            if not cv2.imwrite(str(out / f"board{name}_{side}.png"), view):
                raise SystemExit(f"{out}: cannot write board{name}_{side}.png")


def unpacked(deb: Path | None, folder: Path) -> Path:
    """The package's files unpacked under `folder` (fetched into it first without `deb`)."""
    if deb is None:
        run_in(folder, ["apt-get", "download", PACKAGE])
        deb = next(folder.glob(f"{PACKAGE}_*.deb"))
    run_in(folder, ["dpkg-deb", "-x", str(deb.resolve()), "root"])
    return folder / "root"


def run_in(folder: Path, command: list[str]) -> None:
    """`command` run in `folder`; where it fails, its error in one line and exit."""
    done = subprocess.run(command, cwd=folder, capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"{command[0]}: {done.stderr.strip() or 'failed'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--deb", type=Path, help="opencv-doc's .deb (default: fetch it)")
    parser.add_argument("--out", type=Path, default=BOARD_PAIRS)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        root = unpacked(args.deb, Path(folder))
        views = [(name, cv2.imread(str(left), cv2.IMREAD_GRAYSCALE),
                  cv2.imread(str(right), cv2.IMREAD_GRAYSCALE))
                 for name, left, right in listed_views(root / EXAMPLES)]
        pairs, report = rectified_pairs(views)
        write_pairs(pairs, args.out)
        (args.out / "copyright").write_bytes((root / COPYRIGHT).read_bytes())
    print(f"{len(pairs)} rectified pairs -> {args.out} (rms reprojection "
          f"{report.rms_px:.3f} px)")


if __name__ == "__main__":
    main()
