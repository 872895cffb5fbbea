"""The two operators of iResNet that are not plain convolutions: 1-D correlation and warping."""
import torch
import torch.nn.functional as F


def correlation_1d(left: torch.Tensor, right: torch.Tensor, max_disp: int) -> torch.Tensor:
    """1-D correlation over horizontal shifts -max_disp..+max_disp.

    left, right: (N, C, H, W) features.  Returns (N, 2*max_disp+1, H, W) where channel i holds
    mean_c left(y, x) * right(y, x + i - max_disp); right is zero-padded on the width, so a
    true disparity d (right match at x - d) peaks in channel max_disp - d.
    """
    width = left.shape[3]
    right_padded = F.pad(right, (max_disp, max_disp))
    costs = [
        (left * right_padded[:, :, :, i:i + width]).mean(dim=1, keepdim=True)
        for i in range(2 * max_disp + 1)
    ]
    return torch.cat(costs, dim=1)


def warp_right_to_left(right: torch.Tensor, disparity_px: torch.Tensor) -> torch.Tensor:
    """Bilinearly sample right (N, C, H, W) at (x - d, y) for d = disparity_px (N, 1, H, W).

    Samples that fall outside the image are zero.  No gradient flows through the disparity,
    as in the released model.
    """
    n, _, height, width = right.shape
    disparity_px = disparity_px.detach()
    xs = torch.arange(width, dtype=right.dtype, device=right.device).view(1, 1, width)
    ys = torch.arange(height, dtype=right.dtype, device=right.device).view(1, height, 1)
    x_src = xs - disparity_px[:, 0]
    # Normalised coordinates for align_corners=True: -1 is pixel 0, +1 is pixel W-1.
    grid_x = 2.0 * x_src / (width - 1) - 1.0
    grid_y = (2.0 * ys / (height - 1) - 1.0).expand_as(grid_x)
    grid = torch.stack((grid_x, grid_y), dim=3)
    return F.grid_sample(right, grid, mode="bilinear", padding_mode="zeros", align_corners=True)


def downsample_disparity(disparity_px: torch.Tensor, factor: int) -> torch.Tensor:
    """Average-pool a disparity map by an integer factor; values stay in full-resolution px."""
    if factor == 1:
        return disparity_px
    return F.avg_pool2d(disparity_px, kernel_size=factor, stride=factor)
