#!/usr/bin/env python3
"""The zero-motion baseline of a test split: the errors of answering every pair with the
identity pose (no localization at all), from the manifest's ground truth alone.

  identity_baseline.py WORLD_DIR [N]     # WORLD_DIR holds manifest.txt and calibration.json

Prints RMS dx, dy (m), dtheta (deg) in the vehicle frame and the success rate (within 0.25 m
and 2 deg) over the first N test pairs (all by default), as noctua eval reports them for a
method: a row of Table 1 that is not below these numbers has not learned to localize.
dx, dy are the vehicle-frame translation and dtheta its yaw (for the identity estimate the
error xi = log(T_gt_v) has these as its x, y and yaw to first order).
tools/results/report.py imports test_motions() for its zero-motion rows.
"""
import json
import math
import os
import sys

import numpy as np


def test_motions(world):
    """{sample id: (x m, y m, yaw deg)} of every test pair, in manifest order: the vehicle-frame
    motion, which is the identity estimate's error."""
    T_sv = np.array(json.load(open(os.path.join(world, "calibration.json")))["T_sv"]).reshape(4, 4)
    T_vs = np.linalg.inv(T_sv)
    motions = {}
    with open(os.path.join(world, "manifest.txt")) as f:
        for line in f:
            if not line.startswith("test,"):
                continue
            r = line.strip().split(",")
            T_ts = np.array([float(v) for v in r[6:22]]).reshape(4, 4)  # camera frame, p_t = T p_s
            T_v = T_vs @ T_ts @ T_sv
            motions[int(r[1])] = (T_v[0, 3], T_v[1, 3],
                                  math.degrees(math.atan2(T_v[1, 0], T_v[0, 0])))
    return motions


def main():
    world = sys.argv[1]
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    rows = list(test_motions(world).values())
    rows = rows[:n] if n > 0 else rows
    ok = sum(1 for x, y, yaw in rows if math.hypot(x, y) <= 0.25 and abs(yaw) <= 2.0)
    rms = lambda i: math.sqrt(sum(r[i] ** 2 for r in rows) / len(rows))
    print(f"{world}: {len(rows)} test pairs, identity pose: dx {rms(0):.3f} m, dy {rms(1):.3f} m, "
          f"dtheta {rms(2):.2f} deg, success {100 * ok / len(rows):.1f}%")


if __name__ == "__main__":
    main()
