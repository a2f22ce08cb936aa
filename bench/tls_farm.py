#!/usr/bin/env python3
"""The cost of TLS: the same job on two loopback farms, one with TLS (the default) and one
started --insecure-plaintext, in interleaved rounds.

  python3 bench/tls_farm.py [--scene scenes/cornell-box.pbrt] [--spp 64]
      [--resolution 256x256] [--workers 2] [--threads 1] [--rounds 5]

Starts two masters, each with WORKERS workers of THREADS threads (target/release binaries:
build them with `cargo build --release -p rayfarm-master -p rayfarm-worker`): one as a user
following the README gets it (TLS, the pin reaching the workers and the client through the
key files), one with --insecure-plaintext on every end. Then submits the scene to each in
turn, ROUNDS times (the order flips every round), and prints each job's wall time
(`submit --wait`, as a client sees it) and throughput (camera samples per wall second), the
median and range of both per farm, and the TLS ÷ plaintext ratio of wall times per round,
with its median and range. The last two images are compared (their PNGs, which depend on
the film alone, must be identical). Figures only; nothing asserts. Writes under target/bench/tls_farm/ only.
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
OUT = os.path.join(ROOT, "target", "bench", "tls_farm")
QUIET = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(path, seconds=20):
    end = time.time() + seconds
    while not os.path.exists(path):
        if time.time() > end:
            sys.exit(f"tls_farm: {path} did not appear")
        time.sleep(0.05)


def start_farm(name, plaintext, workers, threads):
    """A master and its workers; returns (address, client environment, client flags,
    processes)."""
    data = os.path.join(OUT, name, "data")
    addr = f"127.0.0.1:{free_port()}"
    flag = ["--insecure-plaintext"] if plaintext else []
    procs = [subprocess.Popen(
        [f"{BIN}/rayfarm-master", "--listen", addr, "--data-dir", data] + flag, **QUIET)]
    wait_for(os.path.join(data, "worker.key"))
    wait_for(os.path.join(data, "client.key"))
    env = dict(os.environ, RAYFARM_KEY_FILE=os.path.join(data, "worker.key"))
    for i in range(workers):
        procs.append(subprocess.Popen(
            [f"{BIN}/rayfarm-worker", "--master", addr, "--threads", str(threads),
             "--name", f"{name}{i}", "--cache-dir", os.path.join(OUT, name, f"cache{i}")] + flag,
            env=env, **QUIET))
    client = dict(os.environ, RAYFARM_KEY_FILE=os.path.join(data, "client.key"))
    return addr, client, flag, procs


def spread(xs, unit, fmt):
    return f"median {statistics.median(xs):{fmt}} {unit} ({min(xs):{fmt}}–{max(xs):{fmt}})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=os.path.join(ROOT, "scenes", "cornell-box.pbrt"))
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--resolution", default="256x256")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    w, h = (int(v) for v in args.resolution.lower().split("x"))
    samples = w * h * args.spp
    subprocess.run(["rm", "-rf", OUT], check=True)
    os.makedirs(OUT)
    farms = {}
    procs = []
    try:
        for name, plaintext in (("tls", False), ("plaintext", True)):
            addr, client, flag, ps = start_farm(name, plaintext, args.workers, args.threads)
            farms[name] = (addr, client, flag)
            procs += ps
        time.sleep(1.5)  # the workers register
        times = {"tls": [], "plaintext": []}
        images = {}
        for r in range(args.rounds):
            order = ("tls", "plaintext") if r % 2 == 0 else ("plaintext", "tls")
            for name in order:
                addr, client, flag = farms[name]
                out = os.path.join(OUT, f"{name}.exr")
                t = time.time()
                subprocess.run(
                    [f"{BIN}/rayfarm", "submit", args.scene, "--spp", str(args.spp),
                     "--resolution", args.resolution, "--master", addr, "--wait", "-o", out]
                    + flag,
                    env=client, check=True, **QUIET)
                times[name].append(time.time() - t)
                images[name] = out
            a, b = times["tls"][-1], times["plaintext"][-1]
            print(f"round {r}: TLS {a:.3f} s, plaintext {b:.3f} s, ratio {a / b:.3f}")
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait()
    print(f"{args.workers} workers × {args.threads} threads per farm, "
          f"{os.path.basename(args.scene)} {args.resolution} at {args.spp} spp "
          f"({samples / 1e6:.2f} M samples), {args.rounds} rounds")
    for name in ("tls", "plaintext"):
        ts = times[name]
        rates = [samples / t / 1e6 for t in ts]
        print(f"  {name:9s} wall {spread(ts, 's', '.3f')}, "
              f"throughput {spread(rates, 'Msamples/s', '.3f')}")
    ratios = [a / b for a, b in zip(times["tls"], times["plaintext"])]
    print(f"  TLS ÷ plaintext wall time: {spread(ratios, '', '.3f')}")
    # The PNG previews depend on the film alone (the EXRs also hold render times).
    pngs = [open(images[n][:-4] + ".png", "rb").read() for n in ("tls", "plaintext")]
    print(f"  the two images' PNGs: {'identical' if pngs[0] == pngs[1] else 'DIFFERENT'}")

if __name__ == "__main__":
    main()
