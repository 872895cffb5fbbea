"""The network's presets: the paper's widths (`paper`, 43.35 M parameters), narrower ones, and
the refiners of a classical estimate; data, not flags spread through the model."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Preset:
    """A network configuration: a multiplier on the feature widths of the stem and DES-net,
    another (by default the same) on DRS-net's; correlation ranges fixed.  `initialiser`
    says what DRS-net refines: DES-net's estimate (the paper's IResNet) or SGBM's
    (SgbmRefiner, which has no DES-net), with SGBM's left-right mask as one more input of
    DRS-net's first layer when `mask_input`."""

    name: str
    width: float
    corr_range: int = 40  # DES-net correlation, at 1/4 scale
    refine_corr_range: int = 20  # DRS-net correlation, at 1/2 scale
    refine_width: float | None = None  # DRS-net's own multiplier; None: `width`
    initialiser: str = "des-net"  # or "sgbm", or "sgbm-fused" (SGBM + the network's estimate)
    mask_input: bool = False

    @property
    def is_refiner(self) -> bool:
        """A refiner of a classical estimate (SgbmRefiner), not the paper's whole network."""
        return self.initialiser != "des-net"

    def channels(self, paper_channels: int) -> int:
        """Width of a stem or DES-net layer that has `paper_channels` in the paper's network."""
        return max(4, int(round(paper_channels * self.width)))

    def refine_channels(self, paper_channels: int) -> int:
        """Width of a DRS-net layer that has `paper_channels` in the paper's network."""
        width = self.width if self.refine_width is None else self.refine_width
        return max(4, int(round(paper_channels * width)))


PRESETS = {
    p.name: p
    for p in (
        Preset("paper", 1.0),
        Preset("half", 0.5),
        Preset("quarter", 0.25),
        Preset("eighth", 0.125),
        # The stem and DES-net of `eighth` with a DRS-net four times as wide (issue 11's
        # capacity A/B): the refinement stage gets the width, the 1/4-scale trunk stays cheap.
        Preset("eighth-drs-half", 0.125, refine_width=0.5),
        # `--method sgbm-refined`: the stem and DRS-net of `eighth` (so the shipped weights
        # fit) over SGBM's estimate, with and without its mask (the A/B in docs/experiments.md).
        Preset("sgbm-refiner-eighth", 0.125, initialiser="sgbm", mask_input=True),
        Preset("sgbm-refiner-eighth-nomask", 0.125, initialiser="sgbm"),
        # the same over `--method sgbm-fused`'s map (SGBM where kept, the network in its holes)
        Preset("fused-refiner-eighth", 0.125, initialiser="sgbm-fused", mask_input=True),
    )
}
