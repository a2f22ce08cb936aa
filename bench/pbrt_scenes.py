#!/usr/bin/env python3
"""Bitterli's scenes (pbrt-v4 conversion) rendered by rayfarm and by pbrt-v4 at one size and spp.

  target/bench/venv/bin/python bench/pbrt_scenes.py [--divisor 8] [--spp 64] [--threads 2]
      [--scenes coffee,teapot] [--mode default] [--mode rgb="--colour rgb"] [--rayfarm-arg=--seed=1]

Run from the project root (release binary: `cargo build --release -p rayfarm-master`; pbrt-v4:
../shared/tools/pbrt-v4/setup.sh, or the main checkout's copy). For each scene folder of
../shared/scenes/bitterli/ it
  (a) writes a copy of the scene at the Tungsten reference's size ÷ --divisor (`scene-v4-eighth.pbrt`
      as the base where the folder has one: it has the converter's lowered maxdepth restored; else
      `scene-v4.pbrt`), with `"bool savefp16" false`, into target/bench/pbrt_scenes/<scene>/ beside
      links to the folder's models/ and textures/, so relative paths resolve as in the original;
  (b) renders it with pbrt-v4 (`--nthreads T --spp S`), cached in target/bench/pbrt_scenes/pbrt-cache/
      by (sha256 of the written file, size, spp, threads): a rerun renders only rayfarm;
  (c) renders it with `rayfarm render --spp S --threads T` once per --mode (LABEL or LABEL=ARGS: the
      ARGS are passed to rayfarm, e.g. a transport flag once rayfarm has one; --rayfarm-arg adds
      arguments to every mode);
  (d) prints one Markdown table: accepted or refused, warnings, mean bias per channel against pbrt-v4
      and against Tungsten's image box-filtered to the size (and pbrt-v4's own against Tungsten), the
      share of an 8×8 grid of cells whose mean (over the cell's pixels and R, G, B) is within 5% of
      pbrt-v4's, and both renderers' render seconds and M samples/s at equal spp and threads, with the
      ratio of the two processes' CPU seconds beside (the figure that survives a loaded host); then each
      scene's refusal and first warnings in full (rayfarm's warning about the copy's savefp16 left out).
Results: target/bench/pbrt_scenes/results.{md,jsonl}; every command with its output in commands.log.
Figures only; nothing asserts.
"""
import argparse
import json
import os
import shlex
import sys
import time

import numpy as np

import pbrt_util as pu

SCENES = os.path.join(os.path.dirname(pu.ROOT), "shared", "scenes", "bitterli")
OUT = os.path.join(pu.ROOT, "target", "bench", "pbrt_scenes")
GRID = 8
CELL_TOL = 0.05
# What the folder's README says about comparing a scene with its Tungsten image.
NOTES = {
    "veach-mis": "Tungsten image is direct light only, plates albedo 0.3 (core/src/reference.rs)",
    "classroom": "stand-in blackboard.tga: blackboard differs from Tungsten",
    "staircase2": "stand-in wood5.tga",
    "material-testball": "stand-in envmap.pfm: compare with pbrt-v4 only",
    "teapot": "stand-in envmap.pfm: compare with pbrt-v4 only",
    "water-caustic": "Tungsten image has inf pixels (left out of its box filter)",
}


def area_matrix(n_in, n_out):
    """(n_out, n_in) matrix averaging the input samples each output sample covers (box filter)."""
    s = n_in / n_out
    m = np.zeros((n_out, n_in))
    for o in range(n_out):
        a, b = o * s, (o + 1) * s
        for i in range(int(np.floor(a)), min(n_in, int(np.ceil(b)))):
            m[o, i] = (min(b, i + 1) - max(a, i)) / s
    return m


def box_resize(img, w, h):
    """img (H, W, 3) box-filtered to (h, w, 3), per channel over its finite values only (Tungsten's
    water-caustic has inf pixels); an output none of whose inputs is finite is NaN."""
    ok = np.isfinite(img)
    my, mx = area_matrix(img.shape[0], h), area_matrix(img.shape[1], w)

    def resize(a):
        rows = (my @ a.reshape(a.shape[0], -1)).reshape(h, a.shape[1], 3)
        return np.einsum("yjc,xj->yxc", rows, mx)

    num, den = resize(np.where(ok, img, 0.0)), resize(ok.astype(np.float64))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


