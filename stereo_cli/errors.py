"""The errors the inference package raises for what a user gave it."""


class ModelError(ValueError):
    """A model file that is missing, not ONNX, or not a stereo-disp graph; or a runtime
    that is not installed."""


class InputError(ValueError):
    """A pair the model cannot take (sizes differ, too small...)."""
