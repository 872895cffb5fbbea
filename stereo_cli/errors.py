"""The errors the inference package raises for what a user gave it."""


class ModelError(ValueError):
    """A model file that is missing, not ONNX, or not a stereo-disp graph; or a runtime
    that is not installed."""


class InputError(ValueError):
    """A pair the model cannot take (sizes differ, too small...)."""


def check_one_size(left, right) -> None:
    """Raise InputError unless the two views (arrays) are one size."""
    if left.shape != right.shape:
        raise InputError(f"left is {left.shape[1]}x{left.shape[0]} but right is "
                         f"{right.shape[1]}x{right.shape[0]}: a rectified pair has one size")


def one_line(error: BaseException) -> str:
    """The error as the one line a user sees: 'FILE: reason' for an OSError that names its
    file, else the first line of its message (its type's name when it has none)."""
    if isinstance(error, OSError) and error.filename and error.strerror:
        return f"{error.filename}: {error.strerror}"
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__
