"""The inference form of a trained network: the same function as export/model.py, rewritten
where that is faster in onnxruntime and OpenVINO, with the same parameters.

`inference_form(model)` applies, to a copy:
1. Convolutions of concatenations as sums of one convolution per part (`conv_of_concat`):
   the concatenation of full-scale tensors is never built (the copy costs the engines more
   than the extra additions).  The stem runs each side on its own (no slices of a batch of
   both).
2. The DRS-net's iteration invariants: the correlation of its c_conv1 features and the
   shares of r_conv0 and r_conv1_1 that come from the left features and that correlation do
   not change between refinements, so they are computed once per pair.
3. Every transposed convolution as a sub-pixel convolution (below).
The parts keep the training form's state_dict keys (1 and 2 are subclasses overriding only
`forward`), so any checkpoint loads into them; tests/test_deploy.py checks the outputs agree.

A transposed convolution with kernel K, stride s and padding p, where K - 2p = s, is the same
function as an ordinary convolution on its input that produces s*s times the channels (one
group per output phase), followed by depth-to-space (PixelShuffle).  onnxruntime's
ConvTranspose is a GEMM plus a scatter (col2im) at the output resolution; the rewrite is one
of its well-tuned convolutions at the input resolution plus a reshuffle.  The reshuffle itself
is written as transposed convolutions with one-hot weights, kernel = stride (no overlap, so
no accumulation), which onnxruntime runs faster than its DepthToSpace (bench/profile.py; the
docs/experiments.md has the numbers).
Weights are moved, never refitted: the outputs agree to float rounding.
"""
from __future__ import annotations

import copy
from typing import Callable, Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F

from export.model import (DISPARITY_UNIT, DESNet, DRSNet, IResNet, SgbmRefiner, Stem,
                          refined_scales, refinements)
from export.ops import correlation_1d, warp_right_to_left


def conv_share(layer: nn.Conv2d, part: torch.Tensor, first: int, with_bias: bool
               ) -> torch.Tensor:
    """The share of `layer`'s output that comes from its input channels first..first+C-1,
    given those channels alone (`part`, C channels): a convolution of a concatenation is
    the sum of the shares of its parts, and the bias is added by exactly one of them."""
    weight = layer.weight[:, first:first + part.shape[1]]
    return F.conv2d(part, weight, layer.bias if with_bias else None, layer.stride,
                    layer.padding)


def conv_of_concat(layer: nn.Conv2d, parts: Sequence[torch.Tensor], first: int = 0,
                   with_bias: bool = True) -> torch.Tensor:
    """layer(torch.cat(parts, dim=1)), before any activation, as the sum of the parts' shares
    (`conv_share`; the parts start at input channel `first`), never building the concat."""
    total = None
    for part in parts:
        share = conv_share(layer, part, first, with_bias and total is None)
        total = share if total is None else total + share
        first += part.shape[1]
    return total


