import numpy as np
import pytest
import torch

from export.data.sources import MixedStereo, parse_source
from tests.test_readers import write_kitti_frame


def test_parse_source():
    spec = parse_source("kitti2015:/data/k15/training@2.5")
    assert (spec.kind, spec.path, spec.weight) == ("kitti2015", "/data/k15/training", 2.5)
    assert parse_source("synthetic").weight == 1.0
    with pytest.raises(ValueError, match="unknown data source"):
        parse_source("flyingchairs:/x")
    with pytest.raises(ValueError, match="needs a path"):
        parse_source("sceneflow")


def test_mixed_sources_follow_their_weights_and_give_crops(tmp_path):
    write_kitti_frame(tmp_path, "image_2", "image_3", "disp_occ_0", "disp_noc_0", "000000_10.png")
    specs = [parse_source("synthetic@1"), parse_source(f"kitti2015:{tmp_path}@3")]
    mix = MixedStereo(specs, (64, 128), seed=0)
    picks = np.array([mix.pick(i)[0] for i in range(2000)])
    assert abs(picks.mean() - 0.75) < 0.04
    kitti_item = next(i for i in range(50) if mix.pick(i)[0] == 1)
    item = mix[kitti_item]
    assert item["left"].shape == (3, 64, 128) and item["disparity"].shape == (1, 64, 128)
    finite = item["disparity"][torch.isfinite(item["disparity"])]
    assert finite.numel() > 0 and (finite > 12.5).all()  # 12.5 px scaled by a zoom >= 1
    assert torch.equal(mix[kitti_item]["left"], item["left"])  # deterministic by index
