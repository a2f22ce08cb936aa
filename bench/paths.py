#!/usr/bin/env python3
"""Paths benchmark: rayfarm beside Mitsuba 3 (scalar_rgb, llvm_ad_rgb) on the bench Cornell scenes.

  target/bench/venv/bin/python bench/paths.py [--scenes cornell,cornell_glass] [--spp 16,64,256]
      [--ref-spp 2048] [--threads 2] [--renderers rayfarm,scalar_rgb,llvm_ad_rgb] [--repeat 1]

Run from the project root after the set-up in bench/README.md. For each scene it
  (a) writes the scene as pbrt-v4 with ../shared/bench/peers/to_pbrt.py (which maps Mitsuba's max depth
      and camera handedness to pbrt's) into target/bench/paths/<scene>/,
  (b) renders a reference once with Mitsuba llvm_ad_rgb, as two halves with seeds 1 and 2 (the timed
      renders use seed 0), cached under target/bench/paths/ref/; the halves also give the reference's
      own noise floor, relMSE(half_a, half_b) / 4, which every relMSE below contains,
  (c) for each spp renders with `rayfarm render` and with Mitsuba at that spp and thread count,
  (d) prints one table: seconds (render phase: rayfarm's own "s render", Mitsuba's render_s, which
      includes its JIT), ms per spp, M paths/s, relMSE (../shared/bench/metrics.py), the image mean
      against the reference's, and the ratios rayfarm / scalar_rgb.
It also checks that each image agrees with the reference in the mean per channel, and in orientation
(a mirrored image would keep the mean): disagreements are printed as FLAGS with per-channel means and
PNGs to look at. Results go to target/bench/paths/results.{jsonl,md}. Figures only; nothing asserts.
"""
import argparse
import json
import os
import re
import resource
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.environ.get("BENCH_SHARED", os.path.join(os.path.dirname(ROOT), "shared", "bench"))
sys.path.insert(0, SHARED)
sys.path.insert(0, os.path.join(SHARED, "peers"))
import common  # noqa: E402  (../shared/bench/peers/common.py: EXR and PNG I/O)
import metrics  # noqa: E402  (../shared/bench/metrics.py: the relMSE definition)

MITSUBA = ("scalar_rgb", "llvm_ad_rgb")
# rayfarm's warnings (stderr), printed once after the table: they often explain a wrong image.
WARNINGS = set()
# Largest |mean(test)/mean(ref) - 1| per channel that is taken as agreement. The noise of an image mean
# over 65,536 pixels is far below this at 16 spp and more; a bias of a few percent is a renderer bug.
MEAN_TOL = 0.02


def cpu_children():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run(cmd, log):
    """Runs cmd; returns (stdout, stderr, wall s, cpu s of the child). Exits with its output when it fails."""
    c0, t0 = cpu_children(), time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, cpu_children() - c0
    with open(log, "a") as f:
        f.write(f"$ {' '.join(cmd)}\n{p.stdout}{p.stderr}\n[rc {p.returncode}, {wall:.2f} s wall, {cpu:.2f} s cpu]\n")
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stdout[-2000:]}{p.stderr[-2000:]}")
    return p.stdout, p.stderr, wall, cpu


def mitsuba(args, scene, variant, spp, seed, out, log, sampler=None):
    """(render_s as the peer prints it, process wall s, cpu s of the render phase via mitsuba_cpu.py)."""
    cmd = [sys.executable, os.path.join(ROOT, "bench", "mitsuba_cpu.py"), "--scene", scene,
           "--spp", str(spp), "--threads", str(args.threads), "--variant", variant, "--seed", str(seed),
           "--sampler", sampler or args.mitsuba_sampler,
           "--out", out]
    stdout, _, wall, cpu = run(cmd, log)
    lines = stdout.splitlines()
    res = json.loads(next(l for l in lines if l.startswith("RESULT "))[7:])
    cpu_line = [l for l in lines if l.startswith("CPU ")]
    if cpu_line:
        cpu = json.loads(cpu_line[0][4:])["render_cpu_s"]
    return res["render_s"], wall, cpu


