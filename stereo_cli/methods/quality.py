"""`--quality fast|default|best` (issue 46): named settings of `sgbm-fused`, each what the
rule in docs/methods.md ("How the quality presets were chosen") picked from bench.quality's
grid: the resolution the network runs at (SGBM always runs at the pair's own), its DRS-net
refinements, the edge step's passes and the surface step's grid."""
from __future__ import annotations

from dataclasses import dataclass

from stereo_cli.errors import InputError
from stereo_cli.methods.sgbm_fused import EDGE_PASSES, SURFACE_CELL_PX
from stereo_cli.network.session import DEFAULT_ITERATIONS


@dataclass(frozen=True)
class QualitySetting:
    """One setting of sgbm-fused."""
    network_resolution: float  # of the pair's size the network runs at
    iterations: int  # DRS-net refinements (the shipped graph iresnet-eighth-iN)
    edge_passes: int  # of stereo_cli.methods.edges
    surface_cell_px: int | None  # stereo_cli.methods.surfaces' grid; None: no surface step

    def describe(self) -> str:
        surfaces = f"surfaces {self.surface_cell_px} px" if self.surface_cell_px else \
            "no surfaces"
        return (f"network at {self.network_resolution:g}x, i{self.iterations}, "
                f"{self.edge_passes} edge pass{'es' if self.edge_passes != 1 else ''}, "
                f"{surfaces}")


DEFAULT_QUALITY = "default"
_DEFAULT_SETTING = QualitySetting(1.0, DEFAULT_ITERATIONS, EDGE_PASSES, SURFACE_CELL_PX)
QUALITIES = {
    # the quickest setting still ahead of SGBM at its best (docs/experiments.md, "The
    # quality presets": timed again in interleaved rounds, bench.quality --retime)
    "fast": QualitySetting(0.625, 2, 1, None),
    DEFAULT_QUALITY: _DEFAULT_SETTING,
    # the default: no setting of the grid lowered the synthetic bad-2 by 0.2 points without
    # raising a photometric proxy (docs/experiments.md, "best scored again")
    "best": _DEFAULT_SETTING,
}
QUALITY_METHOD = "sgbm-fused"  # the method the presets are settings of


def quality_setting(quality: str, method: str) -> QualitySetting:
    """The setting `quality` names for `method`; InputError for an unknown name, or for a
    preset other than the default with a method it is no setting of."""
    if quality not in QUALITIES:
        raise InputError(f"unknown quality {quality!r}: one of {', '.join(QUALITIES)}")
    if quality != DEFAULT_QUALITY and method != QUALITY_METHOD:
        raise InputError(f"--quality {quality} is a setting of --method {QUALITY_METHOD}, "
                         f"not of {method}")
    return QUALITIES[quality]
