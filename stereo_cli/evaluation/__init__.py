"""Scoring disparities as the devkits do (`metrics`, `evaluate`: the `eval` command's work)
and KITTI submissions (`kitti`, with the benchmarks' folder layouts in `kitti_layout`)."""
