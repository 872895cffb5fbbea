"""Adapt a model to your camera: fine-tune it on your own rectified pairs, without ground truth.

    python -m export.adapt PAIRS/ -o adapted/ [--from MODEL.pt] [--minutes 10] [--holdout K]
    stereo-disp left.png right.png --model adapted/iresnet-eighth-i2.onnx

The labels are the pairs' own: SGBM's left-right-consistent matches (as Tonioni et al.,
"Unsupervised Adaptation for Deep Stereo", ICCV 2017, use a classical method's confident
disparities), with the photometric loss (the left view rebuilt from the right, as MADNet
adapts online) and edge-aware smoothness where SGBM has none, and an anchor to the starting
model's own estimates there, so that what it knew is not forgotten; halfway (a second round)
the anchor becomes the adapted model's own left-right-consistent estimates.  The learning
rate falls along a cosine to 0 over the time budget.  The recipe's defaults were chosen by
measurement (docs/experiments.md, "Adapting to a camera").

OUT_DIR receives the adapted checkpoint (adapted.pt), its graphs i1/i2/i3 (metadata: adapted
from which model, on how many pairs, steps, minutes, losses and weights) and report.json: the
proxies before and after on the held-out and the adapted pairs (and EPE / bad-2 where ground
truth lies beside a pair), of the network and of `--method sgbm-fused` with it.  Ctrl-C
saves and leaves usable graphs; --resume goes on.

The rooms: recipe.py (the run's recipe and a pair in memory), labels.py (the pairs and
SGBM's labels), network.py (the model loaded and run), rounds.py (crops, loss, the training
steps), report.py (the proxies before and after), outputs.py (checkpoint and graphs),
command.py (the command, as its steps).
"""
from export.adapt.command import adapt, main, parse_args
from export.adapt.labels import (ground_truth_beside, input_pairs, own_consistent_anchor,
                                 read_pairs, sgbm_labels)
from export.adapt.outputs import save
from export.adapt.recipe import AdaptError, AdaptPair, AdaptRecipe, scheduled_lr
from export.adapt.report import pair_proxies, predict_proxies, report_table
from export.adapt.rounds import adaptation_loss, begin_second_round, random_crop

__all__ = ["adapt", "main", "parse_args", "ground_truth_beside", "input_pairs",
           "own_consistent_anchor", "read_pairs", "sgbm_labels", "save", "AdaptError",
           "AdaptPair", "AdaptRecipe", "scheduled_lr", "pair_proxies", "predict_proxies",
           "report_table", "adaptation_loss", "begin_second_round", "random_crop"]
