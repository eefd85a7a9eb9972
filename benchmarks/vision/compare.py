#!/usr/bin/env python3
"""The ORB + homography relative-pose pipeline through OpenCV's Python bindings.

Reads a manifest (JSON: camera, options, pairs of PNG paths with altitude and heading) written
by `cargo bench -p vision --bench python_compare`, runs the same steps as the Rust crate's
`PipelineOptions { model: Homography, known_rotation: false }` on every pair `repeats` times,
and prints JSON: per pair the median time of the estimate (decoded images in memory, timing
from RGB to the world-axes estimate) and the estimate.
"""
import json
import math
import sys
import time

import cv2
import numpy as np


def estimate(orb, bf, pred_rgb, cur_rgb, K, altitude, heading, o):
    g1 = cv2.cvtColor(pred_rgb, cv2.COLOR_RGB2GRAY)
    g2 = cv2.cvtColor(cur_rgb, cv2.COLOR_RGB2GRAY)
    k1, d1 = orb.detectAndCompute(g1, None)
    k2, d2 = orb.detectAndCompute(g2, None)
    if d1 is None or d2 is None or len(k1) < 8 or len(k2) < 8:
        return None
    knn = bf.knnMatch(d1, d2, k=2)
    p1, p2 = [], []
    for pair in knn:
        if len(pair) < 2:
            continue
        m, n = pair
        if m.distance < o["ratio"] * n.distance:
            p1.append(k1[m.queryIdx].pt)
            p2.append(k2[m.trainIdx].pt)
    if len(p1) < 8:
        return None
    p1 = np.float32(p1)
    p2 = np.float32(p2)
    H, mask = cv2.findHomography(p1, p2, cv2.RANSAC, o["homography_ransac_px"], maxIters=2000, confidence=0.995)
    if H is None:
        return None
    n_sol, Rs, ts, ns = cv2.decomposeHomographyMat(H, K)
    best = None
    for R, t, n in zip(Rs, ts, ns):
        n = n.ravel()
        if n[2] <= 0.5:
            continue
        yaw = math.atan2(R[1, 0], R[0, 0])
        cost = (1.0 - n[2]) + 0.1 * abs((yaw + math.pi) % (2 * math.pi) - math.pi)
        d = altitude * n[2]
        c = -R.T @ (t.ravel() * d)
        if best is None or cost < best[0]:
            best = (cost, c)
    if best is None:
        return None
    c = best[1]
    f, s = -c[1], c[0]
    dx = f * math.cos(heading) + s * math.sin(heading)
    dy = f * math.sin(heading) - s * math.cos(heading)
    return dx, dy, int(mask.sum())


def main():
    manifest = json.load(open(sys.argv[1]))
    cam = manifest["camera"]
    fpx = (cam["width"] / 2) / math.tan(math.radians(cam["hfov_deg"]) / 2)
    K = np.array([[fpx, 0, cam["width"] / 2], [0, fpx, cam["height"] / 2], [0, 0, 1]], dtype=np.float64)
    o = manifest["options"]
    orb = cv2.ORB_create(o["max_features"], 1.2, 8, 31, 0, 2, cv2.ORB_HARRIS_SCORE, 31, 20)
    bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=False)
    cv2.setNumThreads(1)
    out = []
    for p in manifest["pairs"]:
        a = cv2.cvtColor(cv2.imread(p["pred"], cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        b = cv2.cvtColor(cv2.imread(p["cur"], cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        times = []
        result = None
        for _ in range(manifest["repeats"]):
            t0 = time.perf_counter()
            result = estimate(orb, bf, a, b, K, p["altitude"], p["heading_rad"], o)
            times.append(time.perf_counter() - t0)
        times.sort()
        entry = {"median_s": times[len(times) // 2]}
        if result is not None:
            entry.update({"dx": result[0], "dy": result[1], "inliers": result[2]})
        out.append(entry)
    json.dump({"opencv": cv2.__version__, "pairs": out}, sys.stdout)


if __name__ == "__main__":
    main()
