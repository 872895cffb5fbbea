"""The deployment form of a trained network: exact rewrites that onnxruntime runs faster.

A transposed convolution with kernel K, stride s and padding p, where K - 2p = s, is the same
function as an ordinary convolution on its input that produces s*s times the channels (one
group per output phase), followed by depth-to-space (PixelShuffle).  onnxruntime's
ConvTranspose is a GEMM plus a scatter (col2im) at the output resolution; the rewrite is one
of its well-tuned convolutions at the input resolution plus a reshuffle.  The reshuffle itself
is written as transposed convolutions with one-hot weights, kernel = stride (no overlap, so
no accumulation), which onnxruntime runs 1-10x faster than its DepthToSpace (bench/profile.py).
Weights are moved, never refitted: the outputs agree to float rounding.
"""
from __future__ import annotations

import copy
from typing import Callable

import torch
import torch.nn as nn
import torch.nn.functional as F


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
    onnxruntime's stride-4 one-hot conv costs about three times the two (stem up_2 at
    375x1242: 12.4 ms as one, ~4 ms as two).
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


def deploy_form(model: nn.Module) -> nn.Module:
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
