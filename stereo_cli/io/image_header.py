"""The size an image file claims in its header, read before decoding it.

A decoder allocates the pixels its header claims before it finds the data missing: a JPEG of
a few kilobytes that claims 30000x30000 pixels made OpenCV take 23 GB.  `claimed_size` reads
the width and height of PNG, JPEG, BMP, PNM (PBM/PGM/PPM) and TIFF headers from the first
bytes, so that `stereo_cli.io.files` can refuse a claim above its limit first.
"""
from __future__ import annotations

import struct

# JPEG start-of-frame markers (baseline, progressive, lossless...; not DHT C4, JPG C8, DAC CC)
JPEG_FRAME_MARKERS = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE,
                      0xCF}
TIFF_WIDTH, TIFF_HEIGHT = 256, 257
TIFF_SHORT, TIFF_LONG = 3, 4


def claimed_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) as the header of `data` states it; None for a format not read here
    or a header too damaged to state one (the decoder then decides)."""
    try:
        if data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR":
            return struct.unpack(">II", data[16:24])
        if data[:2] == b"\xff\xd8":
            return jpeg_size(data)
        if data[:2] == b"BM":
            width, height = struct.unpack("<ii", data[18:26])
            return abs(width), abs(height)  # negative height: rows stored top-down
        if data[:1] == b"P" and data[1:2] in b"123456" and len(data) > 2:
            return pnm_size(data)
        if data[:4] in (b"II*\x00", b"MM\x00*"):
            return tiff_size(data)
    except (struct.error, ValueError, IndexError):
        return None
    return None


def jpeg_size(data: bytes) -> tuple[int, int] | None:
    """Walk the marker segments after SOI to the first start-of-frame: height, width."""
    offset = 2
    while offset + 4 <= len(data):
        if data[offset] != 0xFF:
            return None
        marker = data[offset + 1]
        if marker == 0xFF:  # fill byte
            offset += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # standalone markers carry no length
            offset += 2
            continue
        (length,) = struct.unpack(">H", data[offset + 2:offset + 4])
        if marker in JPEG_FRAME_MARKERS:
            height, width = struct.unpack(">HH", data[offset + 5:offset + 9])
            return width, height
        if marker == 0xDA or length < 2:  # scan data before any frame header
            return None
        offset += 2 + length
    return None


def pnm_size(data: bytes) -> tuple[int, int] | None:
    """'P6 # comment\\n 640 480 ...': the first two numbers after the magic."""
    numbers: list[int] = []
    for line in data[2:4096].split(b"\n"):
        for word in line.split(b"#")[0].split():
            numbers.append(int(word))
            if len(numbers) == 2:
                return numbers[0], numbers[1]
    return None


def tiff_size(data: bytes) -> tuple[int, int] | None:
    """ImageWidth and ImageLength of the first IFD."""
    order = "<" if data[:2] == b"II" else ">"
    (ifd,) = struct.unpack(order + "I", data[4:8])
    (count,) = struct.unpack(order + "H", data[ifd:ifd + 2])
    found = {}
    for index in range(count):
        entry = data[ifd + 2 + 12 * index: ifd + 14 + 12 * index]
        tag, kind, _ = struct.unpack(order + "HHI", entry[:8])
        if tag in (TIFF_WIDTH, TIFF_HEIGHT) and kind in (TIFF_SHORT, TIFF_LONG):
            value_format = order + ("H" if kind == TIFF_SHORT else "I")
            found[tag] = struct.unpack(value_format, entry[8:8 + struct.calcsize(value_format)])[0]
    if TIFF_WIDTH in found and TIFF_HEIGHT in found:
        return found[TIFF_WIDTH], found[TIFF_HEIGHT]
    return None
