"""The two operators of iResNet that are not plain convolutions: 1-D correlation and warping."""
import math

import torch
import torch.nn.functional as F


def correlation_by_definition(left: torch.Tensor, right: torch.Tensor,
                              max_disp: int) -> torch.Tensor:
    """The 1-D correlation as the paper defines it, one shift at a time: (N, 2*max_disp+1,
    H, W), channel i = mean over channels of left(y, x) * right(y, x + i - max_disp), right
    zero-padded.  Slow (2*max_disp+1 small products); `correlation_1d` computes the same."""
    width = left.shape[3]
    padded = F.pad(right, (max_disp, max_disp))
    return torch.cat([(left * padded[..., i:i + width]).mean(1, keepdim=True)
                      for i in range(2 * max_disp + 1)], dim=1)


def correlation_tile(channels: int, max_disp: int) -> int:
    """Columns per matrix product in `correlation_1d`: the multiple of 16 nearest above
    sqrt(channels * 2 * max_disp), at most the smallest one >= 2 * max_disp.

    Per output pixel a tile of t columns costs about channels * (t + span) / t values of
    windows and t + span + 1 of products (span = 2 * max_disp); the sum is least near
    t = sqrt(channels * span) (bench/profile.py measures it; docs/experiments.md has the numbers).
    """
    span = 2 * max_disp
    best = math.ceil(math.sqrt(channels * span) / 16) * 16
    return max(16, min(best, math.ceil(span / 16) * 16))


def correlation_1d(left: torch.Tensor, right: torch.Tensor, max_disp: int) -> torch.Tensor:
    """1-D correlation over horizontal shifts -max_disp..+max_disp: the same values as
    `correlation_by_definition`, computed fast (tests/test_ops.py checks they agree).

    left, right: (N, C, H, W) features.  Returns (N, 2*max_disp+1, H, W) where channel i holds
    mean_c left(y, x) * right(y, x + i - max_disp); right is zero-padded on the width, so a
    true disparity d (right match at x - d) peaks in channel max_disp - d.

    Computed as batched matrix products over tiles of `correlation_tile` columns (each tile
    against the tile + 2*max_disp right columns it can see, gathered from the next few
    tiles), then the band of valid shifts is cut out of each product.  That is a few large
    ops instead of 2*max_disp+1 small ones, with memory linear in the width.  When the tile
    divides W (in iResNet always at 1/2 scale) no crop is needed at the end.
    """
    n, c, h, w = left.shape
    span = 2 * max_disp
    tile = correlation_tile(c, max_disp)
    pad_w = (tile - w % tile) % tile
    tiles = (w + pad_w) // tile
    width = tiles * tile
    window_tiles = -(-(tile + span) // tile)  # tiles a window overlaps, its own included
    # The mean over channels is folded into the (small) left operand, not the products.
    left_tiles = F.pad(left / c, (0, pad_w)).reshape(n, c, h, tiles, tile).permute(0, 2, 3, 4, 1)
    right_padded = F.pad(right, (max_disp, max_disp + pad_w + window_tiles * tile - span))
    shifted = [right_padded[:, :, :, k * tile:k * tile + width].reshape(n, c, h, tiles, tile)
               for k in range(window_tiles)]
    windows = torch.cat(shifted, dim=4)[..., :tile + span].permute(0, 2, 3, 1, 4)
    # products[..., x, j] = left(x) . right_padded(x0 + j) for j in 0..tile+span-1
    products = torch.matmul(left_tiles, windows)
    # Row x of a tile needs j = x + i (i = 0..span): read the rows with a stride one longer.
    flat = F.pad(products.reshape(n, h, tiles, tile * (tile + span)), (0, tile))
    band = flat.reshape(n, h, tiles, tile, tile + span + 1)[..., :span + 1]
    band = band.reshape(n, h, width, span + 1)
    # An ONNX trace fixes this branch at its example size: export traces the padded network,
    # whose widths at 1/2 scale are multiples of 32 (tile 16 divides them: no crop) and at
    # 1/4 scale multiples of 16 (tile 48 may not: the crop is kept, a no-op where it fits).
    if pad_w:
        band = band[:, :, :w]
    return band.permute(0, 3, 1, 2)


def warp_right_to_left(right: torch.Tensor, disparity_px: torch.Tensor,
                       through_disparity: bool = False) -> torch.Tensor:
    """Linearly sample right (N, C, H, W) at (x - d, y) for d = disparity_px (N, 1, H, W).

    Samples that fall outside the image are zero (grid_sample's bilinear "zeros" mode for a
    purely horizontal shift).  Built from gathers along the width, which onnxruntime runs
    faster than GridSample (docs/experiments.md): with k = floor(x - d) + 2 clamped to 0..W+2, the
    left neighbour is column k of right padded with 2 zero columns before and 1 after, the right
    neighbour column k of right padded with 1 before and 2 after; every clamped index lands
    on real data or a zero column, so no masks are needed, and one index (expanded over the
    channels once) serves both gathers.  No gradient flows through the disparity, as in the
    released model, unless `through_disparity` (the photometric training loss needs it).
    """
    n, c, height, width = right.shape
    if not through_disparity:
        disparity_px = disparity_px.detach()
    xs = torch.arange(width, dtype=right.dtype, device=right.device).view(1, 1, 1, width)
    x_src = xs - disparity_px  # column in the image's own frame
    x0 = torch.floor(x_src)
    frac = x_src - x0
    index = (x0 + 2).clamp(0, width + 2).long().expand(n, c, height, width)
    at_left = torch.gather(F.pad(right, (2, 1)), 3, index)
    at_right = torch.gather(F.pad(right, (1, 2)), 3, index)
    return at_left + frac * (at_right - at_left)


def downsample_disparity(disparity_px: torch.Tensor, factor: int) -> torch.Tensor:
    """Average-pool a disparity map by an integer factor; values stay in full-resolution px."""
    if factor == 1:
        return disparity_px
    return F.avg_pool2d(disparity_px, kernel_size=factor, stride=factor)
