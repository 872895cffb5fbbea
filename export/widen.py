"""Widen a trained iResNet to a wider preset without changing what it computes (Net2Net).

Chen, Goodfellow and Shlens, "Net2Net: Accelerating Learning via Knowledge Transfer" (ICLR
2016), widening operator: every feature map of the narrow network appears k times in the
wide one (its layer's filters and biases copied), and the next layer's weights on those k
copies are split so that they sum to the original weight.  The wide network then computes
the same disparities as the narrow one and training goes on from there with the extra
capacity.  The split is the original weight / k plus noise that sums to zero over the
copies: the function stays exact, and the copies get different gradients, so they can
drift apart (with an even split they would stay identical forever).

Every width must be a whole multiple of the narrow one (eighth -> quarter -> half -> paper
is x2 at every layer, except the DRS-net's c_conv1, whose four channels stay four up to
`quarter`).  The copies are tiled (channel j of the wide map is channel j mod C of the
narrow one), so a channel mean, the correlation of export/ops.py, is unchanged too.

    python -m export.widen models/iresnet-eighth.pt --preset quarter --out runs/quarter.pt
    python -m export.train --preset quarter --init runs/quarter.pt ...
"""
from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import torch
from torch import nn

from export.model import PRESETS, IResNet

# What each learned layer convolves: the layers whose outputs it reads, concatenated in this
# order (names as in the state dict, without the Sequential's ".0"), or a fixed number of
# channels that no preset widens (RGB, correlations, disparities).  This is
# export/model.py's wiring written as data; `wiring` checks it covers every layer.
RGB, DISPARITY = 3, 1
DECODER_SKIPS = ("des_net.conv5_1", "des_net.conv4_1", "des_net.conv3_1", "stem.conv2",
                 "stem.conv1", "stem.up_12a")


def wiring(model: IResNet) -> dict[str, tuple[str | int, ...]]:
    """{layer: its input parts} for every convolution of `model` (see the comment above)."""
    corr = 2 * model.preset.corr_range + 1
    r_corr = 2 * model.preset.refine_corr_range + 1
    inputs: dict[str, tuple[str | int, ...]] = {
        "stem.conv1": (RGB,),
        "stem.conv2": ("stem.conv1",),
        "stem.up_1": ("stem.conv1",),
        "stem.up_2": ("stem.conv2",),
        "stem.up_12a": ("stem.up_1", "stem.up_2"),
        "stem.up_12b": ("stem.up_1", "stem.up_2"),
        "des_net.conv_redir": ("stem.conv2",),
        "des_net.conv3": (corr, "des_net.conv_redir"),
    }
    encoder = ["des_net.conv3", "des_net.conv3_1", "des_net.conv4", "des_net.conv4_1",
               "des_net.conv5", "des_net.conv5_1", "des_net.conv6", "des_net.conv6_1"]
    for previous, current in itertools.pairwise(encoder):
        inputs[current] = (previous,)
    inputs["des_net.disp6"] = ("des_net.conv6_1",)
    features = "des_net.conv6_1"
    for i, skip in enumerate(DECODER_SKIPS):
        inputs[f"des_net.uconv.{i}"] = (features,)
        inputs[f"des_net.iconv.{i}"] = (skip, f"des_net.uconv.{i}", DISPARITY)
        inputs[f"des_net.disp.{i}"] = (f"des_net.iconv.{i}",)
        inputs[f"des_net.up_disp.{i}"] = (DISPARITY,)
        features = f"des_net.iconv.{i}"
    # The reconstruction error |up_12a - warped up_12b| has up_12's channels.
    inputs.update({
        "drs_net.c_conv1": ("stem.conv1",),
        "drs_net.r_conv0": ("stem.up_12a", DISPARITY, "stem.up_12a"),
        "drs_net.r_conv1": ("drs_net.r_conv0",),
        "drs_net.r_conv1_1": (r_corr, "drs_net.r_conv1"),
        "drs_net.r_conv2": ("drs_net.r_conv1_1",),
        "drs_net.r_conv2_1": ("drs_net.r_conv2",),
        "drs_net.r_res2": ("drs_net.r_conv2_1",),
        "drs_net.r_uconv1": ("drs_net.r_conv2_1",),
        "drs_net.up_res2": (DISPARITY,),
        "drs_net.r_iconv1": ("drs_net.r_conv1_1", "drs_net.r_uconv1", DISPARITY),
        "drs_net.r_res1": ("drs_net.r_iconv1",),
        "drs_net.r_uconv0": ("drs_net.r_iconv1",),
        "drs_net.up_res1": (DISPARITY,),
        "drs_net.r_iconv0": ("drs_net.r_conv0", "drs_net.r_uconv0", DISPARITY),
        "drs_net.r_res0": ("drs_net.r_iconv0",),
    })
    modules = dict(model.named_modules())
    learned = {name.removesuffix(".0") if isinstance(modules[name.rpartition(".")[0]],
                                                     nn.Sequential) else name
               for name, module in modules.items()
               if isinstance(module, (nn.Conv2d, nn.ConvTranspose2d))}
    if learned != set(inputs):
        raise ValueError("export/widen.py's wiring no longer matches export/model.py: "
                         f"missing {sorted(learned - set(inputs))}, "
                         f"stale {sorted(set(inputs) - learned)}")
    return inputs


