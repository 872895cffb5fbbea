"""The errors the inference package raises for what a user gave it."""


class ModelError(ValueError):
    """A model file that is missing, not ONNX, or not a stereo-disp graph; or a runtime
    that is not installed."""


class InputError(ValueError):
    """A pair the model cannot take (sizes differ, too small...)."""


def one_line(error: BaseException) -> str:
    """The error as the one line a user sees: 'FILE: reason' for an OSError that names its
    file, else the first line of its message (its type's name when it has none)."""
    if isinstance(error, OSError) and error.filename and error.strerror:
        return f"{error.filename}: {error.strerror}"
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__
