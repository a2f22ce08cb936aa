"""Writes env_grey.pfm (README.md here): env_sky.pfm with each texel replaced by its
Rec. 709 luminance in all three channels, a neutral sky that pbrt-v4's spectral rendering
and rayfarm's RGB photon transport see alike. Plain Python."""
import struct

with open("env_sky.pfm", "rb") as f:
    magic, dims, scale, body = f.read().split(b"\n", 3)
w, h = map(int, dims.split())
v = struct.unpack(f"<{w * h * 3}f", body[: w * h * 12])
grey = []
for i in range(w * h):
    r, g, b = v[3 * i : 3 * i + 3]
    grey += [0.2126 * r + 0.7152 * g + 0.0722 * b] * 3
with open("env_grey.pfm", "wb") as f:
    f.write(b"PF\n%d %d\n-1.0\n" % (w, h))
    f.write(struct.pack(f"<{len(grey)}f", *grey))
