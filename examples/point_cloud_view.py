"""Render a point cloud written by `stereo-disp --points` to a PNG, seen from another angle.

    python examples/point_cloud_view.py desk.ply docs/desk_points.png [--yaw 30] [--pitch 15]

A pinhole camera turned by --yaw (degrees, about the vertical axis) and --pitch (about the
horizontal one) around the cloud's median point looks at it from 1.6 times its median depth; each point is drawn as a
2x2-pixel splat, nearest first (a z-buffer).  numpy and OpenCV, and the installed package's
PLY layout.
"""
from __future__ import annotations

import argparse

import cv2
import numpy as np

from stereo_cli.cameras.calibration import PLY_VERTEX


def read_ply(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 3) float32, colours (N, 3) uint8) of a binary PLY as stereo-disp writes it."""
    with open(path, "rb") as handle:
        data = handle.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    count = next(int(line.split()[2]) for line in data[:end].decode().splitlines()
                 if line.startswith("element vertex"))
    body = np.frombuffer(data, dtype=PLY_VERTEX, count=count, offset=end)
    return body["xyz"], body["rgb"]


def rotation(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    about_y = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    about_x = np.array([[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)],
                        [0, np.sin(pitch), np.cos(pitch)]])
    return about_x @ about_y


def render(points: np.ndarray, colours: np.ndarray, yaw_deg: float, pitch_deg: float,
           size: tuple[int, int] = (480, 640)) -> np.ndarray:
    """(H, W, 3) uint8 RGB view of the cloud from a camera turned about its median point."""
    centre = np.median(points, axis=0)
    distance = float(np.median(points[:, 2]))
    seen = (points - centre) @ rotation(yaw_deg, pitch_deg).T + [0, 0, 1.6 * distance]
    height, width = size
    focal = 1.0 * width
    front = seen[:, 2] > 0.05
    seen, colours = seen[front], colours[front]
    u = np.round(focal * seen[:, 0] / seen[:, 2] + width / 2).astype(int)
    v = np.round(focal * seen[:, 1] / seen[:, 2] + height / 2).astype(int)
    image = np.full((height, width, 3), 40, np.uint8)
    depth = np.full((height, width), np.inf)
    order = np.argsort(-seen[:, 2])  # far first: near points overwrite them
    for du in (0, 1):
        for dv in (0, 1):
            uu, vv = u[order] + du, v[order] + dv
            inside = (uu >= 0) & (uu < width) & (vv >= 0) & (vv < height)
            z = seen[order, 2][inside]
            closer = z < depth[vv[inside], uu[inside]]
            rows, cols = vv[inside][closer], uu[inside][closer]
            depth[rows, cols] = z[closer]
            image[rows, cols] = colours[order][inside][closer]
    return image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("ply")
    parser.add_argument("png")
    parser.add_argument("--yaw", type=float, default=35.0)
    parser.add_argument("--pitch", type=float, default=-20.0)
    args = parser.parse_args()
    points, colours = read_ply(args.ply)
    cv2.imwrite(args.png, cv2.cvtColor(render(points, colours, args.yaw, args.pitch),
                                       cv2.COLOR_RGB2BGR))


if __name__ == "__main__":
    main()
