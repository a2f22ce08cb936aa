"""Writes the light images of README.md's "Lights" section (plain Python, no numpy):
gonio16.pfm, a 16 x 16 equal-area octahedral square of intensities for a goniometric
light (bright towards the square's +z pole and on its +x side, channels unequal so
that their mean counts), and slide8x6.pfm, an 8 x 6 colour slide for a projection light
(a red top-left block, a green top-right one, a blue bottom band, a white dot)."""
import math
import struct


def square_to_sphere(px, py):
    # pbrt-v4's equal-area mapping (Clarberg), from its definition.
    u, v = 2 * px - 1, 2 * py - 1
    up, vp = abs(u), abs(v)
    sd = 1 - (up + vp)
    r = 1 - abs(sd)
    phi = (1 if r == 0 else (vp - up) / r + 1) * math.pi / 4
    z = math.copysign(1 - r * r, sd)
    k = r * math.sqrt(max(0.0, 2 - r * r))
    return (math.copysign(math.cos(phi), u) * k, math.copysign(math.sin(phi), v) * k, z)


def write_pfm(name, w, h, rows):
    # rows[y][x] = (r, g, b), y = 0 the top; PFM stores the bottom row first.
    with open(name, "wb") as f:
        f.write(b"PF\n%d %d\n-1.0\n" % (w, h))
        for y in reversed(range(h)):
            for x in range(w):
                f.write(struct.pack("<3f", *rows[y][x]))


N = 16
gonio = []
for y in range(N):
    row = []
    for x in range(N):
        wx, wy, wz = square_to_sphere((x + 0.5) / N, (y + 0.5) / N)
        v = 0.15 + 1.6 * max(0.0, wz) ** 2 + (0.8 if wx > 0.3 else 0.0)
        row.append((v * 1.2, v, v * 0.8))
    gonio.append(row)
write_pfm("gonio16.pfm", N, N, gonio)

W, H = 8, 6
slide = []
for y in range(H):
    row = []
    for x in range(W):
        c = (0.15, 0.15, 0.15)
        if y < 3 and x < 4:
            c = (1.0, 0.1, 0.05)
        elif y < 3:
            c = (0.1, 0.9, 0.1)
        if y == 5:
            c = (0.1, 0.2, 1.2)
        if (x, y) == (5, 4):
            c = (3.0, 3.0, 3.0)
        row.append(c)
    slide.append(row)
write_pfm("slide8x6.pfm", W, H, slide)

E = 4
emit = []
for y in range(E):
    row = []
    for x in range(E):
        # One hue at 16 levels: bilinear lookups stay on one chromaticity, so spectral
        # upsampling fits few of the RGB-to-spectrum table's columns (the test stays fast).
        k = 0.1 + 1.9 * ((3 * x + 5 * y) % 16) / 15
        if (x, y) == (1, 2):
            k = 0.0
        row.append((k, 0.75 * k, 0.5 * k))
    emit.append(row)
write_pfm("emit4x4.pfm", E, E, emit)
