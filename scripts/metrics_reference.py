#!/usr/bin/env python3
"""The paper's metrics computed with NumPy on fixed numbers, for n2p's evaluate tests:
writes nodes/kinds/tests/fixtures/metrics_reference.json.

    python3 scripts/metrics_reference.py > nodes/kinds/tests/fixtures/metrics_reference.json
"""
import itertools
import json

import numpy as np

truth = np.array([0.45, 2.3, 12.0, 0.08, 55.0, 7.5])
low = np.array([0.2, 1.0, 30.0, 0.001, 80.0, 5.0])
high = np.array([0.9, 2.0, 50.0, 0.003, 160.0, 11.0])
pred = np.clip((low + high) / 2.0, 0.01, 100.0)  # the centre of the range, clamped as the paper states
ade = np.abs(truth - pred)
alde = np.abs(np.log(truth) - np.log(pred))
ape = np.abs(truth - pred) / truth
mnre = np.minimum(truth / pred, pred / truth)

# PRA over per-point values (ties in the measurement are skipped; a predicted tie disagrees).
measured = np.array([0.2, 0.5, 0.5, 0.9, 0.1, 0.35, 0.6])
predicted = np.array([0.25, 0.45, 0.6, 0.7, 0.3, 0.3, 0.6])
pairs = right = 0
for i, j in itertools.combinations(range(len(measured)), 2):
    m = measured[i] - measured[j]
    if m == 0:
        continue
    pairs += 1
    p = predicted[i] - predicted[j]
    right += int(p != 0 and (p > 0) == (m > 0))

out = {
    "truth": truth.tolist(), "low": low.tolist(), "high": high.tolist(),
    "ade": float(ade.mean()), "alde": float(alde.mean()), "ape": float(ape.mean()), "mnre": float(mnre.mean()),
    "per_object_ade": ade.tolist(),
    "measured": measured.tolist(), "predicted": predicted.tolist(), "pra": right / pairs,
}
print(json.dumps(out, indent=1))
