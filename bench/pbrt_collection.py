#!/usr/bin/env python3
"""pbrt-v4's own scene collection (github.com/mmp/pbrt-v4-scenes) through rayfarm's parser: which top-level
files are accepted, and the first refusal of each.

  python3 bench/pbrt_collection.py [--cache target/bench/pbrt-v4-scenes] [--only kroken,hair] [--verbose]

Only the collection's text files are public here, and there is no network: the files are read from a
local cache, target/bench/pbrt-v4-scenes/<path in the repository>, which is filled by hand (see
bench/README.md, "pbrt-v4's scene collection"). bench/pbrt_collection_files.txt lists every file this
script knows: `top` (a scene meant to be rendered) or `include`, with its length in characters as the
public copy has it, so that a cached file that differs is reported rather than measured.

For each top-level file in the cache it
  (a) links the file and every cached file it names into target/bench/pbrt_collection/work/ and makes a
      stand-in for each file it names that the cache lacks (recursively through cached includes): an empty
      file for an `Include`/`Import`, a one-triangle PLY for a mesh, a 1×1 image in the named format
      (PNG, EXR, PFM, TGA, HDR, BMP, QOI; JPEG only when Pillow is importable), a flat spectrum for
      `.spd`, a NanoVDB file for `.nvdb` (a 16³-voxel ball of density and a hot core of temperature,
      written by core/tests/data/pbrt_v4/nanovdb_writer.py), a measured BSDF (`.bsdf`: the tests'
      measured_lambert.bsdf), a singlet lens for a lens file (`.dat`); ptex files get none and stay
      missing;
  (b) renders it with `rayfarm render FILE --resolution 4x4 --spp 1 --threads 1` (parse, build and a
      16-sample render), so that a refusal at build time counts too;
  (c) prints accepted / refused with the first refusal (file:line:column kept) and the stand-ins it
      needed, the count, and a histogram of first refusals (locations and names cut off).
A stand-in include is empty, so a refusal inside a file it replaces cannot show, and a name it would
have defined can be missing: such rows say "(stand-ins: …)". Figures only; nothing asserts.
Results: target/bench/pbrt_collection/results.{md,json}.
"""
import argparse
import collections
import gzip
import json
import os
import re
import shutil
import struct
import sys
import zlib

import pbrt_util as pu

sys.path.insert(0, os.path.join(pu.ROOT, "core", "tests", "data", "pbrt_v4"))
import nanovdb_writer  # noqa: E402

LIST = os.path.join(pu.ROOT, "bench", "pbrt_collection_files.txt")
CACHE = os.path.join(pu.ROOT, "target", "bench", "pbrt-v4-scenes")
OUT = os.path.join(pu.ROOT, "target", "bench", "pbrt_collection")
# Quoted file names a pbrt-v4 file may reference, by what follows the last dot (".gz" keeps the one before);
# names may hold spaces (kroken's "textures/Fabric - Chaise longue.png").
NAME = re.compile(r'"([^"\n]+?\.(?:pbrt|ply|png|exr|pfm|tga|hdr|bmp|qoi|jpe?g|spd|nvdb|bsdf|ptx|obj|dat)(?:\.gz)?)"',
                  re.IGNORECASE)


def read_list(path):
    """[(repository path, chars or None, role)] from the list file (tab-separated; '#' comments)."""
    rows = []
    for line in open(path):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        rows.append((parts[0], int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else None,
                     parts[2] if len(parts) > 2 else "top"))
    return rows


FILM_BLOCK = re.compile(r'^\s*Film\s+"[^"]*"(.*?)(?=^\s*[A-Z][A-Za-z]+\b|\Z)', re.DOTALL | re.MULTILINE)
FILM_NAME = re.compile(r'"string\s+filename"\s*\[?\s*"([^"]+)"')