def rayfarm(args, pbrt, spp, out, log, extra=()):
    """(render s as rayfarm prints it, process wall s, process cpu s: parse and build are milliseconds).
    `spp` None leaves the count to `extra` (e.g. `--target-error`)."""
    # RGB transport: Mitsuba's variants here and Tungsten's references are RGB.
    cmd = [args.rayfarm, "render", pbrt, *(["--spp", str(spp)] if spp is not None else []),
           "--threads", str(args.threads), "--colour", "rgb", "-o", out, *extra]
    stdout, stderr, wall, cpu = run(cmd, log)
    m = re.search(r"([0-9.]+) s render", stdout)
    for line in stderr.splitlines():
        line = re.sub(r"\x1b\[[0-9;]*m", "", line)
        if "WARN" in line:
            WARNINGS.add(line.split("WARN", 1)[1].strip())
    return (float(m.group(1)) if m else wall), wall, cpu


def write_pbrt(spec, spp, sampler, rr_depth, path):
    """The spec as pbrt-v4 (../shared/bench/peers/to_pbrt.py), with rayfarm's `rrdepth` extension added to
    its Integrator line so that Russian roulette starts where the Mitsuba peer's does."""
    text = subprocess.run([sys.executable, os.path.join(SHARED, "peers", "to_pbrt.py"), spec, "--spp", str(spp),
                           "--sampler", sampler], capture_output=True, text=True, check=True).stdout
    lines = text.splitlines()
    at = [i for i, l in enumerate(lines) if l.startswith('Integrator "path"')]
    if len(at) != 1:
        sys.exit(f"to_pbrt.py wrote {len(at)} 'Integrator \"path\"' lines; cannot add rrdepth")
    lines[at[0]] += f' "integer rrdepth" [ {rr_depth} ]'
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def reference(args, scene, log):
    """The cached reference image and its own noise floor (expected relMSE it adds to any test)."""
    half = args.ref_spp // 2
    ref_dir = os.path.join(args.out, "ref")
    os.makedirs(ref_dir, exist_ok=True)
    halves = []
    for seed in (1, 2):
        p = os.path.join(ref_dir, f"{scene}_{half}spp_seed{seed}.exr")
        if not os.path.exists(p):
            print(f"  reference: {scene} {half} spp seed {seed} with llvm_ad_rgb ...", flush=True)
            mitsuba(args, scene, "llvm_ad_rgb", half, seed, p, log, sampler="independent")
        halves.append(common.read_exr(p).astype(np.float64))
    ref = 0.5 * (halves[0] + halves[1])
    path = os.path.join(ref_dir, f"{scene}_ref{2 * half}spp.exr")
    common.write_exr(path, ref)
    common.write_png_preview(path.replace(".exr", ".png"), ref)
    floor = metrics.compare(halves[0], halves[1], flip=False)["relmse"] / 4.0
    return ref, floor


