"""Closest-hit rays per second, 1 thread, rayfarm beside Embree, interleaved, in CPU time.

Run from the project root with the bench venv (see README.md):
    target/bench/venv/bin/python bench/rays.py [--rounds 3] [--sets primary,incoherent]

Uses ../shared/bench/gen_mesh.py's mesh and rays (written to target/bench/embree/ if missing) and
embree_bench.py's scene and trace helpers, pinned to one CPU and timed with process_time, so load on
a shared machine affects both alike. rayfarm's figure is `trace_cpu_s` of `rayfarm bench rays`
(thread CPU time). Prints one line per (round, set) and the mean ratio with its spread.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(ROOT, "..", "shared", "bench")
OUT = os.path.join(ROOT, "target", "bench", "embree")
RAYFARM = os.path.join(ROOT, "target", "release", "rayfarm")


def embree_cpu(scene, trace, rays, repeats):
    import numpy as np

    o = np.ascontiguousarray(rays[:, :3])
    d = np.ascontiguousarray(rays[:, 3:])
    trace(scene, o[:1000], d[:1000], 0)
    best = float("inf")
    for _ in range(repeats):
        c0 = time.process_time()
        trace(scene, o, d, 0)
        best = min(best, time.process_time() - c0)
    return len(o), best


def rayfarm_cpu(name, repeats):
    out = subprocess.run(
        [RAYFARM, "bench", "rays", os.path.join(OUT, "mesh.bin"),
         os.path.join(OUT, f"rays_{name}.bin"), "--repeats", str(repeats),
         "--hits", os.path.join(OUT, f"hits_{name}.bin")],
        check=True, capture_output=True, text=True).stdout
    d = json.loads(out)
    return d["trace_cpu_s"], d.get("agree")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sets", default="primary,incoherent")
    args = ap.parse_args()
    sys.path.insert(0, SHARED)
    if not os.path.exists(os.path.join(OUT, "hits_primary.bin")):
        os.makedirs(OUT, exist_ok=True)
        # Both write under target/bench/embree/ of the working directory.
        subprocess.run([sys.executable, os.path.join(SHARED, "gen_mesh.py")], check=True, cwd=ROOT)
        subprocess.run([sys.executable, os.path.join(SHARED, "embree_bench.py"), "--repeats", "1",
                        "--procs", "0"], check=True, cwd=ROOT)
    if not os.path.exists(RAYFARM):
        sys.exit(f"{RAYFARM} is missing: cargo build --release -p rayfarm-master")
    from embree_bench import build_scene, trace
    from gen_mesh import read_mesh, read_rays

    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    v, t = read_mesh(os.path.join(OUT, "mesh.bin"))
    scene, _ = build_scene(v, t)
    sets = args.sets.split(",")
    rays = {s: read_rays(os.path.join(OUT, f"rays_{s}.bin")) for s in sets}
    ratios = {s: [] for s in sets}
    for r in range(1, args.rounds + 1):
        for s in sets:
            rf_s, agree = rayfarm_cpu(s, args.repeats)
            n, em_s = embree_cpu(scene, trace, rays[s], args.repeats)
            ratios[s].append(em_s / rf_s)
            print(f"round {r} {s:10} rayfarm {n / rf_s / 1e6:5.2f} M/s  embree {n / em_s / 1e6:5.2f} M/s"
                  f"  ratio {em_s / rf_s:6.1%}  agree {agree}", flush=True)
    for s in sets:
        xs = ratios[s]
        spread = (max(xs) - min(xs)) / 2 if len(xs) > 1 else 0.0
        print(f"{s}: rayfarm / Embree = {statistics.mean(xs):.1%} ± {spread:.1%} over {len(xs)} rounds")


if __name__ == "__main__":
    main()
