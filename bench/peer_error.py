#!/usr/bin/env python3
"""Error against time: rayfarm (sobol and independent sampler, adaptive to a target error, and
`--integrator causticpath`) beside Mitsuba 3 (llvm_ad_rgb, scalar_rgb).

  target/bench/venv/bin/python bench/peer_error.py [--scenes cornell,cornell_glass] [--spp 16,64,256]
      [--threads 2] [--target 1e-3] [--ref-dir target/bench/paths] [--targets 0.4,0.2,0.1 --max-spp 4096]

Run from the project root after the set-up in bench/README.md. Built on bench/paths.py (same scene
conversion, same reference and its cache, same ways of running each renderer); for each scene it
  (a) writes the scene as pbrt-v4 twice, `Sampler "sobol"` and `Sampler "independent"`,
  (b) takes the reference from paths.py's cache under --ref-dir/ref (renders it there when missing),
  (c) renders every renderer at every spp with --threads threads (rayfarm-adaptive instead renders with
      `--target-error`, the k-th value of --targets in the k-th spp column, and its spp is its own),
  (d) prints, per scene:
      - at equal sample counts: render seconds (wall and CPU) and relMSE, for every renderer;
      - at equal time: each renderer's relMSE at the wall time llvm_ad_rgb took for the largest spp,
        interpolated on its own log-log curve of relMSE against wall seconds, and the same in CPU
        seconds (on a machine shared with other work the CPU figures are the ones to compare);
      - the time to reach relMSE = --target (default 1e-3), interpolated the same way (wall and CPU),
        with "(extrapolated)" where the target lies outside the measured range.
relMSE is ../shared/bench/metrics.py's; "net" columns subtract the reference's own noise floor
(relMSE(half₁, half₂)/4, which every measured relMSE contains), and the time to the target uses the net
value, since a floor at or above the target would make it unreachable. Results go to
target/bench/peer_error/results.{md,jsonl}; `--table-only` rebuilds the tables from the newest rows
of results.jsonl without rendering. Figures only; nothing asserts.
"""
import argparse
import json
import math
import os
import sys
import time
import types

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import paths  # noqa: E402  (bench/paths.py: conversion, reference, runners)

RENDERERS = ("llvm_ad_rgb", "scalar_rgb", "rayfarm-sobol", "rayfarm-independent", "rayfarm-adaptive",
             "rayfarm-caustics")


def loglog_at(xs, ys, x):
    """y at x on the piecewise-linear curve through (log xs, log ys), xs ascending; the end segments
    extend the curve outside the range. Returns (y, extrapolated)."""
    pts = [(math.log(a), math.log(b)) for a, b in zip(xs, ys) if a > 0 and b > 0]
    if len(pts) < 2:
        return float("nan"), True
    pts.sort()
    lx = math.log(x)
    i = next((k for k in range(1, len(pts)) if pts[k][0] >= lx), len(pts) - 1)
    (x0, y0), (x1, y1) = pts[i - 1], pts[i]
    if x1 == x0:
        return math.exp(y0), True
    y = y0 + (y1 - y0) * (lx - x0) / (x1 - x0)
    return math.exp(y), not (pts[0][0] <= lx <= pts[-1][0])


def time_to(times, errors, target):
    """Time at which the log-log curve of error against time reaches `target`: the curve is read with
    the axes swapped (time against error), error descending along it."""
    pairs = sorted((e, t) for t, e in zip(times, errors) if e > 0 and t > 0)
    if len(pairs) < 2:
        return float("nan"), True
    return loglog_at([p[0] for p in pairs], [p[1] for p in pairs], target)


def render(args, scene, renderer, spp, sdir, spec, log):
    """(render wall s, cpu s) of one render, and the EXR path."""
    out = os.path.join(sdir, f"{renderer}_{spp}spp.exr")
    if renderer == "rayfarm-adaptive":
        # The k-th spp column is the k-th target error: the render decides its own spp.
        target = args.targets[sorted(args.spp_list).index(spp)]
        pbrt = os.path.join(sdir, f"{scene}_sobol_adaptive.pbrt")
        paths.write_pbrt(spec, args.max_spp, "sobol", args.rr_depth, pbrt)
        extra = ["--target-error", str(target), "--max-spp", str(args.max_spp)]
        render_s, _, cpu = paths.rayfarm(args, pbrt, None, out, log, extra=extra)
    elif renderer == "rayfarm-caustics":
        # Sobol', and the caustics from progressive photon maps (`Integrator "causticpath"`).
        pbrt = os.path.join(sdir, f"{scene}_sobol_{spp}spp.pbrt")
        paths.write_pbrt(spec, spp, "sobol", args.rr_depth, pbrt)
        extra = ["--integrator", "causticpath"]
        render_s, _, cpu = paths.rayfarm(args, pbrt, spp, out, log, extra=extra)
    elif renderer.startswith("rayfarm-"):
        sampler = renderer.split("-", 1)[1]
        pbrt = os.path.join(sdir, f"{scene}_{sampler}_{spp}spp.pbrt")
        paths.write_pbrt(spec, spp, sampler, args.rr_depth, pbrt)
        render_s, _, cpu = paths.rayfarm(args, pbrt, spp, out, log)
    else:
        render_s, _, cpu = paths.mitsuba(args, scene, renderer, spp, 0, out, log)
    return render_s, cpu, out


