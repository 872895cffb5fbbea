"""opencv-contrib's superpixels (SLIC, SEEDS) of the images bench.surfaces scores, for its
`--labels` candidates: run in a separate virtual environment holding the contrib wheel (never
beside the core one), after `python -m bench.surfaces --dump-images /tmp/lefts.npz`.

    python3 -m venv /tmp/cvenv && /tmp/cvenv/bin/pip install opencv-contrib-python-headless numpy
    /tmp/cvenv/bin/python bench/superpixel_labels.py /tmp/lefts.npz /tmp/superpixel_labels.npz

Prints each variant's time on the desk pair at 375x1242.
"""
import numpy as np, cv2, time, sys
d = dict(np.load(sys.argv[1]))
out = {}
def slic(img, size, algo):
    lab = cv2.cvtColor(img, cv2.COLOR_RGB2LAB)
    s = cv2.ximgproc.createSuperpixelSLIC(lab, algorithm=algo, region_size=size, ruler=10.0)
    s.iterate(10)
    s.enforceLabelConnectivity(25)
    return s.getLabels()
def seeds(img, size):
    h, w = img.shape[:2]
    n = max(1, (h * w) // (size * size))
    s = cv2.ximgproc.createSuperpixelSEEDS(w, h, 3, n, 4, 2, 5, False)
    s.iterate(cv2.cvtColor(img, cv2.COLOR_RGB2HSV), 4)
    return s.getLabels()
variants = {f"slic{s}": (lambda img, s=s: slic(img, s, cv2.ximgproc.SLICO)) for s in (8, 12, 16)}
variants.update({f"seeds{s}": (lambda img, s=s: seeds(img, s)) for s in (8, 12)})
for name, fn in variants.items():
    t = time.perf_counter(); fn(d["desk"]); fn(d["desk"]); el = (time.perf_counter() - t) / 2
    print(name, f"{el*1000:.0f} ms at 375x1242", flush=True)
    for k, img in d.items():
        out[f"{name}/{k}"] = (fn(img) + 1).astype(np.int32)  # 0 is 'no region' in bench.surfaces
np.savez_compressed(sys.argv[2], **out)
