#!/usr/bin/env python3
"""A small writer of NanoVDB files (ABI 32, float fog volumes), for rayfarm's tests.

No packaged tool here writes NanoVDB, so the test grids are written by this script from
NanoVDB's public layout (NanoVDB.h / util/IO.h of OpenVDB, major version 32: what
pbrt-v4's bundled NanoVDB reads):

  file    = segment*; segment = Header(16) MetaData(176) name payload   (one grid each,
            as nanovdb::io::writeGrids writes them)
  payload = the grid's bytes (codec NONE), or u64 size + zlib stream (codec ZIP)
  grid    = GridData(672) TreeData(64) RootData(64) Tile(32)* Upper(270400)*
            Lower(33856)* Leaf(2144)*   (breadth first, every part 32-byte aligned)

Values sit at integer index coordinates ijk; index → world is a diagonal map
(world = origin + voxel · ijk). Voxels whose value is 0 (the background) are inactive;
8³ blocks that are all 0 get no leaf. Standard library only (struct, zlib).

Usage as a module: write(path, [Grid(...), ...], codec="zip"). As a script it writes the
files the tests read (see README.md, section "NanoVDB media").
"""

import math
import struct
import zlib

MAGIC = 0x304244566F6E614E  # "NanoVDB0"
VERSION = (32 << 21) | (3 << 10) | 3  # 32.3.3
GRID_TYPE_FLOAT, GRID_CLASS_FOG = 1, 2
CODECS = {"none": 0, "zip": 1}
UPPER_TABLE, LOWER_TABLE, LEAF_VALUES = 8256, 1088, 96
UPPER_BYTES = UPPER_TABLE + 32768 * 8
LOWER_BYTES = LOWER_TABLE + 4096 * 8
LEAF_BYTES = LEAF_VALUES + 512 * 4


def string_hash(s):
    h = 0
    for c in s.encode():
        overflow = h >> 56
        h = (h * 67 + c + overflow) & 0xFFFFFFFFFFFFFFFF
    return h


class Grid:
    """A named float grid: `values[(i, j, k)] = v` (only non-zero ones matter)."""

    def __init__(self, name, values, voxel=1.0, origin=(0.0, 0.0, 0.0)):
        self.name, self.values, self.voxel, self.origin = name, values, voxel, origin


def _stats(vals):
    if not vals:
        return 0.0, 0.0, 0.0, 0.0
    n = len(vals)
    avg = sum(vals) / n
    std = math.sqrt(max(0.0, sum(v * v for v in vals) / n - avg * avg))
    return min(vals), max(vals), avg, std


