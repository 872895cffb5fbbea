"""iResNet (Liang et al., CVPR 2018): Stem, DES-net, DRS-net (their widths: export/presets.py);
and SgbmRefiner, the paper's stem and DRS-net refining OpenCV's SGBM instead of DES-net.

Written as the paper draws it (its Figure 2 and layer table; docs/architecture.md maps them
to this file): each sub-network one module, concatenations built with torch.cat and then
convolved.  This is the training form; export/deploy.py turns a trained model into the
inference form, the same function rewritten for speed, with the same parameters.  Every
disparity the network predicts, at every scale, is in full-resolution pixels of its input.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import asdict

import torch
import torch.nn as nn

from export.ops import correlation_1d, correlation_tile, downsample_disparity, warp_right_to_left
from export.presets import PRESETS, Preset

# Per-channel mean of the input after /255 (RGB), as DispNet-family models subtract it.
INPUT_MEAN_RGB = (0.411, 0.432, 0.450)
# Input height and width must be multiples of this (six stride-2 stages).
SIZE_MULTIPLE = 64
# Inside the network disparity maps carry d / DISPARITY_UNIT (FlowNet's "div_flow"), so that
# the layers work with values near 1; every output is multiplied back to pixels.  This is a
# fixed reparametrisation: no parameters, and the same function class as the paper's.
DISPARITY_UNIT = 20.0




def conv(in_ch: int, out_ch: int, kernel: int, stride: int = 1, leaky: bool = True) -> nn.Module:
    """Conv with 'same'-style padding, followed by LeakyReLU(0.1) when `leaky`."""
    layer = nn.Conv2d(in_ch, out_ch, kernel, stride, padding=(kernel - 1) // 2, bias=True)
    return nn.Sequential(layer, nn.LeakyReLU(0.1)) if leaky else layer


def kaiming_init(module: nn.Module) -> None:
    """He initialisation for LeakyReLU(0.1) layers, zero biases, prediction heads scaled
    down; the learned disparity upsamplers (1 -> 1 channel) keep their bilinear start."""
    for layer in module.modules():
        if isinstance(layer, (nn.Conv2d, nn.ConvTranspose2d)):
            if layer.in_channels == 1 and layer.out_channels == 1:
                continue
            nn.init.kaiming_normal_(layer.weight, a=0.1, nonlinearity="leaky_relu")
            if layer.out_channels == 1:  # prediction heads start near zero
                layer.weight.data.mul_(0.1)
            if layer.bias is not None:
                nn.init.zeros_(layer.bias)


def deconv(in_ch: int, out_ch: int, kernel: int = 4, stride: int = 2, padding: int = 1,
           leaky: bool = True) -> nn.Module:
    """Transposed conv without bias (the release's decoder deconvs have none)."""
    layer = nn.ConvTranspose2d(in_ch, out_ch, kernel, stride, padding, bias=False)
    return nn.Sequential(layer, nn.LeakyReLU(0.1)) if leaky else layer


def disparity_upsampler() -> nn.ConvTranspose2d:
    """Learned 1->1 deconv 4/2/1 carrying a prediction to the next scale; starts bilinear."""
    layer = nn.ConvTranspose2d(1, 1, 4, 2, 1, bias=False)
    taps = torch.tensor([0.25, 0.75, 0.75, 0.25])
    with torch.no_grad():
        layer.weight.copy_((taps[:, None] * taps[None, :]).view(1, 1, 4, 4))
    return layer


class Stem(nn.Module):
    """Multi-scale features of each image (shared weights): conv1 (1/2), conv2 (1/4), and
    both carried to full scale and fused by a 1x1 convolution, its own per side."""

    def __init__(self, p: Preset):
        super().__init__()
        self.conv1 = conv(3, p.channels(64), 7, 2)
        self.conv2 = conv(p.channels(64), p.channels(128), 5, 2)
        self.up_1 = deconv(p.channels(64), p.channels(32), 4, 2, 1)
        self.up_2 = deconv(p.channels(128), p.channels(32), 8, 4, 2)
        self.up_12a = conv(2 * p.channels(32), p.channels(32), 1)
        self.up_12b = conv(2 * p.channels(32), p.channels(32), 1)

    def forward(self, left: torch.Tensor, right: torch.Tensor) -> dict[str, torch.Tensor]:
        conv1a, conv1b = self.conv1(left), self.conv1(right)
        conv2a, conv2b = self.conv2(conv1a), self.conv2(conv1b)
        up_12a = self.up_12a(torch.cat((self.up_1(conv1a), self.up_2(conv2a)), dim=1))
        up_12b = self.up_12b(torch.cat((self.up_1(conv1b), self.up_2(conv2b)), dim=1))
        return {"conv1a": conv1a, "conv1b": conv1b, "conv2a": conv2a, "conv2b": conv2b,
                "up_12a": up_12a, "up_12b": up_12b}


class DESNet(nn.Module):
    """Disparity estimation: correlation of 1/4-scale features, encoder-decoder to full scale."""

    def __init__(self, p: Preset):
        super().__init__()
        c = p.channels
        self.corr_range = p.corr_range
        corr_ch = 2 * p.corr_range + 1
        self.conv_redir = conv(c(128), c(64), 1)
        self.conv3 = conv(corr_ch + c(64), c(256), 5, 2)
        self.conv3_1 = conv(c(256), c(256), 3)
        self.conv4 = conv(c(256), c(512), 3, 2)
        self.conv4_1 = conv(c(512), c(512), 3)
        self.conv5 = conv(c(512), c(512), 3, 2)
        self.conv5_1 = conv(c(512), c(512), 3)
        self.conv6 = conv(c(512), c(1024), 3, 2)
        self.conv6_1 = conv(c(1024), c(1024), 3)
        self.disp6 = conv(c(1024), 1, 3, leaky=False)
        # Decoder: (upconv input, upconv output, skip channels) from 1/32 down to full scale.
        decoder = [(c(1024), c(512), c(512)), (c(512), c(256), c(512)), (c(256), c(128), c(256)),
                   (c(128), c(64), c(128)), (c(64), c(32), c(64)), (c(32), c(32), c(32))]
        self.uconv = nn.ModuleList(deconv(i, o) for i, o, _ in decoder)
        self.iconv = nn.ModuleList(conv(s + o + 1, o, 3, leaky=False) for _, o, s in decoder)
        self.disp = nn.ModuleList(conv(o, 1, 3, leaky=False) for _, o, _ in decoder)
        self.up_disp = nn.ModuleList(disparity_upsampler() for _ in decoder)

    def encode(self, stem: dict[str, torch.Tensor]
               ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """The correlation and the encoder: (conv6_1 features, the decoder's skip inputs from
        1/32 scale to full scale)."""
        corr = correlation_1d(stem["conv2a"], stem["conv2b"], self.corr_range)
        conv3 = self.conv3(torch.cat((corr, self.conv_redir(stem["conv2a"])), dim=1))
        conv3_1 = self.conv3_1(conv3)
        conv4_1 = self.conv4_1(self.conv4(conv3_1))
        conv5_1 = self.conv5_1(self.conv5(conv4_1))
        features = self.conv6_1(self.conv6(conv5_1))
        return features, [conv5_1, conv4_1, conv3_1, stem["conv2a"], stem["conv1a"],
                          stem["up_12a"]]

    def forward(self, stem: dict[str, torch.Tensor]) -> list[torch.Tensor]:
        """Returns disparities [disp0 (full), disp1 (1/2), ..., disp6 (1/64)], (N, 1, h, w) px."""
        features, skips = self.encode(stem)
        disparity = self.disp6(features)  # in units of DISPARITY_UNIT px
        coarse_to_fine = [disparity * DISPARITY_UNIT]
        for uconv, iconv, disp, up_disp, skip in zip(self.uconv, self.iconv, self.disp,
                                                     self.up_disp, skips):
            features = iconv(torch.cat((skip, uconv(features), up_disp(disparity)), dim=1))
            disparity = disp(features)
            coarse_to_fine.append(disparity * DISPARITY_UNIT)
        return coarse_to_fine[::-1]


class DRSNet(nn.Module):
    """Disparity refinement from feature constancy; its weights are shared across iterations."""

    def __init__(self, p: Preset):
        super().__init__()
        c, stem = p.refine_channels, p.channels  # its own widths; its inputs' from the stem
        self.refine_corr_range = p.refine_corr_range
        corr_ch = 2 * p.refine_corr_range + 1
        self.c_conv1 = conv(stem(64), c(16), 3)
        # the left features, the disparity, the reconstruction error (and the mask)
        self.r_conv0 = conv(2 * stem(32) + 1 + int(p.mask_input), c(32), 3)
        self.r_conv1 = conv(c(32), c(64), 3, 2)
        self.r_conv1_1 = conv(corr_ch + c(64), c(64), 3)
        self.r_conv2 = conv(c(64), c(128), 3, 2)
        self.r_conv2_1 = conv(c(128), c(128), 3)
        self.r_res2 = conv(c(128), 1, 3, leaky=False)
        self.r_uconv1 = deconv(c(128), c(64))
        self.up_res2 = disparity_upsampler()
        self.r_iconv1 = conv(2 * c(64) + 1, c(64), 3, leaky=False)
        self.r_res1 = conv(c(64), 1, 3, leaky=False)
        self.r_uconv0 = deconv(c(64), c(32))
        self.up_res1 = disparity_upsampler()
        self.r_iconv0 = conv(2 * c(32) + 1, c(32), 3, leaky=False)
        self.r_res0 = conv(c(32), 1, 3, leaky=False)

    def forward(self, stem: dict[str, torch.Tensor], disparity: torch.Tensor,
                mask: torch.Tensor | None = None) -> list[torch.Tensor]:
        """One refinement of `disparity` (N, 1, H, W) px.

        Feature constancy: the right features warped by the disparity, their difference from
        the left features (the reconstruction error), and the correlation of the two views'
        c_conv1 features, with the left features and the disparity itself (and, for a
        refiner of SGBM, its left-right mask (N, 1, H, W) 0/1), go into an encoder-decoder
        that predicts residuals at full, 1/2 and 1/4 scale.  Returns the refined disparities
        [full, 1/2, 1/4]; only the full one is clamped at 0.
        """
        r_corr = correlation_1d(self.c_conv1(stem["conv1a"]), self.c_conv1(stem["conv1b"]),
                                self.refine_corr_range)
        warped_right = warp_right_to_left(stem["up_12b"], disparity)
        reconstruction_error = torch.abs(stem["up_12a"] - warped_right)
        inputs = (stem["up_12a"], disparity / DISPARITY_UNIT, reconstruction_error)
        r_conv0 = self.r_conv0(torch.cat(inputs if mask is None else (*inputs, mask), dim=1))
        r_conv1_1 = self.r_conv1_1(torch.cat((r_corr, self.r_conv1(r_conv0)), dim=1))
        r_conv2_1 = self.r_conv2_1(self.r_conv2(r_conv1_1))
        r_res2 = self.r_res2(r_conv2_1)
        r_iconv1 = self.r_iconv1(torch.cat(
            (r_conv1_1, self.r_uconv1(r_conv2_1), self.up_res2(r_res2)), dim=1))
        r_res1 = self.r_res1(r_iconv1)
        r_iconv0 = self.r_iconv0(torch.cat(
            (r_conv0, self.r_uconv0(r_iconv1), self.up_res1(r_res1)), dim=1))
        r_res0 = self.r_res0(r_iconv0)
        return refined_scales(disparity, r_res0, r_res1, r_res2)


def refinements(drs_net: nn.Module, stem: dict[str, torch.Tensor], initial_px: torch.Tensor,
                iterations: int, context: object = None) -> list[list[torch.Tensor]]:
    """DRS-net `iterations` times with the same weights (iResNet-i2, -i3), from the initial
    disparity clamped at 0, each pass refining the last: one list [full, 1/2, 1/4] per pass.
    `context` is DRS-net's third argument (a refiner's mask; the inference form's
    invariants)."""
    disparity = torch.clamp(initial_px, min=0.0)
    refined = []
    for _ in range(iterations):
        scales = drs_net(stem, disparity, context)
        refined.append(scales)
        disparity = scales[0]
    return refined


def refined_scales(disparity: torch.Tensor, r_res0: torch.Tensor, r_res1: torch.Tensor,
                   r_res2: torch.Tensor) -> list[torch.Tensor]:
    """The DRS-net's outputs: the input disparity (no gradient through it, as in the
    release) plus each residual, at full, 1/2 and 1/4 scale; the full one clamped at 0."""
    initial = disparity.detach()
    return [
        torch.clamp(disparity + r_res0 * DISPARITY_UNIT, min=0.0),
        downsample_disparity(initial, 2) + r_res1 * DISPARITY_UNIT,
        downsample_disparity(initial, 4) + r_res2 * DISPARITY_UNIT,
    ]


def final_disparity(outputs: dict) -> torch.Tensor:
    """The answer among a forward's `outputs`: the last refinement's full-scale disparity
    (the initial estimate, clamped at 0, when none ran)."""
    if outputs["refined"]:
        return outputs["refined"][-1][0]
    return torch.clamp(outputs["initial"][0], min=0.0)


class IResNet(nn.Module):
    """The whole network.  Inputs are RGB in 0..255, (N, 3, H, W) with H, W multiples of 64."""

    def __init__(self, preset: Preset | str = "paper"):
        super().__init__()
        self.preset = PRESETS[preset] if isinstance(preset, str) else preset
        self.stem = Stem(self.preset)
        self.des_net = DESNet(self.preset)
        self.drs_net = DRSNet(self.preset)
        kaiming_init(self)
        with torch.no_grad():  # stem filters start zero-mean: texture, not brightness, matches
            for layer in (self.stem.conv1[0], self.stem.conv2[0]):
                layer.weight -= layer.weight.mean(dim=(2, 3), keepdim=True)
        # 1-D, so that a channels_last conversion leaves it alone (DDP broadcasts buffers).
        self.register_buffer("input_mean", torch.tensor(INPUT_MEAN_RGB), persistent=False)

    def normalise(self, image: torch.Tensor) -> torch.Tensor:
        """0..255 RGB -> /255 minus the per-channel mean."""
        return image / 255.0 - self.input_mean.view(1, 3, 1, 1)

    def forward(self, left: torch.Tensor, right: torch.Tensor, iterations: int = 1
                ) -> dict[str, list[torch.Tensor]]:
        """Returns {'initial': DES-net disparities fine to coarse, 'refined': one list
        [full, 1/2, 1/4] per DRS iteration, 'stem': the stem's features}; the answer is
        out['refined'][-1][0]."""
        stem = self.stem(self.normalise(left), self.normalise(right))
        initial = self.des_net(stem)
        return {"initial": initial,
                "refined": refinements(self.drs_net, stem, initial[0], iterations),
                "stem": stem}

    def disparity(self, left: torch.Tensor, right: torch.Tensor, iterations: int = 2
                  ) -> torch.Tensor:
        """Final disparity (N, 1, H, W) px, >= 0; DES-net's alone when iterations == 0."""
        return final_disparity(self.forward(left, right, iterations))


class SgbmRefiner(nn.Module):
    """The paper's refinement over a classical estimate (`--method sgbm-refined`): the stem
    and DRS-net of IResNet, with SGBM's disparity (its holes filled from the background, or
    for the `sgbm-fused` initialiser, from the network) in place of DES-net's, run
    `iterations` times with shared weights.  It starts as the
    identity: its residual heads are zero until trained (`start_unchanged`).  Inputs RGB
    0..255, (N, 3, H, W) with H, W multiples of refiner_size_multiple; initial_px, kept
    (N, 1, H, W): SGBM's filled disparity in px and its left-right mask (1 = kept)."""

    def __init__(self, preset: Preset | str = "sgbm-refiner-eighth"):
        super().__init__()
        self.preset = PRESETS[preset] if isinstance(preset, str) else preset
        self.stem = Stem(self.preset)
        self.drs_net = DRSNet(self.preset)
        kaiming_init(self)
        with torch.no_grad():
            for layer in (self.stem.conv1[0], self.stem.conv2[0]):
                layer.weight -= layer.weight.mean(dim=(2, 3), keepdim=True)
        start_unchanged(self.drs_net)
        self.register_buffer("input_mean", torch.tensor(INPUT_MEAN_RGB), persistent=False)

    def normalise(self, image: torch.Tensor) -> torch.Tensor:
        return image / 255.0 - self.input_mean.view(1, 3, 1, 1)

    def forward(self, left: torch.Tensor, right: torch.Tensor, initial_px: torch.Tensor,
                kept: torch.Tensor, iterations: int = 1) -> dict[str, list[torch.Tensor]]:
        """{'initial': [initial_px], 'refined': one list [full, 1/2, 1/4] per iteration,
        'stem': the stem's features}."""
        stem = self.stem(self.normalise(left), self.normalise(right))
        mask = kept if self.preset.mask_input else None
        return {"initial": [initial_px],
                "refined": refinements(self.drs_net, stem, initial_px, iterations, mask),
                "stem": stem}

    def disparity(self, left: torch.Tensor, right: torch.Tensor, initial_px: torch.Tensor,
                  kept: torch.Tensor, iterations: int = 1) -> torch.Tensor:
        """The refined disparity (N, 1, H, W) px, >= 0."""
        return final_disparity(self.forward(left, right, initial_px, kept, iterations))


def start_unchanged(drs_net: DRSNet) -> None:
    """Zero DRS-net's residual heads: every refinement then returns its input (clamped at 0),
    the start of a refiner that must learn only where to change a good estimate."""
    with torch.no_grad():
        for head in (drs_net.r_res0, drs_net.r_res1, drs_net.r_res2):
            head.weight.zero_()
            head.bias.zero_()


def refiner_size_multiple(preset: Preset) -> int:
    """What a refiner's input height and width must be multiples of: two stride-2 stages in
    the stem and two in DRS-net need 4, and an exported graph needs its 1/2-scale width to be
    a multiple of DRS-net's correlation tile (export/ops.py; 16 columns at eighth width)."""
    tile = correlation_tile(preset.refine_channels(16), preset.refine_corr_range)
    return max(4, 2 * tile)


def build_model(preset: Preset | str) -> nn.Module:
    """IResNet, or SgbmRefiner for a preset whose initialiser is SGBM."""
    preset = PRESETS[preset] if isinstance(preset, str) else preset
    return SgbmRefiner(preset) if preset.is_refiner else IResNet(preset)


def count_parameters(model: nn.Module) -> dict[str, int]:
    """Parameter counts: stem + DES-net ('des_net'), DRS-net ('drs_net') and 'total'."""
    def count(module: nn.Module) -> int:
        return sum(t.numel() for t in module.parameters())
    des = count(model.stem) + (count(model.des_net) if hasattr(model, "des_net") else 0)
    drs = count(model.drs_net)
    return {"des_net": des, "drs_net": drs, "total": des + drs}


def main() -> None:
    parser = argparse.ArgumentParser(description="Build an iResNet preset and count its parameters.")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="paper")
    parser.add_argument("--json", action="store_true", help="print the counts as JSON")
    args = parser.parse_args()
    counts = count_parameters(build_model(args.preset))
    if args.json:
        print(json.dumps({"preset": asdict(PRESETS[args.preset]), **counts}))
    else:
        for key, value in counts.items():
            print(f"{key:8s} {value / 1e6:8.3f} M")


if __name__ == "__main__":
    main()