def layer(model: IResNet, name: str) -> nn.Conv2d | nn.ConvTranspose2d:
    """The convolution called `name` (inside its Sequential when it has an activation)."""
    module = model.get_submodule(name)
    return module[0] if isinstance(module, nn.Sequential) else module


def copies(narrow: int, wide: int, what: str) -> int:
    """How many times each of `narrow` channels appears among `wide`."""
    if wide % narrow:
        raise ValueError(f"{what}: {wide} channels are not a multiple of {narrow}")
    return wide // narrow


def tile_outputs(weight: torch.Tensor, times: int, dim: int) -> torch.Tensor:
    """Each output filter (along `dim`) repeated: filter j of the result is filter j mod C."""
    return torch.cat([weight] * times, dim=dim)


def split_inputs(weight: torch.Tensor, times: int, dim: int, noise: float,
                 generator: torch.Generator) -> torch.Tensor:
    """The weights on each input channel (along `dim`) spread over its `times` copies: each
    copy weight / times plus noise (std `noise` x that share's std) that sums to zero over
    the copies, so the layer's output on tiled inputs is unchanged."""
    share = weight / times
    if times == 1:
        return share
    scale = noise * float(share.std()) if share.numel() > 1 else 0.0
    jitter = torch.randn((times, *share.shape), generator=generator) * scale
    jitter -= jitter.mean(dim=0, keepdim=True)
    return torch.cat([share + jitter[k] for k in range(times)], dim=dim)


def widen(narrow: IResNet, preset: str, noise: float = 0.2, seed: int = 0) -> IResNet:
    """A model of `preset` that computes what `narrow` computes (see the module docstring)."""
    wide = IResNet(preset)
    if (wide.preset.corr_range, wide.preset.refine_corr_range) != (
            narrow.preset.corr_range, narrow.preset.refine_corr_range):
        raise ValueError("widening keeps the correlation ranges: the presets differ in them")
    generator = torch.Generator().manual_seed(seed)

    def width(model: IResNet, part: str | int) -> int:
        return part if isinstance(part, int) else layer(model, part).out_channels

    with torch.no_grad():
        for name, parts in wiring(narrow).items():
            source, target = layer(narrow, name), layer(wide, name)
            # Conv2d weights are (out, in, kh, kw), ConvTranspose2d (in, out, kh, kw).
            out_dim, in_dim = (1, 0) if isinstance(source, nn.ConvTranspose2d) else (0, 1)
            weight = tile_outputs(source.weight, copies(
                source.weight.shape[out_dim], target.weight.shape[out_dim], name), out_dim)
            pieces = torch.split(weight, [width(narrow, part) for part in parts], dim=in_dim)
            weight = torch.cat([
                split_inputs(piece, copies(width(narrow, part), width(wide, part),
                                           f"{name}'s input {part}"), in_dim, noise, generator)
                for piece, part in zip(pieces, parts)], dim=in_dim)
            if weight.shape != target.weight.shape:
                raise ValueError(f"{name}: widened to {tuple(weight.shape)}, "
                                 f"the preset has {tuple(target.weight.shape)}")
            target.weight.copy_(weight)
            if source.bias is not None:
                target.bias.copy_(tile_outputs(source.bias, copies(
                    source.bias.numel(), target.bias.numel(), name), 0))
    return wide


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoint", help="a training checkpoint (export/train.py)")
    parser.add_argument("--preset", required=True, choices=sorted(PRESETS))
    parser.add_argument("--out", required=True, help="the widened checkpoint to write")
    parser.add_argument("--noise", type=float, default=0.2,
                        help="std of the zero-sum split noise, relative to the split weights")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    checkpoint = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
    narrow = IResNet(checkpoint["recipe"]["preset"])
    narrow.load_state_dict(checkpoint["model"])
    wide = widen(narrow, args.preset, args.noise, args.seed)
    recipe = {**checkpoint["recipe"], "preset": args.preset}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    torch.save({"model": wide.state_dict(), "recipe": recipe, "step": checkpoint.get("step", 0),
                "widened_from": {"checkpoint": str(args.checkpoint),
                                 "preset": narrow.preset.name, "noise": args.noise,
                                 "seed": args.seed}}, args.out)
    print(f"{args.out}: {narrow.preset.name} -> {args.preset}, "
          f"{sum(p.numel() for p in wide.parameters()) / 1e6:.3f} M parameters")


if __name__ == "__main__":
    main()