def _mask(bits, n):
    words = [0] * (n // 64)
    for b in bits:
        words[b >> 6] |= 1 << (b & 63)
    return struct.pack(f"<{n // 64}Q", *words)


def _bbox_of(coords):
    lo = [min(c[a] for c in coords) for a in range(3)]
    hi = [max(c[a] for c in coords) for a in range(3)]
    return lo, hi


def grid_bytes(g):
    """The grid's in-memory bytes (what a NONE-codec file stores)."""
    active = {ijk: v for ijk, v in g.values.items() if v != 0.0}
    if not active:
        raise ValueError(f"grid {g.name!r} has no non-zero value")
    leaves = {}
    for (i, j, k), v in active.items():
        leaves.setdefault((i & ~7, j & ~7, k & ~7), {})[(i, j, k)] = v
    lowers, uppers, tiles = {}, {}, {}
    for o in sorted(leaves):
        lowers.setdefault(tuple(c & ~127 for c in o), []).append(o)
    for o in sorted(lowers):
        uppers.setdefault(tuple(c & ~4095 for c in o), []).append(o)
    upper_list, lower_list = sorted(uppers), [lo for u in sorted(uppers) for lo in sorted(uppers[u])]
    leaf_list = [lf for lo in lower_list for lf in sorted(lowers[lo])]
    root = 672 + 64
    tiles_at = root + 64
    upper_at = tiles_at + 32 * len(upper_list)
    lower_at = upper_at + UPPER_BYTES * len(upper_list)
    leaf_at = lower_at + LOWER_BYTES * len(lower_list)
    size = leaf_at + LEAF_BYTES * len(leaf_list)
    buf = bytearray(size)
    pos = {}
    for n, u in enumerate(upper_list):
        pos[("u", u)] = upper_at + n * UPPER_BYTES
    for n, lo in enumerate(lower_list):
        pos[("l", lo)] = lower_at + n * LOWER_BYTES
    for n, lf in enumerate(leaf_list):
        pos[("f", lf)] = leaf_at + n * LEAF_BYTES

    def bbox_bytes(lo, hi):
        return struct.pack("<6i", *lo, *hi)

    # Leaves.
    for lf in leaf_list:
        at = pos[("f", lf)]
        vals = leaves[lf]
        lo, hi = _bbox_of(list(vals))
        dif = [hi[a] - lo[a] for a in range(3)]
        bits = [((i & 7) << 6) | ((j & 7) << 3) | (k & 7) for (i, j, k) in vals]
        table = [0.0] * 512
        for (i, j, k), v in vals.items():
            table[((i & 7) << 6) | ((j & 7) << 3) | (k & 7)] = v
        head = struct.pack("<3i3BB", *lo, *dif, 2) + _mask(bits, 512)
        head += struct.pack("<4f", *_stats(list(vals.values())))
        buf[at:at + LEAF_VALUES] = head.ljust(LEAF_VALUES, b"\0")
        buf[at + LEAF_VALUES:at + LEAF_BYTES] = struct.pack("<512f", *table)

    def internal(at, children, kind, log2, child_total, table_at, child_of):
        n_slots = 1 << (3 * log2)
        mask = (1 << (log2 + child_total)) - 1
        slots = {}
        coords = []
        for c in children:
            n = ((((c[0] & mask) >> child_total) << (2 * log2))
                 | (((c[1] & mask) >> child_total) << log2) | ((c[2] & mask) >> child_total))
            slots[n] = pos[(kind, c)] - at
            coords += child_of(c)
        lo, hi = _bbox_of(coords)
        vals = [v for c in coords for v in [active[c]]]
        head = bbox_bytes(lo, hi) + struct.pack("<Q", 0) + _mask([], n_slots) + _mask(list(slots), n_slots)
        head += struct.pack("<4f", *_stats(vals))
        buf[at:at + table_at] = head.ljust(table_at, b"\0")
        for n, off in slots.items():
            struct.pack_into("<q", buf, at + table_at + 8 * n, off)
        return coords

    lower_coords = {}
    for lo in lower_list:
        lower_coords[lo] = internal(pos[("l", lo)], lowers[lo], "f", 4, 3, LOWER_TABLE,
                                    lambda c: list(leaves[c]))
    for u in upper_list:
        internal(pos[("u", u)], uppers[u], "l", 5, 7, UPPER_TABLE, lambda c: lower_coords[c])

    # Root and its tiles.
    lo, hi = _bbox_of(list(active))
    mn, mx, avg, std = _stats(list(active.values()))
    struct.pack_into("<6iIfffff", buf, root, *lo, *hi, len(upper_list), 0.0, mn, mx, avg, std)
    for n, u in enumerate(upper_list):
        key = ((u[2] & 0xFFFFFFFF) >> 12) | (((u[1] & 0xFFFFFFFF) >> 12) << 21) | (((u[0] & 0xFFFFFFFF) >> 12) << 42)
        struct.pack_into("<QqIf", buf, tiles_at + 32 * n, key, pos[("u", u)] - root, 0, 0.0)

    # Tree data: offsets relative to itself.
    struct.pack_into("<4Q3I3IQ", buf, 672, leaf_at - 672, lower_at - 672, upper_at - 672, root - 672,
                     len(leaf_list), len(lower_list), len(upper_list), 0, 0, 0, len(active))

    # Grid data.
    vs, o = g.voxel, g.origin
    world_lo = [o[a] + vs * lo[a] for a in range(3)]
    world_hi = [o[a] + vs * (hi[a] + 1) for a in range(3)]
    mat = [vs, 0, 0, 0, vs, 0, 0, 0, vs]
    inv = [1 / vs, 0, 0, 0, 1 / vs, 0, 0, 0, 1 / vs]
    flags = 2 | 4 | 8 | 16 | 32
    name = g.name.encode()
    assert len(name) < 256
    gd = struct.pack("<QQIIIIQ", MAGIC, 0xFFFFFFFFFFFFFFFF, VERSION, flags, 0, 1, size)
    gd += name.ljust(256, b"\0")
    gd += struct.pack("<9f9f3ff", *mat, *inv, *o, 1.0)
    gd += struct.pack("<9d9d3dd", *mat, *inv, *o, 1.0)
    gd += struct.pack("<6d3d", *world_lo, *world_hi, vs, vs, vs)
    gd += struct.pack("<IIqIIQQ", GRID_CLASS_FOG, GRID_TYPE_FLOAT, 0, 0, 0, len(active), 0)
    assert len(gd) == 672, len(gd)
    buf[0:672] = gd
    meta = dict(grid_size=size, voxels=len(active), world=(world_lo, world_hi), index=(lo, hi),
                voxel=vs, nodes=(len(leaf_list), len(lower_list), len(upper_list)))
    return bytes(buf), meta


def segment(g, codec="zip"):
    data, m = grid_bytes(g)
    c = CODECS[codec]
    payload = data if c == 0 else struct.pack("<Q", len(z := zlib.compress(data, 9))) + z
    name = g.name.encode() + b"\0"
    out = struct.pack("<QIHH", MAGIC, VERSION, 1, c)
    out += struct.pack("<QQQQII", m["grid_size"], len(payload), string_hash(g.name), m["voxels"],
                       GRID_TYPE_FLOAT, GRID_CLASS_FOG)
    out += struct.pack("<6d", *m["world"][0], *m["world"][1])
    out += struct.pack("<6i", *m["index"][0], *m["index"][1])
    out += struct.pack("<3dI4I3IHHI", m["voxel"], m["voxel"], m["voxel"], len(name),
                       *m["nodes"], 1, 0, 0, 0, c, 0, VERSION)
    assert len(out) == 16 + 176
    return out + name + payload


def write(path, grids, codec="zip"):
    with open(path, "wb") as f:
        for g in grids:
            f.write(segment(g, codec))


def blob(n=20, seed=0.0):
    """A soft lumpy ball of density in an n³ block of voxels, values in sixteenths."""
    vals = {}
    c = (n - 1) / 2
    for i in range(n):
        for j in range(n):
            for k in range(n):
                x, y, z = (i - c) / c, (j - c) / c, (k - c) / c
                r = math.sqrt(x * x + y * y + z * z)
                lump = 1 + 0.35 * math.sin(3.1 * x + seed) * math.cos(2.3 * y) * math.sin(2.7 * z + 1)
                v = max(0.0, 1.0 - r * r) * lump * 2.0
                v = round(v * 16) / 16
                if v > 0:
                    vals[(i, j, k)] = v
    return vals


if __name__ == "__main__":
    import os
    here = os.path.dirname(os.path.abspath(__file__))
    # medium_nanovdb.nvdb: density (20³ voxels of 0.06 units from (-0.6, 0.35, -0.6)) and a
    # temperature grid (hot core, 0 outside) on the same voxels; ZIP codec.
    d = blob(20)
    temp = {ijk: round(max(0.0, v - 0.8) * 14) / 2 for ijk, v in d.items()}
    temp = {k: v for k, v in temp.items() if v > 0}
    origin = (-0.6, 0.35, -0.6)
    write(os.path.join(here, "medium_nanovdb.nvdb"),
          [Grid("density", d, 0.06, origin), Grid("temperature", temp, 0.06, origin)], "zip")
