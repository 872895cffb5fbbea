"""Sparsification: how confidence is judged (Hu & Mordohai, TPAMI 2012).  Sort the pixels
from most to least confident; the error of the kept share should grow as slowly as possible.
The area under that curve (AUC) is compared with the optimal one, the pixels sorted by their
true error.  Errors are (N,) per-pixel values (|estimate - truth| px, or 0/1 for bad-x)."""
from __future__ import annotations

import numpy as np

# The kept shares the curve is read at: 5 %, 10 %, ..., 100 %.
SHARES = tuple(np.round(np.arange(1, 21) * 0.05, 2))


def sparsification_curve(errors: np.ndarray, confidence: np.ndarray,
                         shares=SHARES) -> np.ndarray:
    """The mean error of the most confident `share` of the pixels, for each share: (S,).
    Ties in confidence are broken by pixel order (stable sort), never by error."""
    errors = np.asarray(errors, np.float64).ravel()
    order = np.argsort(-np.asarray(confidence, np.float64).ravel(), kind="stable")
    return curve_of_sorted(errors[order], shares)


def optimal_curve(errors: np.ndarray, shares=SHARES) -> np.ndarray:
    """The curve of an oracle confidence: the pixels sorted by their true error."""
    return curve_of_sorted(np.sort(np.asarray(errors, np.float64).ravel()), shares)


def threshold_oracle(errors: np.ndarray, threshold: float, rng: np.random.Generator
                     ) -> np.ndarray:
    """The confidence of an oracle that knows only which pixels err by more than `threshold`
    (1.0 for the others, 0.0 for those), its ties broken at random (noise below 1e-3): the
    best that a perfect detector of bad-`threshold` pixels can do, which says how much of the
    optimal curve only an order within the good pixels reaches."""
    errors = np.asarray(errors, np.float64)
    return (errors <= threshold) + rng.uniform(0, 1e-3, errors.shape)


def curve_of_sorted(sorted_errors: np.ndarray, shares) -> np.ndarray:
    """The mean of the first ceil(share x N) errors (at least one), for each share."""
    if sorted_errors.size == 0:
        raise ValueError("no pixels to sparsify")
    running = np.cumsum(sorted_errors)
    counts = np.maximum(1, np.ceil(np.asarray(shares) * sorted_errors.size - 1e-9).astype(int))
    return running[counts - 1] / counts


def area_under(curve: np.ndarray, shares=SHARES) -> float:
    """The trapezoid area under `curve` over the shares, divided by their span (so that a
    flat curve's area is its value: no confidence at all scores the whole map's error)."""
    shares = np.asarray(shares, np.float64)
    curve = np.asarray(curve, np.float64)
    area = np.sum((curve[1:] + curve[:-1]) / 2 * np.diff(shares))
    return float(area / (shares[-1] - shares[0]))


def sparsification(errors: np.ndarray, confidence: np.ndarray, shares=SHARES) -> dict:
    """{'curve', 'optimal' (S,), 'auc', 'optimal_auc', 'ratio' = auc / optimal_auc}."""
    curve = sparsification_curve(errors, confidence, shares)
    optimal = optimal_curve(errors, shares)
    auc, best = area_under(curve, shares), area_under(optimal, shares)
    return {"curve": curve, "optimal": optimal, "auc": auc, "optimal_auc": best,
            "ratio": auc / best if best > 0 else float("inf")}
