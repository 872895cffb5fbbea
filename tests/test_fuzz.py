"""A property-based fuzz run of every reader of files a user hands us: images, PFM, NPY,
submission zips and ONNX graphs.  Each input is a valid file of its kind mutated (bits
flipped, bytes set, cut short, bytes inserted; half the edits in the header), or random bytes.
A reader must return its value or raise one of the errors the commands turn into one line
(USER_ERRORS); anything else is a crash.

    STEREO_FUZZ_EXAMPLES=20000 python -m pytest tests/test_fuzz.py -q   # the long run by hand

In CI each reader gets FUZZ_EXAMPLES (below) cases.  docs/reliability.md records the runs.
"""
import io
import os
import tempfile
import zipfile
from pathlib import Path

import cv2
import numpy as np
import onnx
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from onnx import TensorProto, helper

from export.onnx_stamp import stamped_model
from stereo_cli.runs.outputs import USER_ERRORS
from stereo_cli.io.image_header import claimed_size
from stereo_cli.io.files import decode_image, read_disparity, write_pfm
from stereo_cli.evaluation.kitti import check_entries, read_submission
from stereo_cli.network.session import StereoModel

FUZZ_EXAMPLES = int(os.environ.get("STEREO_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=FUZZ_EXAMPLES <= 150,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def image_seeds() -> list[bytes]:
    rng = np.random.default_rng(0)
    grey = rng.integers(0, 255, (20, 24), dtype=np.uint8)
    colour = rng.integers(0, 255, (20, 24, 3), dtype=np.uint8)
    seeds = [cv2.imencode(suffix, image)[1].tobytes() for suffix, image in (
        (".png", grey), (".png", colour), (".png", colour.astype(np.uint16) * 257),
        (".png", np.dstack([colour, grey])), (".jpg", colour), (".jpg", grey), (".bmp", colour),
        (".tif", colour), (".ppm", colour), (".pgm", grey))]
    return seeds


@st.composite
def mutated(draw, seeds: list[bytes]) -> bytes:
    """A seed with up to 8 edits, or (one time in ten) random bytes."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.binary(max_size=512))
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, 8))):
        if not data:
            break
        in_header = draw(st.booleans())
        position = draw(st.integers(0, min(len(data), 64) - 1 if in_header else len(data) - 1))
        edit = draw(st.sampled_from(["flip", "set", "cut", "insert"]))
        if edit == "flip":
            data[position] ^= 1 << draw(st.integers(0, 7))
        elif edit == "set":
            data[position] = draw(st.sampled_from([0x00, 0xFF, 0x7F, 0x80, 0x01]))
        elif edit == "cut":
            del data[position:]
        else:
            data[position:position] = draw(st.binary(min_size=1, max_size=16))
    return bytes(data)


def in_file(data: bytes, suffix: str):
    """A temporary file holding `data` (deleted by the caller's `with`)."""
    handle = tempfile.NamedTemporaryFile(suffix=suffix)
    handle.write(data)
    handle.flush()
    return handle


@FUZZ
@given(mutated(image_seeds()))
def test_fuzz_image_decoding(data):
    size = claimed_size(data)  # never raises
    assert size is None or (len(size) == 2 and all(isinstance(v, int) for v in size))
    try:
        image = decode_image(np.frombuffer(data, np.uint8), "fuzz")
    except USER_ERRORS:
        return
    assert isinstance(image, np.ndarray) and image.size > 0


def pfm_seeds() -> list[bytes]:
    seeds = []
    with tempfile.TemporaryDirectory() as folder:
        for image in (np.linspace(0, 9, 12, dtype=np.float32).reshape(3, 4),
                      np.full((2, 5), np.inf, np.float32)):
            write_pfm(Path(folder) / "s.pfm", image)
            seeds.append((Path(folder) / "s.pfm").read_bytes())
    seeds.append(b"PF\n2 1\n1.0\n" + np.zeros(6, ">f4").tobytes())
    return seeds


def npy_seeds() -> list[bytes]:
    seeds = []
    for array in (np.arange(12, dtype=np.float32).reshape(3, 4), np.ones((2, 2), np.uint16),
                  np.zeros((2, 3), np.float64)):
        buffer = io.BytesIO()
        np.save(buffer, array)
        seeds.append(buffer.getvalue())
    return seeds


@FUZZ
@given(st.one_of(mutated(pfm_seeds()).map(lambda d: (d, ".pfm")),
                 mutated(npy_seeds()).map(lambda d: (d, ".npy")),
                 mutated(image_seeds()[:3]).map(lambda d: (d, ".png"))))
def test_fuzz_disparity_files(case):
    data, suffix = case
    with in_file(data, suffix) as handle:
        try:
            disparity = read_disparity(handle.name)
        except USER_ERRORS:
            return
    assert disparity.dtype == np.float32 and disparity.ndim == 2


def zip_seeds() -> list[bytes]:
    png = cv2.imencode(".png", np.full((4, 6), 300, np.uint16))[1].tobytes()
    seeds = []
    for method in (zipfile.ZIP_DEFLATED, zipfile.ZIP_STORED):
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", method) as archive:
            archive.writestr("disp_0/000000_10.png", png)
            archive.writestr("disp_0/000001_10.png", png)
        seeds.append(buffer.getvalue())
    return seeds


@FUZZ
@given(mutated(zip_seeds()))
def test_fuzz_submission_zips(data):
    with in_file(data, ".zip") as handle:
        try:
            entries = read_submission(handle.name)
            check_entries(entries, "2015")
        except USER_ERRORS:
            return
    raise AssertionError("a two-file zip passed as a 200-file submission")


def onnx_seed() -> bytes:
    """A tiny foreign graph with our inputs, output name and metadata: 'disparity' is
    left - right, three channels."""
    inputs = [helper.make_tensor_value_info(name, TensorProto.FLOAT, [1, 3, None, None])
              for name in ("left", "right")]
    output = helper.make_tensor_value_info("disparity", TensorProto.FLOAT, [1, 3, None, None])
    graph = helper.make_graph([helper.make_node("Sub", ["left", "right"], ["disparity"])],
                              "fuzz", inputs, [output])
    model = stamped_model(graph)
    helper.set_model_props(model, {"stereo_disp.format": "1", "stereo_disp.iterations": "2",
                                   "stereo_disp.preset": "eighth",
                                   "stereo_disp.max_disparity_px": "160"})
    return model.SerializeToString()


@settings(FUZZ, max_examples=max(10, FUZZ_EXAMPLES // 3))
@given(mutated([onnx_seed()]))
def test_fuzz_onnx_graphs(data):
    with in_file(data, ".onnx") as handle:
        try:
            model = StereoModel(handle.name, runtime="onnxruntime", threads=1)
        except USER_ERRORS:
            return
    assert model.metadata.get("stereo_disp.format")


def test_the_onnx_seed_loads():
    with in_file(onnx_seed(), ".onnx") as handle:
        assert StereoModel(handle.name, runtime="onnxruntime", threads=1).iterations == 2
    onnx.checker.check_model(onnx.load_from_string(onnx_seed()))
