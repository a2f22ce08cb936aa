#!/usr/bin/env python3
"""How much could any split of a sample budget over tiles lower the mean relMSE? The ceiling of what
adaptive sampling can do for the peer benchmark's figure, measured from two independent renders.

  target/bench/venv/bin/python bench/allocation_gain.py A.exr B.exr REF.exr --spp N [--tiles 1,2,4,8,16]

A and B: two renders of the same scene at N samples per pixel by independent samplers or seeds (for
instance peer_error.py's `rayfarm-sobol_2048spp.exr` and `llvm_ad_rgb_2048spp.exr`); REF: a reference
of far more samples. Per pixel, e = (x − ref)² / (ref² + 0.01) · N is a one-render estimate of the
per-sample relative variance (the term ../shared/bench/metrics.py's relMSE averages). For T-pixel
tiles, with vᵢ a tile's mean e, the least mean error a budget can buy gives tile i samples ∝ √vᵢ
(Cauchy–Schwarz), against uniform sampling's ∝ 1. The gain printed is mean error (uniform) ÷ mean
error (√v allocation) at equal samples, cross-validated: the allocation is read from one render's map
and the error measured on the other's, both ways (a map read from the render it is judged on flatters
itself, most at T = 1, where one render's e is mostly its own noise). Ray cost per sample is taken as
equal across tiles. Figures only; nothing asserts.
"""
import argparse
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.environ.get("BENCH_SHARED", os.path.join(os.path.dirname(ROOT), "shared", "bench"))
sys.path.insert(0, os.path.join(SHARED, "peers"))
from common import read_exr  # noqa: E402  (../shared/bench/peers/common.py)

EPS = 0.01


def error_map(path, ref, spp):
    """Per-pixel per-sample relative variance estimate of one render, channels averaged."""
    x = np.asarray(read_exr(path), dtype=np.float64)[..., :3]
    x = np.where(np.isfinite(x), x, 0.0)
    return ((x - ref) ** 2 / (ref ** 2 + EPS)).mean(axis=2) * spp


def by_tile(e, t):
    """Each pixel's tile mean of `e`, for t × t tiles (edges cropped to whole tiles)."""
    h, w = (e.shape[0] // t) * t, (e.shape[1] // t) * t
    m = e[:h, :w].reshape(h // t, t, w // t, t).mean(axis=(1, 3))
    return np.repeat(np.repeat(m, t, axis=0), t, axis=1), (h, w)


def gain(alloc_from, judged_on, t):
    """Uniform error over √v-allocated error, the allocation read from `alloc_from`."""
    v, (h, w) = by_tile(alloc_from, t)
    n = np.sqrt(v) + 1e-12
    n /= n.mean()
    e = judged_on[:h, :w]
    return e.mean() / (e / n).mean()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("reference")
    ap.add_argument("--spp", type=int, required=True, help="samples per pixel of A and B")
    ap.add_argument("--tiles", default="1,2,4,8,16,32", help="tile edges in pixels")
    args = ap.parse_args()
    ref = np.asarray(read_exr(args.reference), dtype=np.float64)[..., :3]
    ea, eb = error_map(args.a, ref, args.spp), error_map(args.b, ref, args.spp)
    print(f"relMSE: A {ea.mean() / args.spp:.3e}, B {eb.mean() / args.spp:.3e} at {args.spp} spp")
    print("tile px | gain, map from A judged on B | from B on A")
    for t in (int(s) for s in args.tiles.split(",")):
        print(f"{t:7d} | {gain(ea, eb, t):27.2f} | {gain(eb, ea, t):.2f}")


if __name__ == "__main__":
    main()
