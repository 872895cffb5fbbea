"""Training side of stereo-disp: the iResNet model, data, training and ONNX export (needs torch)."""
