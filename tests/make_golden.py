"""Write the golden outputs of the shipped graphs on the colour example pair.

    python -m tests.make_golden

Run it when the shipped model changes (tests/test_golden.py says so): it writes
tests/golden/synthetic-iN.png (the disparity of iresnet-eighth-iN.onnx on
examples/synthetic_{left,right}.png, onnxruntime, as a KITTI 16-bit PNG),
tests/golden/synthetic-METHOD.png for the other methods (stereo_cli.methods, each at its
default refinements) and tests/golden/graphs.json (the SHA-256 of each graph it used).  The
accuracy floor of test_golden.py is fixed and is not rewritten here.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

from stereo_cli.io.files import read_image_rgb, write_kitti_png
from stereo_cli.methods import METHODS
from stereo_cli.methods.options import ModelOptions
from stereo_cli.network.session import StereoModel, bundled_model_path

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "golden"
LEFT, RIGHT = ROOT / "examples" / "synthetic_left.png", ROOT / "examples" / "synthetic_right.png"
ITERATIONS = (1, 2, 3)
OTHER_METHODS = tuple(method for method in METHODS if method != "iresnet")


def golden_path(method: str = "iresnet", iterations: int = 2) -> Path:
    """The golden output of `method` (the network's with `iterations` refinements)."""
    name = f"i{iterations}" if method == "iresnet" else method
    return GOLDEN / f"synthetic-{name}.png"


def graph_digest(iterations: int) -> str:
    """The SHA-256 of the shipped graph and of the weights file beside it that it reads."""
    path = bundled_model_path(iterations)
    digest = hashlib.sha256(path.read_bytes())
    weights = path.with_name(path.name.split("-i")[0] + ".weights")
    if weights.is_file():
        digest.update(weights.read_bytes())
    return digest.hexdigest()


def main() -> None:
    left, right = read_image_rgb(LEFT), read_image_rgb(RIGHT)
    digests = {}
    for iterations in ITERATIONS:
        model = StereoModel(iterations=iterations, runtime="onnxruntime", threads=1)
        write_kitti_png(golden_path("iresnet", iterations), model.predict(left, right))
        digests[f"i{iterations}"] = graph_digest(iterations)
    for method in OTHER_METHODS:  # each method's own graphs at its default refinements
        run = ModelOptions(method=method, runtime="onnxruntime", threads=1).load()
        write_kitti_png(golden_path(method), run.predict(left, right))
    (GOLDEN / "graphs.json").write_text(json.dumps(digests, indent=1) + "\n")
    print(f"wrote {GOLDEN.relative_to(ROOT)}/: synthetic-i1..i3.png, "
          f"{', '.join(f'synthetic-{m}.png' for m in OTHER_METHODS)}, graphs.json")


if __name__ == "__main__":
    main()