def bias(a, b):
    """Per channel mean(a)/mean(b) − 1 over the pixels finite in both (None when b has no light)."""
    ok = np.all(np.isfinite(a), axis=-1) & np.all(np.isfinite(b), axis=-1)
    ma, mb = a[ok].mean(0), b[ok].mean(0)
    return [float(x / y - 1) if y > 0 else None for x, y in zip(ma, mb)]


def cells_within(a, ref, tol=CELL_TOL):
    """Share of GRID×GRID cells whose mean over pixels and channels is within tol of ref's. A cell
    whose ref mean is below 1e-3 of the image's counts as within when |a − ref| is below that."""
    ok = np.all(np.isfinite(a), axis=-1) & np.all(np.isfinite(ref), axis=-1)
    floor = 1e-3 * ref[ok].mean()
    good = 0
    for rows in np.array_split(np.arange(a.shape[0]), GRID):
        for cols in np.array_split(np.arange(a.shape[1]), GRID):
            m = ok[np.ix_(rows, cols)]
            ca = a[np.ix_(rows, cols)][m].mean() if m.any() else 0.0
            cr = ref[np.ix_(rows, cols)][m].mean() if m.any() else 0.0
            good += abs(ca - cr) <= max(tol * cr, floor)
    return good / GRID ** 2


def prepare(scene, divisor, out_root):
    """Writes the scene's copy at the reference size ÷ divisor; (path, width, height, base name)."""
    src = os.path.join(SCENES, scene)
    base = "scene-v4-eighth.pbrt" if os.path.exists(os.path.join(src, "scene-v4-eighth.pbrt")) else "scene-v4.pbrt"
    tungsten = os.path.join(src, "TungstenRender.exr")
    if os.path.exists(tungsten):
        ref_w, ref_h = exr_size(tungsten)
    else:
        ref_w, ref_h = pu.film_size(open(os.path.join(src, "scene-v4.pbrt")).read())
    w, h = max(1, round(ref_w / divisor)), max(1, round(ref_h / divisor))
    d = os.path.join(out_root, scene)
    os.makedirs(d, exist_ok=True)
    for entry in os.listdir(src):
        if entry.endswith((".pbrt", ".exr")):
            continue
        link = os.path.join(d, entry)
        if not os.path.lexists(link):
            os.symlink(os.path.join(src, entry), link)
    text = pu.rewrite_film(open(os.path.join(src, base)).read(), w, h)
    path = os.path.join(d, f"scene-{w}x{h}.pbrt")
    with open(path, "w") as f:
        f.write(text)
    return path, w, h, base


def exr_size(path):
    import OpenEXR

    with OpenEXR.File(path) as f:
        lo, hi = f.header()["dataWindow"]
        return int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)


def pbrt_render(args, path, w, h, log):
    """pbrt-v4's image and timings, from the cache when this file, size, spp and thread count were
    rendered before. Returns a dict (exr path or error, render s, wall s, cpu s, cached flag)."""
    text = open(path).read()
    key = f"{pu.sha256_text(text)[:16]}_{w}x{h}_{args.spp}spp_{args.threads}t"
    cache = os.path.join(OUT, "pbrt-cache")
    os.makedirs(cache, exist_ok=True)
    meta_path, exr = os.path.join(cache, key + ".json"), os.path.join(cache, key + ".exr")
    if os.path.exists(meta_path) and not args.pbrt_rerender:
        meta = json.load(open(meta_path))
        meta["cached"] = True
        return meta
    cmd = [args.pbrt, "--nthreads", str(args.threads), "--spp", str(args.spp), "--outfile", exr, path]
    rc, out, err, wall, cpu = pu.run(cmd, log, args.timeout, cwd=os.path.dirname(path))
    meta = {"key": key, "date": time.strftime("%Y-%m-%d %H:%M", time.gmtime()), "wall_s": wall, "cpu_s": cpu,
            "render_s": pu.pbrt_render_seconds(out), "threads": args.threads}
    if rc == 0 and os.path.exists(exr):
        meta["exr"] = exr
    else:
        meta["error"] = "timed out" if rc is None else pu.pbrt_error(out, err)
    json.dump(meta, open(meta_path, "w"), indent=1)
    meta["cached"] = False
    return meta