def referenced(text):
    """File names a pbrt file's non-comment text reads, in order, each once (the Film's output name is
    written, not read, and is left out)."""
    code = "\n".join(pu.split_comment(line)[0] for line in text.split("\n"))
    outputs = {m.group(1) for b in FILM_BLOCK.finditer(code) for m in FILM_NAME.finditer(b.group(1))}
    seen = []
    for m in NAME.finditer(code):
        if m.group(1) not in seen and m.group(1) not in outputs:
            seen.append(m.group(1))
    return seen


# ---- stand-in assets (each the smallest valid file of its format) ----

def png_1x1():
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", 1, 1, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00\x80\x80\x80")) + chunk(b"IEND", b"")


def exr_1x1():
    def attr(name, typ, payload):
        return name.encode() + b"\0" + typ.encode() + b"\0" + struct.pack("<i", len(payload)) + payload
    chl = b"".join(c.encode() + b"\0" + struct.pack("<iB3xii", 2, 0, 1, 1) for c in "BGR") + b"\0"
    box = struct.pack("<iiii", 0, 0, 0, 0)
    header = (b"\x76\x2f\x31\x01" + struct.pack("<i", 2) + attr("channels", "chlist", chl)
              + attr("compression", "compression", b"\x00") + attr("dataWindow", "box2i", box)
              + attr("displayWindow", "box2i", box) + attr("lineOrder", "lineOrder", b"\x00")
              + attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
              + attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0))
              + attr("screenWindowWidth", "float", struct.pack("<f", 1.0)) + b"\0")
    first = len(header) + 8
    return header + struct.pack("<Q", first) + struct.pack("<ii", 0, 12) + struct.pack("<fff", 0.5, 0.5, 0.5)


def pfm_1x1():
    return b"PF\n1 1\n-1.0\n" + struct.pack("<fff", 0.5, 0.5, 0.5)


def tga_1x1():
    return struct.pack("<BBBHHBHHHHBB", 0, 0, 2, 0, 0, 0, 0, 0, 1, 1, 24, 0) + b"\x80\x80\x80"


def hdr_1x1():
    return b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 1\n" + bytes([128, 128, 128, 128])


def bmp_1x1():
    pixels = b"\x80\x80\x80\x00"  # one BGR pixel, the row padded to 4 bytes
    info = struct.pack("<IiiHHIIiiII", 40, 1, 1, 1, 24, 0, len(pixels), 2835, 2835, 0, 0)
    return b"BM" + struct.pack("<IHHI", 14 + len(info) + len(pixels), 0, 0, 14 + len(info)) + info + pixels


def qoi_1x1():
    return b"qoif" + struct.pack(">IIBB", 1, 1, 3, 0) + b"\xfe\x80\x80\x80" + b"\x00" * 7 + b"\x01"


def jpeg_1x1():
    try:
        import io

        from PIL import Image
    except ImportError:
        return None
    buf = io.BytesIO()
    Image.new("RGB", (1, 1), (128, 128, 128)).save(buf, "JPEG")
    return buf.getvalue()


def nvdb_standin():
    """A 16³ ball of density (and a temperature grid, hot at its core), ZIP codec, as bytes."""
    import tempfile
    d = nanovdb_writer.blob(16)
    temp = {k: 10.0 * v for k, v in d.items() if v > 1.0}
    with tempfile.TemporaryDirectory() as t:
        path = os.path.join(t, "standin.nvdb")
        nanovdb_writer.write(path, [nanovdb_writer.Grid("density", d, 1.0 / 16, (-0.5, -0.5, -0.5)),
                                    nanovdb_writer.Grid("temperature", temp, 1.0 / 16, (-0.5, -0.5, -0.5))])
        return open(path, "rb").read()


PLY = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
       b"element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
