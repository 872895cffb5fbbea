"""ROS images as arrays and back: `sensor_msgs/Image` (its encodings, row step and byte
order) and `sensor_msgs/CompressedImage` (JPEG, PNG) to the (H, W, 3) float32 RGB views the
methods run on, decoded as `stereo_cli.io.files` decodes image files; and float32 maps to the
fields of a 32FC1 Image, as depth_image_proc and stereo_image_proc write them."""
from __future__ import annotations

import cv2
import numpy as np

from stereo_cli.errors import InputError
from stereo_cli.io.files import to_rgb_float, view_pixels

# encoding -> (numpy type, channels, channel order): the order is what to_rgb_float takes
# ('bgr' for OpenCV's order, 'rgb', or 'grey'); cv_bridge reads 8UC3 as BGR, as OpenCV does.
PLAIN_ENCODINGS = {
    "mono8": (np.uint8, 1, "grey"), "8UC1": (np.uint8, 1, "grey"),
    "mono16": (np.uint16, 1, "grey"), "16UC1": (np.uint16, 1, "grey"),
    "bgr8": (np.uint8, 3, "bgr"), "8UC3": (np.uint8, 3, "bgr"),
    "rgb8": (np.uint8, 3, "rgb"), "bgra8": (np.uint8, 4, "bgr"),
    "rgba8": (np.uint8, 4, "rgb"),
}
# The 8-bit Bayer mosaics, named by their top-left 2x2 tile, as OpenCV names them too.
BAYER_ENCODINGS = {
    "bayer_rggb8": cv2.COLOR_BayerRGGB2RGB, "bayer_bggr8": cv2.COLOR_BayerBGGR2RGB,
    "bayer_gbrg8": cv2.COLOR_BayerGBRG2RGB, "bayer_grbg8": cv2.COLOR_BayerGRBG2RGB,
}
ENCODINGS = (*PLAIN_ENCODINGS, *BAYER_ENCODINGS)


def pixel_rows(data, height: int, width: int, step: int, dtype, channels: int,
               big_endian: bool = False) -> np.ndarray:
    """The (H, W[, C]) array of an Image's `data`: `height` rows of `step` bytes, each
    holding `width` * `channels` values of `dtype` (in big-endian order where the message
    says so), any padding after them dropped."""
    item = np.dtype(dtype).newbyteorder(">" if big_endian else "<")
    row_bytes = width * channels * item.itemsize
    buffer = np.frombuffer(memoryview(data), np.uint8)
    if step < row_bytes or buffer.size < step * (height - 1) + row_bytes:
        raise InputError(f"an image message of {width}x{height} holds {buffer.size} bytes "
                         f"with a row step of {step}: it is cut short")
    if buffer.size < step * height:  # the last row may stop at its pixels
        buffer = np.concatenate([buffer, np.zeros(step * height - buffer.size, np.uint8)])
    rows = buffer[:step * height].reshape(height, step)[:, :row_bytes]
    values = np.ascontiguousarray(rows).view(item).astype(np.dtype(dtype))
    return values.reshape(height, width, channels) if channels > 1 else \
        values.reshape(height, width)


def image_view(encoding: str, height: int, width: int, step: int, data,
               big_endian: bool = False) -> np.ndarray:
    """A `sensor_msgs/Image`'s pixels as (H, W, 3) float32 RGB 0..255 (16-bit values / 257,
    as image files are read); InputError for an encoding this tool does not read."""
    if encoding in BAYER_ENCODINGS:
        mosaic = pixel_rows(data, height, width, step, np.uint8, 1)
        return cv2.cvtColor(mosaic, BAYER_ENCODINGS[encoding]).astype(np.float32)
    if encoding not in PLAIN_ENCODINGS:
        raise InputError(f"image encoding {encoding!r} is not one this tool reads "
                         f"({', '.join(ENCODINGS)})")
    dtype, channels, order = PLAIN_ENCODINGS[encoding]
    pixels = pixel_rows(data, height, width, step, dtype, channels, big_endian)
    return to_rgb_float(pixels, bgr=order == "bgr")


def compressed_view(format_text: str, data) -> np.ndarray:
    """A `sensor_msgs/CompressedImage` (image_transport's "jpeg", "png", or "rgb8; jpeg
    compressed bgr8" and the like) as (H, W, 3) float32 RGB 0..255; InputError for another
    codec (compressedDepth, theora) or bytes that do not decode."""
    codec = format_text.lower()
    if "compresseddepth" in codec or not any(name in codec for name in ("jpeg", "jpg", "png")):
        raise InputError(f"compressed image format {format_text!r} is not one this tool reads "
                         "(JPEG or PNG)")
    pixels = cv2.imdecode(np.frombuffer(memoryview(data), np.uint8), cv2.IMREAD_UNCHANGED)
    if pixels is None:
        raise InputError(f"a compressed image ({format_text!r}) does not decode")
    return to_rgb_float(pixels, bgr=True)  # OpenCV decodes colour as BGR


def float_image_fields(values: np.ndarray) -> dict:
    """The fields of a 32FC1 `sensor_msgs/Image` (little-endian) holding `values` (H, W)."""
    values = np.ascontiguousarray(values, dtype="<f4")
    height, width = values.shape
    return {"height": height, "width": width, "encoding": "32FC1", "is_bigendian": 0,
            "step": 4 * width, "data": values.view(np.uint8).reshape(-1)}


def rgb_image_fields(view: np.ndarray) -> dict:
    """The fields of an rgb8 `sensor_msgs/Image` of a view (H, W, 3) RGB: float32 0..255,
    or its uint8 view_pixels."""
    pixels = view_pixels(view)
    height, width = pixels.shape[:2]
    return {"height": height, "width": width, "encoding": "rgb8", "is_bigendian": 0,
            "step": 3 * width, "data": np.ascontiguousarray(pixels).reshape(-1)}