def rayfarm_render(args, path, label, extra, log):
    d = os.path.dirname(path)
    exr = os.path.join(d, f"rayfarm-{label}-{args.spp}spp.exr")
    if os.path.exists(exr):
        os.remove(exr)
    cmd = [args.rayfarm, "render", path, "--spp", str(args.spp), "--threads", str(args.threads), "-o", exr,
           *args.rayfarm_arg, *extra]
    rc, out, err, wall, cpu = pu.run(cmd, log, args.timeout, cwd=d)
    render_s, parse_s, build_s = pu.rayfarm_timing(out)
    # The copy's "savefp16" is there for pbrt-v4; rayfarm's warning about it is not the scene's.
    warnings = [w.replace(d + "/", "") for w in pu.rayfarm_warnings(err) if "savefp16" not in w]
    r = {"wall_s": wall, "cpu_s": cpu, "render_s": render_s, "parse_s": parse_s, "build_s": build_s,
         "warnings": warnings}
    if rc == 0 and os.path.exists(exr):
        r["exr"] = exr
    else:
        r["error"] = pu.rayfarm_error(rc, out, err).replace(d + "/", "")
    return r


def fmt_bias(b):
    if b is None:
        return "–"
    return " ".join("–" if x is None else f"{100 * x:+.1f}" for x in b)


def fmt(x, spec):
    return "–" if x is None else format(x, spec)


def msps(samples, s):
    return samples / s / 1e6 if s else None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="", help="comma-separated folder names (default: every folder)")
    ap.add_argument("--divisor", type=float, default=8, help="render at the Tungsten image's size ÷ this")
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--mode", action="append", default=[],
                    help="LABEL or LABEL=ARGS: one rayfarm render per mode, ARGS passed to it (repeatable; "
                         "default one mode 'default' with no arguments)")
    ap.add_argument("--rayfarm-arg", action="append", default=[], help="an argument for every rayfarm render")
    ap.add_argument("--rayfarm", default=pu.RAYFARM)
    ap.add_argument("--pbrt", default=pu.default_pbrt())
    ap.add_argument("--pbrt-rerender", action="store_true", help="ignore the pbrt-v4 cache")
    ap.add_argument("--timeout", type=float, default=900, help="seconds per render")
    args = ap.parse_args()
    modes = []
    for m in args.mode or ["default"]:
        label, _, rest = m.partition("=")
        modes.append((label, shlex.split(rest)))
    for exe in (args.rayfarm, args.pbrt):
        if not os.path.exists(exe):
            sys.exit(f"{exe} missing (bench/README.md: set-up)")
    scenes = args.scenes.split(",") if args.scenes else sorted(
        s for s in os.listdir(SCENES) if os.path.isdir(os.path.join(SCENES, s)))
    os.makedirs(OUT, exist_ok=True)
    log = os.path.join(OUT, "commands.log")
    load0 = os.getloadavg()
    rows, details = [], []
    for scene in scenes:
        path, w, h, base = prepare(scene, args.divisor, OUT)
        samples = w * h * args.spp
        print(f"{scene}: {w}x{h} from {base}, pbrt-v4 ...", flush=True)
        pb = pbrt_render(args, path, w, h, log)
        pb_img = pu.read_exr(pb["exr"]) if "exr" in pb else None
        tg_path = os.path.join(SCENES, scene, "TungstenRender.exr")
        tg = box_resize(pu.read_exr(tg_path), w, h) if os.path.exists(tg_path) else None
        pb_tg = bias(pb_img, tg) if pb_img is not None and tg is not None else None
        for label, extra in modes:
            print(f"{scene}: rayfarm {label} ...", flush=True)
            rf = rayfarm_render(args, path, label, extra, log)
            row = {"scene": scene, "mode": label, "size": f"{w}x{h}", "spp": args.spp, "threads": args.threads,
                   "base": base, "note": NOTES.get(scene, ""), "pbrt": pb, "rayfarm": rf, "pbrt_vs_tungsten": pb_tg,
                   "date": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}
            if "exr" in rf:
                img = pu.read_exr(rf["exr"])
                if pb_img is not None:
                    row["vs_pbrt"] = bias(img, pb_img)
                    row["cells_within"] = cells_within(img, pb_img)
                if tg is not None:
                    row["vs_tungsten"] = bias(img, tg)
            row["rf_msps"] = msps(samples, rf["render_s"])
            row["pbrt_msps"] = msps(samples, pb.get("render_s"))
            rows.append(row)
            with open(os.path.join(OUT, "results.jsonl"), "a") as f:
                f.write(json.dumps(row) + "\n")
    table = render_table(rows, args, load0)
    print(table)
    with open(os.path.join(OUT, "results.md"), "w") as f:
        f.write(table + "\n")