STANDINS = {".pbrt": lambda: b"", ".ply": lambda: PLY, ".png": png_1x1, ".exr": exr_1x1, ".pfm": pfm_1x1,
            ".tga": tga_1x1, ".hdr": hdr_1x1, ".bmp": bmp_1x1, ".qoi": qoi_1x1, ".jpg": jpeg_1x1,
            ".jpeg": jpeg_1x1, ".spd": lambda: b"400 1\n700 1\n", ".nvdb": nvdb_standin,
            ".bsdf": lambda: open(os.path.join(pu.ROOT, "core", "tests", "data", "pbrt_v4", "measured_lambert.bsdf"), "rb").read(),
            ".dat": lambda: b"0 2 0 20\n51.7 4 1.5 24\n-51.7 48 1 24\n", ".obj": lambda: b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"}


# Includes whose last directive the including file goes on with (pbrt-v4 splices an Include's tokens
# into the stream): an empty stand-in would leave those parameters without a directive, so these get the
# smallest text that plays the missing file's part.
TEXT_STANDINS = {
    ("smoke-plume", "geometry/density_big_0084.pbrt"):
        b'MakeNamedMedium "smoke" "string type" "uniformgrid" "integer nx" 2 "integer ny" 2 "integer nz" 2\n'
        b'    "float density" [0 1 1 0 0 1 1 0]\n',
}


def standin(name, folder=""):
    """Bytes of a stand-in for the file name (gzip-wrapped for .gz), or None when there is none."""
    if (folder, name) in TEXT_STANDINS:
        return TEXT_STANDINS[(folder, name)]
    gz = name.lower().endswith(".gz")
    ext = os.path.splitext(name[:-3] if gz else name)[1].lower()
    make = STANDINS.get(ext)
    data = make() if make else None
    if data is None:
        return None
    return gzip.compress(data) if gz else data


def stage(top, cache, work):
    """Links the top file and the cached files it names (recursively) into work, with stand-ins for the
    rest. Returns (staged top path, stand-in names, names left missing)."""
    folder = os.path.dirname(top)
    dst_root = os.path.join(work, folder)
    if os.path.exists(dst_root):
        shutil.rmtree(dst_root)
    os.makedirs(dst_root)
    stood, missing, queue, done = [], [], [os.path.basename(top)], set()
    while queue:
        rel = queue.pop(0)
        if rel in done:
            continue
        done.add(rel)
        src, dst = os.path.join(cache, folder, rel), os.path.join(dst_root, rel)
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        if os.path.exists(src):
            os.symlink(os.path.abspath(src), dst)  # a full clone's assets are linked, not copied
            if rel.endswith(".pbrt"):
                queue.extend(referenced(open(src, errors="replace").read()))
            continue
        data = standin(rel, folder)
        if data is None:
            missing.append(rel)
        else:
            with open(dst, "wb") as f:
                f.write(data)
            stood.append(rel)
    return os.path.join(dst_root, os.path.basename(top)), stood, missing


def is_text(name):
    """Whether a stand-in replaced pbrt text (an include), not an asset."""
    return name.lower().endswith((".pbrt", ".pbrt.gz"))


def refusal_kind(message):
    """The refusal without its location, quoted names and numbers: what the histogram counts."""
    m = re.sub(r"^\S+?:\d+:\d+:\s*", "", message)
    m = re.sub(r"^building \S+ — ", "", m)
    m = re.sub(r'"[^"]*/[^"]*"', '"…"', m)  # file names
    return re.sub(r"\b\d+(\.\d+)?\b", "N", m)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", default=CACHE)
    ap.add_argument("--list", default=LIST)
    ap.add_argument("--only", default="", help="comma-separated scene folders")
    ap.add_argument("--rayfarm", default=pu.RAYFARM)
    ap.add_argument("--rayfarm-arg", action="append", default=[], help="an argument for every rayfarm run")
    ap.add_argument("--timeout", type=float, default=300)
    ap.add_argument("--verbose", action="store_true", help="print each file's warnings")
    args = ap.parse_args()
    if not os.path.exists(args.rayfarm):
        sys.exit(f"{args.rayfarm} missing: cargo build --release -p rayfarm-master")
    listed = read_list(args.list)
    only = set(args.only.split(",")) if args.only else None
    work = os.path.join(OUT, "work")
    os.makedirs(work, exist_ok=True)
    log = os.path.join(OUT, "commands.log")
    rows, uncached, mismatched = [], [], []
    for path, chars, _ in listed:
        src = os.path.join(args.cache, path)
        if chars is not None and os.path.exists(src):
            have = len(open(src, encoding="utf-8", errors="replace").read())
            if have != chars:
                mismatched.append(f"{path} ({have} chars cached, {chars} public)")
    for path, chars, role in listed:
        if role != "top" or (only and path.split("/")[0] not in only):
            continue
        if not os.path.exists(os.path.join(args.cache, path)):
            uncached.append(path)
            continue
        staged, stood, missing = stage(path, args.cache, work)
        out = os.path.join(OUT, "render.exr")
        cmd = [args.rayfarm, "render", staged, "--resolution", "4x4", "--spp", "1", "--threads", "1", "-o", out,
               *args.rayfarm_arg]
        rc, so, se, wall, _ = pu.run(cmd, log, args.timeout, cwd=os.path.dirname(staged))
        row = {"file": path, "accepted": rc == 0, "stand_ins": stood, "missing": missing,
               "warnings": [w for w in pu.rayfarm_warnings(se) if "--resolution" not in w],  # our 4x4, not the file's
               "seconds": round(wall, 2)}
        if rc != 0:
            row["refusal"] = pu.rayfarm_error(rc, so, se).replace(work + "/", "")
        rows.append(row)
        print(f"{path}: {'accepted' if row['accepted'] else 'refused: ' + row['refusal']}", flush=True)
    report = render(rows, uncached, mismatched, listed, args.verbose)
    print(report)
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, "results.md"), "w") as f:
        f.write(report + "\n")
    with open(os.path.join(OUT, "results.json"), "w") as f:
        json.dump(rows, f, indent=1)


