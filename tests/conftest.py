"""Shared fixtures: a small randomly initialised model and its exported graphs; a tmpfs of
the tests' own (mount_point)."""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SAMPLE_LEFT = REPO / "examples" / "desk_left.png"
SAMPLE_RIGHT = REPO / "examples" / "desk_right.png"


def offset_model(preset: str = "eighth", seed: int = 0):
    """A random model whose output is a non-trivial field around 20 px (not all clamped)."""
    import torch
    from export.model import DISPARITY_UNIT, IResNet

    torch.manual_seed(seed)
    model = IResNet(preset).eval()
    with torch.no_grad():
        model.des_net.disp[-1].bias += 20.0 / DISPARITY_UNIT
    return model


@pytest.fixture(scope="session", autouse=True)
def openvino_cache_of_the_suite(tmp_path_factory):
    """OpenVINO's compiled models (stereo_cli.network.openvino_cache) kept in a folder of the suite's
    own, for the commands it runs in subprocesses too: never in the user's ~/.cache."""
    import os

    os.environ["STEREO_DISP_CACHE_DIR"] = str(tmp_path_factory.mktemp("openvino-cache"))
    yield
    os.environ.pop("STEREO_DISP_CACHE_DIR", None)


@pytest.fixture(scope="session")
def small_model():
    return offset_model()


@pytest.fixture(scope="session")
def exported_graphs(small_model, tmp_path_factory):
    """{iterations: path} of i1, i2, i3 graphs of the small model."""
    from export.onnx_export import export_graph, graph_metadata

    folder = tmp_path_factory.mktemp("graphs")
    info = {"recipe": {"preset": "eighth", "data": ["synthetic"]}, "step": 0}
    return {it: export_graph(small_model, it, folder / f"iresnet-eighth-i{it}.onnx",
                             graph_metadata(small_model, it, info)) for it in (1, 2, 3)}


@pytest.fixture
def mount_point(tmp_path):
    """A small tmpfs of our own (root only); yields a function that mounts it."""
    point = tmp_path / "mnt"
    point.mkdir()
    mounted = []

    def mount(options):
        flag = "remount," if mounted else ""
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", flag + options, "tmpfs", point],
                              capture_output=True, text=True)
        if done.returncode:
            pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
        mounted.append(options)
        return point
    yield mount
    if mounted:
        subprocess.run(["umount", point], check=False)