def render_table(rows, args, load0):
    head = ("| scene | mode | rayfarm | warn | vs pbrt-v4 % R G B | vs Tungsten % R G B | pbrt-v4 vs Tungsten % | "
            "cells ≤5% | rayfarm s (cpu) | pbrt-v4 s (cpu) | rayfarm Msps | pbrt-v4 Msps | speed ratio | cpu ratio |")
    lines = [f"{len(rows)} rows, {args.spp} spp, {args.threads} threads, size ÷ {args.divisor:g}; load "
             f"{load0[0]:.1f} at start, {os.getloadavg()[0]:.1f} at end", "", head,
             "|" + "---|" * (head.count("|") - 1)]
    accepted = within = 0
    for r in rows:
        rf, pb = r["rayfarm"], r["pbrt"]
        ok = "exr" in rf
        accepted += ok
        # The issues' target: the mean within 2% of pbrt-v4 per channel, >= 90% of cells within 5%.
        bias, cells = r.get("vs_pbrt"), r.get("cells_within")
        within += bool(ok and bias and cells is not None and cells >= 0.9
                       and all(b is not None and abs(b) <= 0.02 for b in bias))
        ratio = r["rf_msps"] / r["pbrt_msps"] if r["rf_msps"] and r["pbrt_msps"] else None
        cpu_ratio = pb["cpu_s"] / rf["cpu_s"] if ok and "exr" in pb and rf["cpu_s"] > 0 else None
        pb_s = f"{fmt(pb.get('render_s'), '.2f')} ({pb['cpu_s']:.1f})" + (" cached" if pb.get("cached") else "")
        if "error" in pb:
            pb_s = "refused"
        lines.append(
            f"| {r['scene']} {r['size']} | {r['mode']} | {'accepted' if ok else 'refused'} | {len(rf['warnings'])} | "
            f"{fmt_bias(r.get('vs_pbrt'))} | {fmt_bias(r.get('vs_tungsten'))} | {fmt_bias(r['pbrt_vs_tungsten'])} | "
            f"{fmt(r.get('cells_within'), '.0%')} | {fmt(rf['render_s'], '.2f')} ({rf['cpu_s']:.1f}) | {pb_s} | "
            f"{fmt(r['rf_msps'], '.3f')} | {fmt(r['pbrt_msps'], '.3f')} | {fmt(ratio, '.2f')} | {fmt(cpu_ratio, '.2f')} |")
    lines += ["", f"accepted: {accepted} of {len(rows)}; within target (mean within 2% of pbrt-v4 "
              f"per channel, >= 90% of 8x8 cells within 5%): {within}", ""]
    for r in rows:
        rf, pb = r["rayfarm"], r["pbrt"]
        notes = []
        if "error" in rf:
            notes.append(f"refused: {rf['error']}")
        if rf["warnings"]:
            notes.append(f"{len(rf['warnings'])} warnings: " + "; ".join(rf["warnings"][:3])
                         + (" …" if len(rf["warnings"]) > 3 else ""))
        if "error" in pb:
            notes.append(f"pbrt-v4 failed: {pb['error']}")
        if r["note"]:
            notes.append(r["note"])
        if notes:
            lines.append(f"- **{r['scene']}** ({r['mode']}): " + " / ".join(notes))
    return "\n".join(lines)


if __name__ == "__main__":
    main()