def render(rows, uncached, mismatched, listed, verbose):
    tops = sum(1 for _, _, role in listed if role == "top")
    accepted = sum(r["accepted"] for r in rows)
    whole = [r for r in rows if not any(is_text(n) for n in r["stand_ins"])]
    lines = [f"{accepted} of {len(rows)} cached top-level files accepted ({tops} listed, {len(uncached)} not cached); "
             f"of the {len(whole)} whose every included .pbrt file is cached, {sum(r['accepted'] for r in whole)} accepted "
             f"(the others were parsed with empty stand-ins for the includes the cache lacks)",
             "", "| file | result | first refusal | stand-ins | warnings |", "|---|---|---|---|---|"]
    for r in rows:
        stand = ", ".join(r["stand_ins"][:4]) + (f" … ({len(r['stand_ins'])})" if len(r["stand_ins"]) > 4 else "")
        if r["missing"]:
            stand += ("; " if stand else "") + "missing: " + ", ".join(r["missing"])
        lines.append(f"| {r['file']} | {'accepted' if r['accepted'] else 'refused'} | "
                     f"{r.get('refusal', '').replace('|', '/')} | {stand} | {len(r['warnings'])} |")
    hist = collections.Counter(
        refusal_kind(r["refusal"]) + (" (an include stood in)" if "not defined" in r["refusal"]
                                      and any(is_text(n) for n in r["stand_ins"]) else "")
        for r in rows if not r["accepted"])
    lines += ["", "First refusals:", "", "| count | refusal |", "|---:|---|"]
    lines += [f"| {n} | {k.replace('|', '/')} |" for k, n in hist.most_common()]
    if verbose:
        for r in rows:
            for w in r["warnings"]:
                lines.append(f"- {r['file']}: {w}")
    if uncached:
        lines += ["", "Not cached: " + ", ".join(uncached)]
    if mismatched:
        lines += ["", "Cached copies that differ from the public length: " + ", ".join(mismatched)]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
