#!/usr/bin/env python3
"""The RGB fast path's speed: one scene rendered by two or more `rayfarm` binaries in
interleaved rounds (A B C A B C ...), 1 thread, the same spp and seed.

Prints, per round, each binary's CPU seconds of the whole process (parse and build
take milliseconds on cornell-box) and samples per CPU second; then, for each binary
after the first, the ratio of its samples per CPU second to the first's per round, with
the median and range; and whether each binary's image has the same pixels as the first's
(the EXR's R, G and B channels compared bit for bit; its header and its per-pixel
`time` channel hold render times).
Figures only: it asserts nothing. Writes under target/bench/fast_path/ only.

    python3 bench/fast_path.py --bin before=target/bench-old/rayfarm-head \
        --bin after=target/release/rayfarm --rounds 12 --spp 32
"""

import argparse
import os
import re
import shlex
import statistics
import struct
import subprocess
import sys
import time
import zlib


def _unzip(block, size):
    """EXR ZIP: zlib, then the delta predictor and the byte interleaving undone."""
    if len(block) == size:
        return block  # stored uncompressed: it did not shrink
    t = bytearray(zlib.decompress(block))
    for i in range(1, len(t)):
        t[i] = (t[i - 1] + t[i] - 128) & 0xFF
    half = (len(t) + 1) // 2
    out = bytearray(len(t))
    out[0::2] = t[:half]
    out[1::2] = t[half:]
    return bytes(out)


def exr_pixels(path, keep=("R", "G", "B")):
    """The `keep` channels of an EXR (single part, scanline, none/ZIPS/ZIP compression)
    as bytes per scanline: rayfarm's EXR also holds a per-pixel `time` channel, which
    differs from run to run."""
    data = open(path, "rb").read()
    pos = 8  # magic, version
    chunk_count = compression = window = None
    channels = []
    while True:
        end = data.index(b"\0", pos)
        name = data[pos:end].decode()
        if not name:
            pos = end + 1
            break
        pos = data.index(b"\0", end + 1) + 1  # the attribute's type name
        (size,) = struct.unpack_from("<i", data, pos)
        value = data[pos + 4 : pos + 4 + size]
        pos += 4 + size
        if name == "chunkCount":
            (chunk_count,) = struct.unpack("<i", value)
        elif name == "dataWindow":
            window = struct.unpack("<4i", value)
        elif name == "compression":
            compression = value[0]
        elif name == "channels":
            i = 0
            while value[i] != 0:
                e = value.index(b"\0", i)
                (ptype,) = struct.unpack_from("<i", value, e + 1)
                channels.append((value[i:e].decode(), {0: 4, 1: 2, 2: 4}[ptype]))
                i = e + 1 + 16
    x0, y0, x1, y1 = window
    width, lines = x1 - x0 + 1, y1 - y0 + 1
    per_chunk = {0: 1, 2: 1, 3: 16}[compression]
    if chunk_count is None:
        chunk_count = -(-lines // per_chunk)
    line_bytes = sum(b for _, b in channels) * width
    offsets = struct.unpack_from(f"<{chunk_count}Q", data, pos)
    rows = {}
    for off in offsets:
        y, n = struct.unpack_from("<ii", data, off)
        count = min(per_chunk, y1 + 1 - y)
        block = data[off + 8 : off + 8 + n]
        if compression != 0:
            block = _unzip(block, count * line_bytes)
        at = 0
        for line in range(count):
            kept = []
            for name, b in channels:
                if name in keep:
                    kept.append(block[at : at + b * width])
                at += b * width
            rows[y + line] = b"".join(kept)
    return rows


def render(command, scene, spp, out, threads):
    binary, extra = command[0], command[1:]
    before = os.times()
    t0 = time.perf_counter()
    proc = subprocess.run(
        [binary, "render", scene, "-o", out, "--spp", str(spp), "--threads", str(threads), *extra],
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    after = os.times()
    if proc.returncode != 0:
        sys.exit(f"{binary} failed:\n{proc.stdout}\n{proc.stderr}")
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    text = proc.stdout + proc.stderr
    m = re.search(r"at (\d+)x(\d+), (\d+) spp", text)
    samples = int(m.group(1)) * int(m.group(2)) * int(m.group(3))
    m = re.search(r"([\d.]+) s render", text)
    render_s = float(m.group(1))
    return cpu, wall, render_s, samples


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", action="append", required=True, metavar="LABEL=PATH [ARGS]",
                    help="a binary and arguments for its renders, e.g. 'rgb=target/release/rayfarm --colour rgb'")
    ap.add_argument("--scene", default="scenes/cornell-box.pbrt")
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    bins = [(label, shlex.split(rest)) for label, rest in (b.split("=", 1) for b in args.bin)]
    outdir = os.path.join("target", "bench", "fast_path")
    os.makedirs(outdir, exist_ok=True)
    host = subprocess.run(
        ["grep", "-m2", "-E", r"family|model\s", "/proc/cpuinfo"], capture_output=True, text=True
    ).stdout.strip()
    print(f"scene {args.scene}, {args.spp} spp, {args.threads} thread(s), {args.rounds} rounds")
    name = subprocess.run(
        ["grep", "-m1", "model name", "/proc/cpuinfo"], capture_output=True, text=True
    ).stdout.strip()
    print("host:", " | ".join(host.splitlines() + [name]).replace("\t", ""))
    rate = {label: [] for label, _ in bins}
    for r in range(args.rounds):
        cells = []
        for label, path in bins:
            out = os.path.join(outdir, f"{label}.exr")
            cpu, wall, render_s, samples = render(path, args.scene, args.spp, out, args.threads)
            rate[label].append(samples / cpu)
            cells.append(f"{label} {cpu:.3f} cpu s {samples / cpu / 1e6:.4f} M/cpu s ({wall:.2f} wall)")
        print(f"round {r + 1:2}: " + "; ".join(cells), flush=True)
    base_label = bins[0][0]
    base = rate[base_label]
    for label, _ in bins:
        med = statistics.median(rate[label])
        print(f"{label}: median {med / 1e6:.4f} M samples per CPU second "
              f"({min(rate[label]) / 1e6:.4f}-{max(rate[label]) / 1e6:.4f})")
    ref = exr_pixels(os.path.join(outdir, f"{base_label}.exr"))
    for label, _ in bins[1:]:
        ratios = [a / b for a, b in zip(rate[label], base)]
        same = exr_pixels(os.path.join(outdir, f"{label}.exr")) == ref
        print(
            f"{label} / {base_label} samples per CPU second: median {statistics.median(ratios):.4f} "
            f"(range {min(ratios):.4f}-{max(ratios):.4f}, {len(ratios)} rounds); "
            f"pixels {'bit-identical' if same else 'DIFFERENT'}"
        )


if __name__ == "__main__":
    main()
