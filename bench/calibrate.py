"""Board detection speed of `stereo-disp calibrate`: pairs per second at 640x480.

    python -m bench.calibrate [--views 24] [--rounds 3]

The views are rendered boards (tests/board_scenes.py: a 9x6 chessboard and a 10x7 ChArUco
board seen by a known rig, blurred and noisy); each row times finding the board in both
images of every view (BoardFinder, as the command runs it), best of --rounds after one
warm-up, and then the
whole calibration (detection and solving) over the same views.
"""
from __future__ import annotations

import argparse

import cv2

from bench.roofline import best_time
from stereo_cli.cameras.boards import Board, BoardFinder
from stereo_cli.cameras.rig_calibration import calibrate
from tests.board_scenes import SQUARE_M, charuco_texture, stereo_views


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--views", type=int, default=24)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    boards = {
        "chessboard 9x6": (Board(9, 6, SQUARE_M), None),
        "ChArUco 10x7": (Board(10, 7, SQUARE_M, dictionary="DICT_4X4_50",
                               marker=0.7 * SQUARE_M),
                         charuco_texture((10, 7), cv2.aruco.DICT_4X4_50, 0.7 * SQUARE_M)),
    }
    print(f"{args.views} rendered views at 640x480, {cv2.getNumThreads()} OpenCV threads, "
          f"best of {args.rounds}")
    print("| board | detection, pairs/s | calibration (detection + solving), s |")
    print("|---|---|---|")
    for name, (board, texture) in boards.items():
        views = stereo_views(args.views, texture=texture)
        finder = BoardFinder(board)
        detect = best_time(lambda: [finder.find(v) for pair in views for v in pair],
                              args.rounds)
        named = [(f"v{i}", left, right) for i, (left, right) in enumerate(views)]
        whole = best_time(lambda: calibrate(named, board), args.rounds)
        print(f"| {name} | {len(views) / detect:.1f} | {whole:.2f} |")


if __name__ == "__main__":
    main()
