"""Scoring disparities as the devkits do (`evaluate`: the `eval` command's work, over the
devkits' exact functions in stereo_cli/metrics.py) and KITTI submissions (`kitti`, with the
benchmarks' folder layouts in `kitti_layout`)."""
