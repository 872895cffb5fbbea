"""A raw stereo rig (before rectification), read from the files calibration tools write.

Formats, told from the content (and, for the two-file layouts, the names beside):
- OpenCV `cv2.FileStorage` YAML / XML / JSON with K1 D1 K2 D2 R T as `cv2.stereoCalibrate`
  returns them (M1 / M2 for K1 / K2, as OpenCV's samples write; their `intrinsics.yml` and
  `extrinsics.yml` pair is read as one).
- ROS `camera_info` YAML, one file per camera (`left.yaml` and `right.yaml`, as
  `camera_calibration` saves them): camera_matrix, distortion_coefficients,
  rectification_matrix, projection_matrix.
- KITTI raw `calib_cam_to_cam.txt`: K_02 D_02 R_rect_02 P_rect_02 S_02 S_rect_02, and 03.
ROS and KITTI already chose the rectification (R and P per camera); OpenCV's is computed by
`cv2.stereoRectify` (stereo_cli.cameras.rectify).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereo_cli.cameras.calibration import CalibrationError, calibration_text, kitti_matrices
from stereo_cli.cameras.file_storage import (opened_storage, storage_image_size, storage_matrix,
                                             storage_vector)


@dataclass(frozen=True)
class Rectification:
    """What turns each raw camera into its rectified one: rotations R (3x3, raw -> rectified
    frame) and rectified projections P (3x4, px), and the rectified images' (width, height)."""
    left_rotation: np.ndarray
    right_rotation: np.ndarray
    left_projection: np.ndarray
    right_projection: np.ndarray
    size: tuple[int, int]


@dataclass(frozen=True)
class RawRig:
    """Each camera's intrinsics K (3x3, px) and distortion D (OpenCV's order: k1 k2 p1 p2
    [k3 ...]); then either the right camera's pose from the left (x_right = R x_left + T;
    T in the unit that depth is to come out in, metres) for cv2.stereoRectify, or the
    `rectification` the calibration tool already chose.  `image_size`: the raw frames'
    (width, height), where the file says."""
    left_intrinsics: np.ndarray
    left_distortion: np.ndarray
    right_intrinsics: np.ndarray
    right_distortion: np.ndarray
    rotation: np.ndarray | None = None
    translation: np.ndarray | None = None
    rectification: Rectification | None = None
    image_size: tuple[int, int] | None = None
    source: str = "explicit"

    def check_size(self, width: int, height: int) -> None:
        """CalibrationError when the file states a frame size other than (width, height)."""
        if self.image_size is not None and tuple(self.image_size) != (width, height):
            w, h = self.image_size
            raise CalibrationError(f"calibration ({self.source}) is for {w}x{h} frames, these "
                                   f"are {width}x{height}")


NOT_A_RIG = ("not a raw stereo calibration this tool reads (OpenCV FileStorage with K1 D1 K2 "
             "D2 R T, ROS camera_info left.yaml + right.yaml, KITTI calib_cam_to_cam.txt); a "
             "rectified pair's calibration goes to --calib")


def read_rig(path) -> RawRig:
    """The raw rig in `path`: a calibration file, or a folder holding one (left.yaml +
    right.yaml, intrinsics.yml + extrinsics.yml, calib_cam_to_cam.txt, or one OpenCV file);
    CalibrationError when none is found or it is impossible."""
    path = Path(path)
    if path.is_dir():
        return read_rig_folder(path)
    text = calibration_text(path)
    try:
        found = read_kitti_raw(text) or read_storage_rig(path)
    except CalibrationError as error:
        raise CalibrationError(f"{path}: {error}") from None
    if found is None:
        raise CalibrationError(f"{path}: {NOT_A_RIG}")
    return found


def read_rig_folder(folder: Path) -> RawRig:
    """The rig of a folder: ROS's left.yaml/right.yaml, OpenCV's intrinsics.yml, KITTI's
    calib_cam_to_cam.txt, else its only calibration-looking file."""
    for name in ("left.yaml", "intrinsics.yml", "intrinsics.yaml", "calib_cam_to_cam.txt"):
        if (folder / name).is_file():
            return read_rig(folder / name)
    candidates = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in
                        (".yml", ".yaml", ".xml", ".json", ".txt"))
    if len(candidates) == 1:
        return read_rig(candidates[0])
    raise CalibrationError(f"{folder}: no left.yaml + right.yaml, intrinsics.yml, "
                           "calib_cam_to_cam.txt or single calibration file in it")


def read_kitti_raw(text: str) -> RawRig | None:
    """KITTI raw calib_cam_to_cam.txt: the colour cameras 02 (left) and 03 (right)."""
    values = kitti_matrices(text)
    names = [f"{kind}_{camera}" for camera in ("02", "03")
             for kind in ("K", "D", "R_rect", "P_rect", "S_rect")]
    if not all(name in values for name in names):
        return None
    sizes = {"K": 9, "D": 5, "R_rect": 9, "P_rect": 12, "S_rect": 2}
    for name in names:
        if values[name].size != sizes[name.rsplit("_", 1)[0]]:
            raise CalibrationError(f"KITTI calibration: {name} needs "
                                   f"{sizes[name.rsplit('_', 1)[0]]} values")
    rectified_size = tuple(int(round(v)) for v in values["S_rect_02"])
    raw_size = tuple(int(round(v)) for v in values["S_02"]) if "S_02" in values and \
        values["S_02"].size == 2 else None
    return RawRig(
        values["K_02"].reshape(3, 3), values["D_02"], values["K_03"].reshape(3, 3),
        values["D_03"],
        rectification=Rectification(values["R_rect_02"].reshape(3, 3),
                                    values["R_rect_03"].reshape(3, 3),
                                    values["P_rect_02"].reshape(3, 4),
                                    values["P_rect_03"].reshape(3, 4), rectified_size),
        image_size=raw_size, source="KITTI raw")


