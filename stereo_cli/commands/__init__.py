"""One module per command of `stereo-disp`."""