def check(img, ref):
    """Mean and orientation against the reference: (relmse dict, means, list of flag strings)."""
    m = metrics.compare(img, ref, flip=False)
    flags = []
    ratio = m["mean_ratio_m1"]
    if any(abs(r) > MEAN_TOL for r in ratio):
        flags.append("mean differs by " + ", ".join(f"{c} {100 * r:+.2f}%" for c, r in zip("RGB", ratio)))
    for name, flipped in (("left-right", img[:, ::-1]), ("upside down", img[::-1])):
        if metrics.compare(flipped, ref, flip=False)["relmse"] < 0.5 * m["relmse"]:
            flags.append(f"image looks mirrored {name}")
    if m["n_nonfinite"]:
        flags.append(f"{m['n_nonfinite']} non-finite values")
    return m, img.reshape(-1, 3).mean(0), flags


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="cornell,cornell_glass")
    ap.add_argument("--spp", default="16,64,256")
    ap.add_argument("--ref-spp", type=int, default=2048, help="reference spp (two halves of ref-spp/2)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--renderers", default="rayfarm," + ",".join(MITSUBA))
    ap.add_argument("--mitsuba-sampler", default="independent",
                    help="sampler of the timed Mitsuba renders (the reference always uses independent)")
    ap.add_argument("--rayfarm-sampler", default="independent",
                    help="the pbrt file's sampler, e.g. sobol (independent matches Mitsuba's default)")
    ap.add_argument("--rr-depth", type=int, default=5,
                    help="rayfarm's rrdepth: first depth where Russian roulette may end a path "
                         "(peers/mitsuba_render.py sets Mitsuba's rr_depth to 5, counted the same way)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per cell; the fastest counts (shared machines)")
    ap.add_argument("--reuse", default="",
                    help="renderers whose timings and images of an earlier run (timings.json) are reused, e.g. "
                         "scalar_rgb,llvm_ad_rgb; the table says when each was measured")
    ap.add_argument("--rayfarm", default=os.path.join(ROOT, "target", "release", "rayfarm"))
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "bench", "paths"))
    args = ap.parse_args()
    renderers = args.renderers.split(",")
    spps = [int(s) for s in args.spp.split(",")]
    os.makedirs(args.out, exist_ok=True)
    log = os.path.join(args.out, "commands.log")
    if "rayfarm" in renderers and not os.path.exists(args.rayfarm):
        sys.exit(f"{args.rayfarm} missing: cargo build --release -p rayfarm-master (or --renderers without rayfarm)")

    reuse = args.reuse.split(",") if args.reuse else []
    cache_path = os.path.join(args.out, "timings.json")
    cache = json.load(open(cache_path)) if os.path.exists(cache_path) else {}
    rows, all_flags = [], []
    load0 = os.getloadavg()
    for scene in args.scenes.split(","):
        spec = common.scene_path(scene)
        film = common.load_scene(scene)["film"]
        pixels = film["width"] * film["height"]
        sdir = os.path.join(args.out, scene)
        os.makedirs(sdir, exist_ok=True)
        ref, floor = reference(args, scene, log)
        ref_mean = ref.reshape(-1, 3).mean(0)
        print(f"{scene}: reference {args.ref_spp} spp, mean RGB {np.round(ref_mean, 5).tolist()}, "
              f"its noise floor in relMSE {floor:.2e}", flush=True)
        for spp in spps:
            pbrt = os.path.join(sdir, f"{scene}_{spp}spp.pbrt")
            write_pbrt(spec, spp, args.rayfarm_sampler, args.rr_depth, pbrt)
            for r in renderers:
                label = r if r != "rayfarm" or args.rayfarm_sampler == "independent" else f"rayfarm-{args.rayfarm_sampler}"
                if r == "rayfarm" and args.rr_depth != 5:
                    label += f"-rr{args.rr_depth}"
                out = os.path.join(sdir, f"{label}_{spp}spp.exr")
                key = f"{scene}/{label}/{spp}spp/{args.threads}threads/" + (args.rayfarm_sampler if r == "rayfarm" else args.mitsuba_sampler)
                if r in reuse and key in cache and os.path.exists(out):
                    render_s, wall, cpu, when = (cache[key][k] for k in ("render_s", "wall_s", "cpu_s", "date"))
                else:
                    times = [rayfarm(args, pbrt, spp, out, log) if r == "rayfarm"
                             else mitsuba(args, scene, r, spp, 0, out, log) for _ in range(args.repeat)]
                    render_s, wall, cpu = (min(t[i] for t in times) for i in range(3))
                    when = time.strftime("%H:%M", time.gmtime())
                    cache[key] = {"render_s": render_s, "wall_s": wall, "cpu_s": cpu, "date": when,
                                  "load": os.getloadavg()[0]}
                    with open(cache_path, "w") as f:
                        json.dump(cache, f, indent=1)
                img = common.read_exr(out).astype(np.float64)
                common.write_png_preview(out.replace(".exr", ".png"), img)
                m, mean, flags = check(img, ref)
                for fl in flags:
                    all_flags.append(f"{scene} {label} {spp} spp: {fl}; mean RGB {np.round(mean, 5).tolist()} vs "
                                     f"reference {np.round(ref_mean, 5).tolist()}; see {out.replace('.exr', '.png')}")
                rows.append({"scene": scene, "renderer": label, "spp": spp, "render_s": render_s, "wall_s": wall,
                             "cpu_s": cpu, "ms_per_spp": 1e3 * render_s / spp, "cpu_ms_per_spp": 1e3 * cpu / spp,
                             "mpaths_s": pixels * spp / render_s / 1e6, "relmse": m["relmse"],
                             "relmse_floor": floor, "mean_rgb": mean.tolist(), "ref_mean_rgb": ref_mean.tolist(),
                             "mean_ratio_m1": m["mean_ratio_m1"], "threads": args.threads, "flags": flags,
                             "measured": when})
                print(f"  {label:12s} {spp:5d} spp  {render_s:8.2f} s  relMSE {m['relmse']:.3e}  "
                      f"mean {np.round(mean, 4).tolist()}", flush=True)
    load1 = os.getloadavg()
    table = format_table(rows, renderers, args, load0, load1)
    print("\n" + table)
    if WARNINGS:
        print("rayfarm warned:\n  " + "\n  ".join(sorted(WARNINGS)))
    if all_flags:
        print("FLAGS (an image disagrees with the reference):\n  " + "\n  ".join(all_flags))
    with open(os.path.join(args.out, "results.jsonl"), "a") as f:
        for row in rows:
            f.write(json.dumps({"date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **row}) + "\n")
    with open(os.path.join(args.out, "results.md"), "w") as f:
        f.write(table + "\n" + ("\nrayfarm warned:\n- " + "\n- ".join(sorted(WARNINGS)) + "\n" if WARNINGS else "")
                + ("\nFLAGS:\n- " + "\n- ".join(all_flags) + "\n" if all_flags else ""))


def format_table(rows, renderers, args, load0, load1):
    """Markdown: one row per render; ratios against scalar_rgb at the same scene and spp."""
    by = {(r["scene"], r["renderer"], r["spp"]): r for r in rows}
    lines = [f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores, "
             f"{args.threads} threads, reference {args.ref_spp} spp (Mitsuba llvm_ad_rgb); "
             f"load average {load0[0]:.1f} at start, {load1[0]:.1f} at end. "
             "s: render phase, wall; cpu s: render phase, all threads; ref floor: the reference's own noise.",
             "",
             "| scene | renderer | spp | measured (UTC) | s | ms/spp | M paths/s | cpu s | cpu ms/spp | relMSE | relMSE − ref floor "
             "| mean ÷ ref − 1 (R G B, %) | ms/spp ÷ scalar (wall, cpu) | relMSE ÷ scalar |",
             "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|"]
    for r in rows:
        s = by.get((r["scene"], "scalar_rgb", r["spp"]))
        vs = s is not None and r["renderer"] != "scalar_rgb"
        tr = f"{r['ms_per_spp'] / s['ms_per_spp']:.2f}, {r['cpu_ms_per_spp'] / s['cpu_ms_per_spp']:.2f}" if vs else ""
        er = f"{r['relmse'] / s['relmse']:.2f}" if vs else ""
        bias = " ".join(f"{100 * x:+.2f}" for x in r["mean_ratio_m1"])
        lines.append(f"| {r['scene']} | {r['renderer']} | {r['spp']} | {r['measured']} | {r['render_s']:.2f} | {r['ms_per_spp']:.1f} "
                     f"| {r['mpaths_s']:.2f} | {r['cpu_s']:.2f} | {r['cpu_ms_per_spp']:.1f} | {r['relmse']:.2e} "
                     f"| {r['relmse'] - r['relmse_floor']:.2e} | {bias} | {tr} | {er} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
