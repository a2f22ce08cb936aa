"""Writes env_sky.pfm (core/tests/data/pbrt_v4/README.md): a 32 × 32 equal-area octahedral
sky, blue above the horizon (brighter towards the zenith), brown below, and a warm sun of
the texels within 10° of a direction 35° above the horizon. Needs numpy."""
import numpy as np

N = 32


def square_to_sphere(px, py):
    # pbrt-v4's equal-area mapping (Clarberg), from its definition.
    u, v = 2 * px - 1, 2 * py - 1
    up, vp = abs(u), abs(v)
    sd = 1 - (up + vp)
    r = 1 - abs(sd)
    phi = (1 if r == 0 else (vp - up) / r + 1) * np.pi / 4
    z = np.copysign(1 - r * r, sd)
    k = r * np.sqrt(max(0.0, 2 - r * r))
    return np.array([np.copysign(np.cos(phi), u) * k, np.copysign(np.sin(phi), v) * k, z])


img = np.zeros((N, N, 3), np.float32)
sun = np.array([0.55, 0.3, 0.78])
sun /= np.linalg.norm(sun)
for y in range(N):
    for x in range(N):
        w = square_to_sphere((x + 0.5) / N, (y + 0.5) / N)
        if w[2] > 0:
            img[y, x] = np.array([0.25, 0.45, 0.9]) * (0.4 + 0.6 * w[2])
        else:
            img[y, x] = np.array([0.35, 0.25, 0.12]) * (0.5 + 0.5 * (1 + w[2]))
        if w @ sun > 0.985:
            img[y, x] = [40.0, 30.0, 18.0]
with open("env_sky.pfm", "wb") as f:
    f.write(b"PF\n%d %d\n-1.0\n" % (N, N))
    f.write(img[::-1].astype("<f4").tobytes())  # PFM rows run bottom to top
