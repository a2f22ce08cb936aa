#!/usr/bin/env python3
"""A photon job on a loopback farm, staged against pass-parallel, in one run.

  python3 bench/photon_farm.py [--scene scenes/cornell-caustics.pbrt] [--spp 16]
      [--resolution 256x256] [--workers 2] [--threads 1] [--rounds 4]

Starts one master and WORKERS workers of THREADS threads (target/release binaries: build them
with `cargo build --release -p rayfarm-master -p rayfarm-worker`), then submits the scene with
`--split pixels` (each photon pass staged on the master: photon buckets, its map to every
worker, gather tiles) and `--split samples` (pass-parallel: each bucket one sample index of the
whole image, its worker shooting that pass), alternately, ROUNDS times each, and prints each
job's wall time (`submit --wait`, as a client sees it), the ratio per round, the median and
range, and the photon map bytes the workers fetched (from their cache directories). The two
images are compared (relMSE 0 expected). Figures only; nothing asserts. Writes under
target/bench/photon_farm/ only.
"""
import argparse
import os
import socket
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release")
OUT = os.path.join(ROOT, "target", "bench", "photon_farm")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(path, seconds=20):
    end = time.time() + seconds
    while not os.path.exists(path):
        if time.time() > end:
            sys.exit(f"photon_farm: {path} did not appear")
        time.sleep(0.05)


def asset_bytes(path):
    """Bytes of the assets a worker cached (the files at the top of its cache directory)."""
    files = [os.path.join(path, f) for f in os.listdir(path)] if os.path.isdir(path) else []
    return sum(os.path.getsize(f) for f in files if os.path.isfile(f))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=os.path.join(ROOT, "scenes", "cornell-caustics.pbrt"))
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--resolution", default="256x256")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=4)
    args = ap.parse_args()
    data = os.path.join(OUT, "data")
    subprocess.run(["rm", "-rf", OUT], check=True)
    os.makedirs(OUT)
    addr = f"127.0.0.1:{free_port()}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [subprocess.Popen([f"{BIN}/rayfarm-master", "--listen", addr, "--data-dir", data], **quiet)]
    wait_for(os.path.join(data, "worker.key"))
    wait_for(os.path.join(data, "client.key"))
    for i in range(args.workers):
        env = dict(os.environ, RAYFARM_KEY_FILE=os.path.join(data, "worker.key"))
        procs.append(subprocess.Popen(
            [f"{BIN}/rayfarm-worker", "--master", addr, "--threads", str(args.threads),
             "--name", f"w{i}", "--cache-dir", os.path.join(OUT, f"cache{i}")], env=env, **quiet))
    time.sleep(1.5)
    client = dict(os.environ, RAYFARM_KEY_FILE=os.path.join(data, "client.key"))
    caches = [os.path.join(OUT, f"cache{i}") for i in range(args.workers)]
    times = {"pixels": [], "samples": []}
    fetched = {"pixels": [], "samples": []}
    images = {}
    try:
        for r in range(args.rounds):
            for split in ("pixels", "samples"):
                for c in caches:  # every job fetches its maps anew (the directory stays)
                    for f in os.listdir(c) if os.path.isdir(c) else []:
                        if os.path.isfile(os.path.join(c, f)):  # assets; `held/` stays
                            os.remove(os.path.join(c, f))
                out = os.path.join(OUT, f"{split}.exr")
                t = time.time()
                subprocess.run(
                    [f"{BIN}/rayfarm", "submit", args.scene, "--spp", str(args.spp),
                     "--resolution", args.resolution, "--split", split, "--master", addr,
                     "--wait", "-o", out], env=client, check=True, **quiet)
                times[split].append(time.time() - t)
                fetched[split].append(sum(asset_bytes(c) for c in caches))
                images[split] = out
            print(f"round {r}: staged {times['pixels'][-1]:.2f} s, pass-parallel "
                  f"{times['samples'][-1]:.2f} s, ratio {times['pixels'][-1] / times['samples'][-1]:.2f}")
    finally:
        for p in procs:
            p.terminate()
    ratios = [a / b for a, b in zip(times["pixels"], times["samples"])]
    print(f"{args.workers} workers × {args.threads} threads, {os.path.basename(args.scene)} "
          f"{args.resolution} at {args.spp} spp")
    for split, name in (("pixels", "staged"), ("samples", "pass-parallel")):
        ts = times[split]
        print(f"  {name:13s} median {statistics.median(ts):.2f} s ({min(ts):.2f}–{max(ts):.2f}), "
              f"cache bytes fetched per job {statistics.median(fetched[split]) / 1e6:.2f} MB")
    print(f"  staged ÷ pass-parallel: median {statistics.median(ratios):.2f} "
          f"({min(ratios):.2f}–{max(ratios):.2f})")
    metrics = os.path.join(os.path.dirname(ROOT), "shared", "bench", "metrics.py")
    same = subprocess.run([sys.executable, metrics, images["pixels"], images["samples"], "--no-flip",
                           "--json"], capture_output=True, text=True)
    print(f"  the two images, relMSE: {same.stdout.strip() or same.stderr.strip()}")


if __name__ == "__main__":
    main()
