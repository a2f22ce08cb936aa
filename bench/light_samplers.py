#!/usr/bin/env python3
"""The Integrator's `lightsampler` on Bitterli's scenes: rayfarm renders each scene once per light
sampler ("bvh", pbrt-v4's default; "power"; "uniform") at equal spp, and each render's error against
pbrt-v4's is printed (relMSE and mean bias per channel), beside pbrt-v4's own render at the same spp
against the same reference (what pbrt-v4's default sampler achieves).

  /work/main/target/bench/venv/bin/python bench/light_samplers.py [--scenes staircase2,classroom]
      [--spp 16] [--threads 2] [--bench /work/main/target/bench/pbrt_scenes]

The scene copies and pbrt-v4's renders are pbrt_scenes.py's (its --bench folder: the `scene-WxH.pbrt`
it wrote per scene and its pbrt-cache/, keyed by the copy's sha256, size, spp and threads); the
reference is the cache's render at the most spp. Each variant (the copy with `"string lightsampler"`
added to its Integrator) is written under target/bench/light_samplers/<scene>/ beside links to the
scene folder's models/ and textures/. relMSE is the mean over pixels and channels of
(x − ref)² / (ref² + 0.01); the reference's own noise adds the same to every rayfarm row. pbrt-v4's
row, where the cache has its render at --spp, is shown for scale only: its samples are the
reference's first ones (same sampler, same seed), so its error against it is too low.
Figures only; nothing asserts.
"""
import argparse
import glob
import os
import re
import sys

import numpy as np

import pbrt_util as pu

SCENES = os.path.join(os.path.dirname(pu.ROOT), "shared", "scenes", "bitterli")
OUT = os.path.join(pu.ROOT, "target", "bench", "light_samplers")
SAMPLERS = ["bvh", "power", "uniform"]


def rel_mse(x, ref):
    return float(np.mean((x - ref) ** 2 / (ref ** 2 + 0.01)))


def bias(x, ref):
    return [100.0 * (x[..., c].mean() - ref[..., c].mean()) / ref[..., c].mean() for c in range(3)]


def cached(bench, text, size, spp):
    found = glob.glob(os.path.join(bench, "pbrt-cache", f"{pu.sha256_text(text)[:16]}_{size}_{spp}spp_*t.exr"))
    return found[0] if found else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", default="staircase2,classroom")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--bench", default=os.path.join(os.path.dirname(pu.ROOT), "main", "target", "bench",
                                                     "pbrt_scenes"))
    ap.add_argument("--rayfarm", default=pu.RAYFARM)
    ap.add_argument("--seeds", default="0", help="comma-separated sampler seeds: one render each, "
                    "relMSE averaged over them")
    ap.add_argument("--timeout", type=float, default=900)
    ap.add_argument("--ref", action="append", default=[],
                    help="SCENE=EXR: a pbrt-v4 render of the copy to use as that scene's reference "
                         "instead of the cache's (same size; say its spp in the name as _NNNspp)")
    args = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    log = os.path.join(OUT, "commands.log")
    rows = []
    for scene in args.scenes.split(","):
        copies = glob.glob(os.path.join(args.bench, scene, "scene-*x*.pbrt"))
        if len(copies) != 1:
            sys.exit(f"{scene}: expected one scene-WxH.pbrt in {args.bench}/{scene}, found {copies}")
        text = open(copies[0]).read()
        size = re.search(r"scene-(\d+x\d+)\.pbrt", copies[0]).group(1)
        refs = sorted(glob.glob(os.path.join(args.bench, "pbrt-cache",
                                             f"{pu.sha256_text(text)[:16]}_{size}_*spp_*t.exr")),
                      key=lambda p: int(re.search(r"_(\d+)spp_", p).group(1)))
        if not refs and scene not in dict(r.split("=", 1) for r in args.ref):
            sys.exit(f"{scene}: no pbrt-v4 render of the copy in {args.bench}/pbrt-cache")
        given = dict(r.split("=", 1) for r in args.ref)
        ref_path = given.get(scene) or refs[-1]
        ref_spp = int(re.search(r"_?(\d+)spp", ref_path).group(1))
        ref = pu.read_exr(ref_path)
        d = os.path.join(OUT, scene)
        os.makedirs(d, exist_ok=True)
        src = os.path.join(SCENES, scene)
        for entry in os.listdir(src):
            link = os.path.join(d, entry)
            if os.path.isdir(os.path.join(src, entry)) and not os.path.lexists(link):
                os.symlink(os.path.join(src, entry), link)
        same = cached(args.bench, text, size, args.spp)
        if same and args.spp < ref_spp:
            img = pu.read_exr(same)
            rows.append((scene, "pbrt-v4 (bvh; the reference's first samples)", rel_mse(img, ref),
                         bias(img, ref), None))
        for sampler in SAMPLERS:
            variant, n = re.subn(r'^(Integrator "[a-z]+")', rf'\1 "string lightsampler" "{sampler}"', text,
                                 count=1, flags=re.M)
            if n != 1:
                sys.exit(f"{scene}: no Integrator line")
            path = os.path.join(d, f"scene-{sampler}.pbrt")
            open(path, "w").write(variant)
            errs, biases, secs = [], [], []
            for seed in args.seeds.split(","):
                exr = os.path.join(d, f"rayfarm-{sampler}-{args.spp}spp-seed{seed}.exr")
                cmd = [args.rayfarm, "render", path, "--spp", str(args.spp), "--threads",
                       str(args.threads), "--seed", seed, "-o", exr]
                rc, out, err, wall, cpu = pu.run(cmd, log, args.timeout, cwd=d)
                if rc != 0:
                    sys.exit(f"{scene} {sampler}: rayfarm failed: {err[-2000:]}")
                secs.append(pu.rayfarm_timing(out)[0] or 0.0)
                img = pu.read_exr(exr)
                errs.append(rel_mse(img, ref))
                biases.append(bias(img, ref))
            render_s = sum(secs) / len(secs)
            rows.append((scene, f"rayfarm {sampler}", sum(errs) / len(errs),
                         list(np.mean(biases, axis=0)), render_s))
        print(f"{scene} {size}: reference pbrt-v4 {ref_spp} spp ({os.path.basename(ref_path)})", flush=True)
    print(f"\nseeds {args.seeds} (rayfarm rows: means over them)")
    print(f"\n| scene | renderer, lightsampler | spp | relMSE | bias R G B (%) | render s |")
    print("|---|---|---|---|---|---|")
    for scene, label, e, b, s in rows:
        bs = " ".join(f"{x:+.1f}" for x in b)
        print(f"| {scene} | {label} | {args.spp} | {e:.3e} | {bs} | {'' if s is None else f'{s:.2f}'} |")


if __name__ == "__main__":
    main()