class InferenceStem(Stem):
    """Stem: each side on its own; the 1x1 fusion of (up_1, up_2) as the sum of its halves."""

    def forward(self, left: torch.Tensor, right: torch.Tensor) -> dict[str, torch.Tensor]:
        conv1a, conv2a, up_12a = self.side(left, self.up_12a)
        conv1b, conv2b, up_12b = self.side(right, self.up_12b)
        return {"conv1a": conv1a, "conv1b": conv1b, "conv2a": conv2a, "conv2b": conv2b,
                "up_12a": up_12a, "up_12b": up_12b}

    def side(self, image: torch.Tensor, fusion: nn.Sequential
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        conv1 = self.conv1(image)
        conv2 = self.conv2(conv1)
        layer, activation = fusion
        return conv1, conv2, activation(conv_of_concat(layer, (self.up_1(conv1),
                                                               self.up_2(conv2))))


class InferenceDESNet(DESNet):
    """DES-net with each decoder iconv as the sum of its three parts' convolutions."""

    def forward(self, stem: dict[str, torch.Tensor]) -> list[torch.Tensor]:
        features, skips = self.encode(stem)
        disparity = self.disp6(features)
        coarse_to_fine = [disparity * DISPARITY_UNIT]
        for uconv, iconv, disp, up_disp, skip in zip(self.uconv, self.iconv, self.disp,
                                                     self.up_disp, skips):
            features = conv_of_concat(iconv, (skip, uconv(features), up_disp(disparity)))
            disparity = disp(features)
            coarse_to_fine.append(disparity * DISPARITY_UNIT)
        return coarse_to_fine[::-1]


class InferenceDRSNet(DRSNet):
    """DRS-net whose iteration invariants are computed once per pair (`invariants`)."""

    def invariants(self, stem: dict[str, torch.Tensor], mask: torch.Tensor | None = None
                   ) -> tuple[torch.Tensor, torch.Tensor]:
        """(r_conv0's share of up_12a (and of a refiner's mask, its last input channel),
        r_conv1_1's share of r_corr), before activations."""
        r_corr = correlation_1d(self.c_conv1(stem["conv1a"]), self.c_conv1(stem["conv1b"]),
                                self.refine_corr_range)
        r_conv0_share = conv_share(self.r_conv0[0], stem["up_12a"], 0, True)
        if mask is not None:
            r_conv0_share = r_conv0_share + conv_share(
                self.r_conv0[0], mask, 2 * stem["up_12a"].shape[1] + 1, False)
        return r_conv0_share, conv_share(self.r_conv1_1[0], r_corr, 0, True)

    def forward(self, stem: dict[str, torch.Tensor], disparity: torch.Tensor,
                invariants: tuple[torch.Tensor, torch.Tensor]) -> list[torch.Tensor]:
        r_conv0_share, r_corr_share = invariants
        warped_right = warp_right_to_left(stem["up_12b"], disparity)
        reconstruction_error = torch.abs(stem["up_12a"] - warped_right)
        r_conv0 = self.r_conv0[1](r_conv0_share + conv_of_concat(
            self.r_conv0[0], (disparity / DISPARITY_UNIT, reconstruction_error),
            first=stem["up_12a"].shape[1], with_bias=False))
        r_conv1_1 = self.r_conv1_1[1](r_corr_share + conv_share(
            self.r_conv1_1[0], self.r_conv1(r_conv0), 2 * self.refine_corr_range + 1, False))
        r_conv2_1 = self.r_conv2_1(self.r_conv2(r_conv1_1))
        r_res2 = self.r_res2(r_conv2_1)
        r_iconv1 = conv_of_concat(
            self.r_iconv1, (r_conv1_1, self.r_uconv1(r_conv2_1), self.up_res2(r_res2)))
        r_res1 = self.r_res1(r_iconv1)
        r_iconv0 = conv_of_concat(
            self.r_iconv0, (r_conv0, self.r_uconv0(r_iconv1), self.up_res1(r_res1)))
        return refined_scales(disparity, self.r_res0(r_iconv0), r_res1, r_res2)


class InferenceIResNet(IResNet):
    """IResNet built from the inference parts; the DRS-net's invariants once per pair."""

    def __init__(self, preset):
        super().__init__(preset)
        self.stem = InferenceStem(self.preset)
        self.des_net = InferenceDESNet(self.preset)
        self.drs_net = InferenceDRSNet(self.preset)

    def forward(self, left: torch.Tensor, right: torch.Tensor, iterations: int = 1
                ) -> dict[str, list[torch.Tensor]]:
        stem = self.stem(self.normalise(left), self.normalise(right))
        initial = self.des_net(stem)
        invariants = self.drs_net.invariants(stem)
        return {"initial": initial,
                "refined": refinements(self.drs_net, stem, initial[0], iterations, invariants),
                "stem": stem}


class InferenceSgbmRefiner(SgbmRefiner):
    """SgbmRefiner built from the inference parts; the DRS-net's invariants (the mask's share
    among them) once per pair."""

    def __init__(self, preset):
        super().__init__(preset)
        self.stem = InferenceStem(self.preset)
        self.drs_net = InferenceDRSNet(self.preset)

    def forward(self, left: torch.Tensor, right: torch.Tensor, initial_px: torch.Tensor,
                kept: torch.Tensor, iterations: int = 1) -> dict[str, list[torch.Tensor]]:
        stem = self.stem(self.normalise(left), self.normalise(right))
        invariants = self.drs_net.invariants(stem, kept if self.preset.mask_input else None)
        return {"initial": [initial_px],
                "refined": refinements(self.drs_net, stem, initial_px, iterations, invariants),
                "stem": stem}


def phase_taps(kernel: int, stride: int, padding: int) -> tuple[int, int]:
    """Input offsets (first, last) that any output phase of a 1-D transposed conv reads.

    Output o = s*q + a takes input q + t with kernel tap k = a + p - s*t, for every t with
    0 <= k < K.
    """
    first = min(-((kernel - 1 - a - padding) // stride) for a in range(stride))
    last = max((a + padding) // stride for a in range(stride))
    return first, last


def subpixel_weight(weight: torch.Tensor, stride: int, padding: int) -> torch.Tensor:
    """ConvTranspose2d weight (C_in, C_out, K, K) -> Conv2d weight (C_out*s*s, C_in, T, T)
    whose output, after PixelShuffle(s), equals the transposed convolution's."""
    c_in, c_out, kernel, _ = weight.shape
    first, last = phase_taps(kernel, stride, padding)
    taps = last - first + 1
    out = weight.new_zeros(c_out, stride, stride, c_in, taps, taps)
    for ay in range(stride):
        for ax in range(stride):
            for ty in range(first, last + 1):
                ky = ay + padding - stride * ty
                if not 0 <= ky < kernel:
                    continue
                for tx in range(first, last + 1):
                    kx = ax + padding - stride * tx
                    if 0 <= kx < kernel:
                        out[:, ay, ax, :, ty - first, tx - first] = weight[:, :, ky, kx].t()
    return out.reshape(c_out * stride * stride, c_in, taps, taps)


def one_hot_weight(out_channels: int, stride: int, source: Callable[[int, int, int], int]
                   ) -> torch.Tensor:
    """Transposed-conv weight (out_channels*stride*stride, out_channels, stride, stride) that
    copies input channel source(c, a, b) to output channel c at row offset a, column
    offset b (kernel = stride: no overlap, no sums)."""
    weight = torch.zeros(out_channels * stride * stride, out_channels, stride, stride)
    for c in range(out_channels):
        for a in range(stride):
            for b in range(stride):
                weight[source(c, a, b), c, a, b] = 1.0
    return weight


class PixelShuffle(nn.Module):
    """nn.PixelShuffle(stride) for `channels` output channels, computed as transposed
    convolutions with one-hot weights (input channel c*s*s + a*s + b goes to output channel
    c, row offset a, column offset b).

    A stride of 4 runs as two shuffles of 2: the first moves channel c*16 + a*4 + b to
    channel c*4 + (a%2)*2 + b%2 at offset (a//2, b//2), the second is the plain shuffle of 2.
    onnxruntime runs the two faster than one stride-4 one-hot convolution (docs/experiments.md).
    """

    def __init__(self, channels: int, stride: int):
        super().__init__()
        def plain(s: int) -> Callable[[int, int, int], int]:
            return lambda c, a, b: (c * s + a) * s + b
        if stride == 4:
            def first(m: int, a1: int, b1: int) -> int:  # m = c*4 + a0*2 + b0
                c, a0, b0 = m // 4, (m // 2) % 2, m % 2
                return c * 16 + (2 * a1 + a0) * 4 + 2 * b1 + b0
            stages = [(one_hot_weight(channels * 4, 2, first), 2),
                      (one_hot_weight(channels, 2, plain(2)), 2)]
        else:
            stages = [(one_hot_weight(channels, stride, plain(stride)), stride)]
        self.strides = [s for _, s in stages]
        for index, (weight, _) in enumerate(stages):
            self.register_buffer(f"weight{index}", weight)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for index, stride in enumerate(self.strides):
            x = F.conv_transpose2d(x, getattr(self, f"weight{index}"), stride=stride)
        return x


def subpixel_conv(layer: nn.ConvTranspose2d, activation: nn.Module | None = None
                  ) -> nn.Sequential:
    """Conv2d -> [activation] -> PixelShuffle, the same function as `layer` [+ activation]
    (an element-wise activation commutes with the reshuffle; before it, onnxruntime fuses it
    into the convolution)."""
    (kernel, _), (stride, _), (padding, _) = layer.kernel_size, layer.stride, layer.padding
    if layer.groups != 1 or layer.dilation != (1, 1) or tuple(layer.output_padding) != (0, 0):
        raise ValueError("only plain transposed convolutions are rewritten")
    if kernel - 2 * padding != stride or layer.kernel_size[0] != layer.kernel_size[1] \
            or layer.stride[0] != layer.stride[1]:
        raise ValueError(f"{layer}: output is not exactly stride x input")
    first, last = phase_taps(kernel, stride, padding)
    if first != -last:
        raise ValueError(f"{layer}: its phases need an asymmetric window")
    weight = subpixel_weight(layer.weight.detach(), stride, padding)
    conv = nn.Conv2d(layer.in_channels, weight.shape[0], weight.shape[2], padding=last,
                     bias=layer.bias is not None)
    with torch.no_grad():
        conv.weight.copy_(weight)
        if layer.bias is not None:
            conv.bias.copy_(layer.bias.detach().repeat_interleave(stride * stride))
    parts = [conv] + ([activation] if activation is not None else [])
    return nn.Sequential(*parts, PixelShuffle(layer.out_channels, stride))


def inference_form(model: IResNet | SgbmRefiner) -> nn.Module:
    """The inference form of a trained `model` (rewrites 1-3 above), in the model's mode."""
    kind = InferenceSgbmRefiner if isinstance(model, SgbmRefiner) else InferenceIResNet
    fast = kind(model.preset)
    fast.load_state_dict(model.state_dict())
    fast.train(model.training)
    return subpixel_form(fast)


def subpixel_form(model: nn.Module) -> nn.Module:
    """A copy of `model` with every ConvTranspose2d (with the activation right after it, in a
    Sequential) rewritten by `subpixel_conv`."""
    model = copy.deepcopy(model)

    def rewrite(module: nn.Module) -> None:
        for name, child in list(module.named_children()):
            if isinstance(child, nn.Sequential) and len(child) == 2 \
                    and isinstance(child[0], nn.ConvTranspose2d):
                setattr(module, name, subpixel_conv(child[0], child[1]))
            elif isinstance(child, nn.ConvTranspose2d):
                setattr(module, name, subpixel_conv(child))
            else:
                rewrite(child)

    rewrite(model)
    return model
