"""Reading matrices and image sizes out of the YAML, XML and JSON files that OpenCV's
`cv2.FileStorage` reads: OpenCV's own `opencv-matrix` nodes, plain (nested) number lists, and
ROS camera_info's `{rows, cols, data}` maps."""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np


@contextmanager
def opened_storage(path: Path) -> Iterator[object | None]:
    """The cv2.FileStorage of `path` for reading, or None when OpenCV cannot parse it."""
    import cv2

    try:
        # Equivalent mutant: FILE_STORAGE_READ is 0, which None also means.
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)  # pragma: no mutate
    except (cv2.error, SystemError):  # SystemError: a name whose suffix OpenCV reads by none
        yield None
        return
    try:
        yield storage if storage.isOpened() else None
    finally:
        storage.release()


def node_numbers(node) -> list[float] | None:
    """Every number of a FileStorage node, in order: a number, a (nested) sequence of them, an
    opencv-matrix, or a ROS {rows, cols, data} map; None for anything else."""
    if node.isSeq():  # before empty(), which an empty sequence is too
        numbers: list[float] = []
        for index in range(node.size()):
            inner = node_numbers(node.at(index))
            if inner is None:
                return None
            numbers += inner
        return numbers
    if node.empty():
        return None
    if node.isReal() or node.isInt():
        return [node.real()]
    if node.isMap():
        data = node.getNode("data")
        if (data.isSeq() or not data.empty()) and node.getNode("type_id").empty():
            return node_numbers(data)  # ROS camera_info
        matrix = node.mat()
        return None if matrix is None else [float(v) for v in matrix.ravel()]
    return None


def storage_matrix(storage, name: str, shape: tuple[int, ...]) -> np.ndarray | None:
    """The node `name` as a float64 array of `shape`; None when it is absent or holds a
    different number of values."""
    numbers = node_numbers(storage.getNode(name))
    if numbers is None or len(numbers) != int(np.prod(shape)):
        return None
    return np.array(numbers, dtype=np.float64).reshape(shape)


def storage_vector(storage, name: str) -> np.ndarray | None:
    """The node `name`'s numbers as a flat float64 array (any length), or None."""
    numbers = node_numbers(storage.getNode(name))
    return None if numbers is None else np.array(numbers, dtype=np.float64)


def storage_image_size(storage) -> tuple[int, int] | None:
    """(width, height) from imageSize / image_size ([w, h]) or image_width + image_height."""
    size = None
    for name in ("imageSize", "image_size"):
        found = storage_vector(storage, name)
        if found is not None and found.size == 2:
            size = (int(found[0]), int(found[1]))
    width, height = storage.getNode("image_width"), storage.getNode("image_height")
    if not width.empty() and not height.empty():
        size = (int(width.real()), int(height.real()))
    return size