def mean_spp(exr):
    """Mean samples per pixel from the EXR's `spp` layer (rayfarm's); None for images without one."""
    try:
        import OpenEXR
        import Imath
        f = OpenEXR.InputFile(exr)
        if "spp" not in f.header()["channels"]:
            return None
        return float(np.frombuffer(f.channel("spp", Imath.PixelType(Imath.PixelType.FLOAT)), np.float32).mean())
    except ImportError:
        return None


def fmt_t(v, extrapolated):
    return "n/a" if not math.isfinite(v) else f"{v:.2f}{' (extrapolated)' if extrapolated else ''}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="cornell,cornell_glass")
    ap.add_argument("--spp", default="16,64,256")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--renderers", default=",".join(RENDERERS))
    ap.add_argument("--target", type=float, default=1e-3, help="relMSE whose time to reach is reported")
    ap.add_argument("--ref-spp", type=int, default=2048, help="reference spp, as paths.py's --ref-spp")
    ap.add_argument("--ref-dir", default=os.path.join(paths.ROOT, "target", "bench", "paths"),
                    help="paths.py's output dir, whose ref/ caches the references")
    ap.add_argument("--rr-depth", type=int, default=5, help="rayfarm's rrdepth, as paths.py's")
    ap.add_argument("--rayfarm", default=os.path.join(paths.ROOT, "target", "release", "rayfarm"))
    ap.add_argument("--out", default=os.path.join(paths.ROOT, "target", "bench", "peer_error"))
    ap.add_argument("--targets", default="0.4,0.2,0.1",
                    help="rayfarm-adaptive's --target-error per spp column (as many as --spp), in the "
                         "order of ascending spp")
    ap.add_argument("--max-spp", type=int, default=4096, help="rayfarm-adaptive's --max-spp")
    ap.add_argument("--spp-of", action="append", default=[], metavar="RENDERER=LIST",
                    help="this renderer renders these spp instead of --spp (repeatable), e.g. "
                         "rayfarm-caustics=32,64,128 beside llvm_ad_rgb at 512,1024,2048: each curve "
                         "then covers its own time to the target")
    ap.add_argument("--table-only", action="store_true", help="tables from results.jsonl; no rendering")
    args = ap.parse_args()
    if args.table_only:
        return table_only(args)
    args.mitsuba_sampler = "independent"
    renderers = args.renderers.split(",")
    spps = sorted(int(s) for s in args.spp.split(","))
    args.spp_list = spps
    spp_of = {}
    for item in args.spp_of:
        name, _, values = item.partition("=")
        spp_of[name] = sorted(int(v) for v in values.split(","))
    args.targets = [float(t) for t in args.targets.split(",")]
    if "rayfarm-adaptive" in renderers and len(args.targets) != len(spps):
        sys.exit(f"--targets has {len(args.targets)} values, --spp {len(spps)}: one target per column")
    os.makedirs(args.out, exist_ok=True)
    log = os.path.join(args.out, "commands.log")
    if any(r.startswith("rayfarm") for r in renderers) and not os.path.exists(args.rayfarm):
        sys.exit(f"{args.rayfarm} missing: cargo build --release -p rayfarm-master")

    load0 = os.getloadavg()
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    sections, rows = [], []
    for scene in args.scenes.split(","):
        spec = paths.common.scene_path(scene)
        sdir = os.path.join(args.out, scene)
        os.makedirs(sdir, exist_ok=True)
        ref_args = types.SimpleNamespace(**{**vars(args), "out": args.ref_dir})
        ref, floor = paths.reference(ref_args, scene, log)
        print(f"{scene}: reference {args.ref_spp} spp, noise floor {floor:.2e}", flush=True)
        curves = {}
        for r in renderers:
            for spp in spp_of.get(r, spps):
                render_s, cpu, out = render(args, scene, r, spp, sdir, spec, log)
                img = paths.common.read_exr(out).astype(np.float64)
                m, _, flags = paths.check(img, ref)
                row = {"scene": scene, "renderer": r, "spp": spp, "render_s": render_s, "cpu_s": cpu,
                       "mean_spp": mean_spp(out),
                       "relmse": m["relmse"], "relmse_net": m["relmse"] - floor, "floor": floor,
                       "mean_ratio_m1": m["mean_ratio_m1"], "flags": flags, "threads": args.threads}
                rows.append(row)
                curves.setdefault(r, []).append(row)
                print(f"  {r:20s} {spp:5d} spp  {render_s:8.2f} s  cpu {cpu:8.2f} s  relMSE {m['relmse']:.3e}"
                      + (f"  FLAGS {flags}" if flags else ""), flush=True)
        columns = sorted({spp for c in curves.values() for spp in (x["spp"] for x in c)})
        sections.append(scene_section(scene, floor, columns, renderers, curves, args.target))
    load1 = os.getloadavg()
    head = (f"{started}, {os.cpu_count()} cores, {args.threads} threads per renderer, reference {args.ref_spp} spp "
            f"(Mitsuba llvm_ad_rgb, independent); load average {load0[0]:.1f} at start, {load1[0]:.1f} at end. "
            "s: render phase, wall (rayfarm's \"s render\", Mitsuba's render_s incl. JIT); cpu s: all threads.")
    text = head + "\n\n" + "\n\n".join(sections)
    print("\n" + text)
    with open(os.path.join(args.out, "results.md"), "w") as f:
        f.write(text + "\n")
    with open(os.path.join(args.out, "results.jsonl"), "a") as f:
        for row in rows:
            f.write(json.dumps({"date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **row}) + "\n")


def table_only(args):
    """Prints the tables of the newest row per (scene, renderer, spp) in results.jsonl."""
    newest = {}
    with open(os.path.join(args.out, "results.jsonl")) as f:
        for line in f:
            r = json.loads(line)
            newest[(r["scene"], r["renderer"], r["spp"])] = r
    renderers = args.renderers.split(",")
    sections = []
    for scene in args.scenes.split(","):
        rows = [r for (s, _, _), r in sorted(newest.items()) if s == scene and r["renderer"] in renderers]
        spps = sorted({r["spp"] for r in rows})
        curves = {n: sorted((r for r in rows if r["renderer"] == n), key=lambda r: r["spp"]) for n in renderers}
        floor = rows[0]["floor"]
        sections.append(scene_section(scene, floor, spps, renderers, curves, args.target))
    when = sorted(r["date"] for r in newest.values())
    print(f"from {os.path.join(args.out, 'results.jsonl')}, rows written {when[0]} to {when[-1]}\n\n"
          + "\n\n".join(sections))


def scene_section(scene, floor, spps, renderers, curves, target):
    """Markdown for one scene: equal spp, equal time, time to the target."""
    lines = [f"### {scene} (reference noise floor {floor:.2e})", "", "Equal samples (wall s, cpu s, relMSE; rayfarm-adaptive: "
             "one --targets value per column, its mean spp in brackets):", "",
             "| renderer | " + " | ".join(f"{s} spp" for s in spps) + " |",
             "|---|" + "---|" * len(spps)]
    for r in renderers:
        by_spp = {c["spp"]: c for c in curves[r]}
        cells = [(f"{c['render_s']:.2f}, {c['cpu_s']:.2f}, {c['relmse']:.2e}"
                  + (f" ({c['mean_spp']:.0f} spp)" if r == "rayfarm-adaptive" and c.get("mean_spp") else ""))
                 if (c := by_spp.get(s)) else "–"
                 for s in spps]
        lines.append(f"| {r} | " + " | ".join(cells) + " |")
    budget_from = "llvm_ad_rgb" if "llvm_ad_rgb" in curves else renderers[0]
    budget, budget_cpu = curves[budget_from][-1]["render_s"], curves[budget_from][-1]["cpu_s"]
    lines += ["", f"Equal time (what {budget_from} took for {curves[budget_from][-1]['spp']} spp: {budget:.2f} s wall, {budget_cpu:.2f} s "
                  f"cpu), and time to relMSE {target:g} (net of the floor):", "",
              "| renderer | relMSE at equal wall time | relMSE at equal cpu time | wall s to target "
              "| cpu s to target |", "|---|---:|---:|---:|---:|"]
    x_ = lambda flag: " (extrapolated)" if flag else ""
    for r in renderers:
        c = curves[r]
        t, cpu = [x["render_s"] for x in c], [x["cpu_s"] for x in c]
        e, net = [x["relmse"] for x in c], [max(x["relmse_net"], 1e-12) for x in c]
        at, at_x = loglog_at(t, e, budget)
        atc, atc_x = loglog_at(cpu, e, budget_cpu)
        tw, tw_x = time_to(t, net, target)
        tc, tc_x = time_to(cpu, net, target)
        lines.append(f"| {r} | {at:.2e}{x_(at_x)} | {atc:.2e}{x_(atc_x)} | {fmt_t(tw, tw_x)} | {fmt_t(tc, tc_x)} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