def read_storage_rig(path: Path) -> RawRig | None:
    """An OpenCV stereoCalibrate file (its R/T or K/D half may lie beside it, as OpenCV's
    samples' extrinsics.yml / intrinsics.yml), or one ROS camera_info file and its partner."""
    with opened_storage(path) as storage:
        if storage is None:
            return None
        if not storage.getNode("camera_matrix").empty():
            return read_ros_pair(path)
        intrinsics = opencv_intrinsics(storage)
        pose = opencv_pose(storage)
        size = storage_image_size(storage)
    if intrinsics is None and pose is None:
        return None
    if intrinsics is None:
        intrinsics, other_size = partner_part(path, "intrinsics", opencv_intrinsics)
        size = size or other_size
    if pose is None:
        pose, other_size = partner_part(path, "extrinsics", opencv_pose)
        size = size or other_size
    return RawRig(*intrinsics, *pose, image_size=size, source="OpenCV")


def opencv_intrinsics(storage) -> tuple | None:
    """(K1, D1, K2, D2) under stereoCalibrate's names, or OpenCV's samples' M1 / M2."""
    found = []
    for camera in ("1", "2"):
        matrix = storage_matrix(storage, f"K{camera}", (3, 3))
        if matrix is None:
            matrix = storage_matrix(storage, f"M{camera}", (3, 3))
        distortion = storage_vector(storage, f"D{camera}")
        if matrix is None or distortion is None:
            return None
        found += [matrix, distortion]
    return tuple(found)


def opencv_pose(storage) -> tuple | None:
    """(R, T) of the right camera from the left, as stereoCalibrate returns them."""
    rotation = storage_matrix(storage, "R", (3, 3))
    translation = storage_matrix(storage, "T", (3,))
    return None if rotation is None or translation is None else (rotation, translation)


def partner_part(path: Path, part: str, read) -> tuple:
    """(what `read` finds, image size) in the `part`.yml (or .yaml/.xml/.json) beside `path`."""
    for suffix in (path.suffix, ".yml", ".yaml", ".xml", ".json"):
        partner = path.with_name(part + suffix)
        if partner != path and partner.is_file():
            with opened_storage(partner) as storage:
                found = read(storage) if storage is not None else None
                if found is not None:
                    return found, storage_image_size(storage)
    needs = "K1 D1 K2 D2" if part == "intrinsics" else "R T"
    raise CalibrationError(f"OpenCV calibration: no {needs} here, nor in {part}.yml beside it")


def read_ros_pair(path: Path) -> RawRig:
    """Two ROS camera_info files: `path` and its partner (left <-> right in the name)."""
    name = path.name
    if "left" in name:
        left, right = path, path.with_name(name.replace("left", "right"))
    elif "right" in name:
        left, right = path.with_name(name.replace("right", "left")), path
    else:
        raise CalibrationError("a ROS camera_info file describes one camera: name the pair "
                               "left.yaml and right.yaml (or give their folder)")
    if not left.is_file() or not right.is_file():
        raise CalibrationError(f"ROS camera_info: {left.name} and {right.name} go together, "
                               f"{(right if left.is_file() else left).name} is missing")
    (k1, d1, r1, p1, size1), (k2, d2, r2, p2, size2) = ros_camera(left), ros_camera(right)
    if size1 != size2:
        raise CalibrationError(f"ROS camera_info: {left.name} and {right.name} differ in "
                               "image size")
    return RawRig(k1, d1, k2, d2, rectification=Rectification(r1, r2, p1, p2, size1),
                  image_size=size1, source="ROS camera_info")


def ros_camera(path: Path) -> tuple:
    """(K, D, R, P, (width, height)) of one ROS camera_info file."""
    with opened_storage(path) as storage:
        if storage is None:
            raise CalibrationError(f"ROS camera_info: {path.name} is not readable YAML")
        parts = (storage_matrix(storage, "camera_matrix", (3, 3)),
                 storage_vector(storage, "distortion_coefficients"),
                 storage_matrix(storage, "rectification_matrix", (3, 3)),
                 storage_matrix(storage, "projection_matrix", (3, 4)))
        size = storage_image_size(storage)
    names = ("camera_matrix", "distortion_coefficients", "rectification_matrix",
             "projection_matrix")
    missing = [name for name, part in zip(names, parts) if part is None]
    if missing:
        raise CalibrationError(f"ROS camera_info: {path.name} lacks {', '.join(missing)}")
    if size is None:
        raise CalibrationError(f"ROS camera_info: {path.name} lacks image_width/image_height")
    return (*parts, size)
