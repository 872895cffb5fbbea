"""stereo_cli/runs/distributed.py without a cluster: the actor's work on a batch as Ray Data hands
it over, and the address checks that run before Ray starts (test_batch.py runs the cluster)."""
import logging
import socket

import numpy as np
import pytest

from stereo_cli.runs.batch import BatchOutputs, read_pair, run_pair
from stereo_cli.cameras import Camera
from stereo_cli.runs.outputs import Calibrations
from stereo_cli.runs.distributed import RECORD_FIELDS, PairWorker, check_ray, quiet_ray
from stereo_cli.errors import InputError
from stereo_cli.runs.pairs import Pair
from stereo_cli.methods.options import ModelOptions
from tests.test_batch import make_scene, outputs_of

OPTIONS = ModelOptions(threads=1, runtime="onnxruntime")


def batch_of(pairs):
    """A batch as Ray Data gives it to map_batches: one numpy column per field."""
    return {"left": np.array([str(p.left) for p in pairs]),
            "right": np.array([str(p.right) for p in pairs]),
            "key": np.array([p.key for p in pairs])}


def test_the_actor_writes_what_run_pair_writes_and_returns_one_typed_column_per_field(tmp_path):
    make_scene(tmp_path / "in", "a")
    good = Pair(left=tmp_path / "in/a/desk_left.png", right=tmp_path / "in/a/desk_right.png",
                key="a/desk")
    broken = Pair(left=tmp_path / "missing_left.png", right=tmp_path / "missing_right.png",
                  key="b/missing")
    calibrations = Calibrations(None, {})  # none given
    worker = PairWorker(OPTIONS, BatchOutputs(tmp_path / "actor"), calibrations, Camera(),
                        pairs=2)
    columns = worker(batch_of([good, broken]))

    assert sorted(columns) == sorted(RECORD_FIELDS)
    assert all(len(column) == 2 for column in columns.values())
    assert columns["pair"].tolist() == ["a/desk", "b/missing"]
    assert columns["status"].tolist() == ["written", "failed"]
    assert columns["error"].dtype.kind == "U"  # "" where there was none: one dtype
    assert columns["error"][0] == "" and "missing_left.png" in columns["error"][1]
    assert columns["seconds"].dtype.kind == "f" and columns["seconds"][0] > 0
    assert columns["output"][0] == "a/desk.png"  # relative to the output folder

    direct = BatchOutputs(tmp_path / "direct")
    record = run_pair(good, read_pair(good), worker.model, OPTIONS, direct, calibrations)
    assert record.status == "written"
    assert outputs_of(tmp_path / "actor") == outputs_of(tmp_path / "direct")


@pytest.fixture
def listening_port():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    yield server.getsockname()[1]
    server.close()


def test_check_ray_connects_to_the_address_it_is_given(listening_port):
    pytest.importorskip("ray")
    check_ray(f"127.0.0.1:{listening_port}")
    check_ray(f"ray://127.0.0.1:{listening_port}")
    check_ray("auto")  # left to Ray: nothing is dialled
    check_ray("local")
    closed = socket.socket()
    closed.bind(("127.0.0.1", 0))
    closed_port = closed.getsockname()[1]
    closed.close()  # bound, never listened on: the connection is refused
    with pytest.raises(InputError, match="no Ray cluster answers there"):
        check_ray(f"127.0.0.1:{closed_port}")


@pytest.mark.parametrize("address", ["127.0.0.1", ":10001", "head:port", "ray://head"])
def test_check_ray_refuses_an_address_without_host_and_port(address):
    pytest.importorskip("ray")
    with pytest.raises(InputError, match="give HOST:PORT"):
        check_ray(address)


def test_quiet_ray_leaves_only_errors_of_ray_and_ray_data():
    pytest.importorskip("ray")
    quiet_ray()
    assert logging.getLogger("ray").level == logging.ERROR
    assert logging.getLogger("ray.data").level == logging.ERROR
