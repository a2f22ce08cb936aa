"""Helpers shared by pbrt_scenes.py and pbrt_collection.py: running `rayfarm render` and pbrt-v4,
reading what they print, rewriting a pbrt-v4 file's Film, and reading EXR files.

Nothing here decides what is measured; the two scripts do. EXR reading needs numpy and the OpenEXR
module (the bench venv of bench/README.md has both); the functions that only run programs and rewrite
text need neither, so that pbrt_collection.py runs on a bare python3.
"""
import hashlib
import os
import re
import resource
import subprocess
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RAYFARM = os.path.join(ROOT, "target", "release", "rayfarm")
# pbrt-v4 as ../shared/tools/pbrt-v4/setup.sh unpacks it into a checkout's target/; the main
# checkout's copy serves any worktree that has not run setup.sh itself.
PBRT_CANDIDATES = [
    os.path.join(ROOT, "target", "tools", "pbrt-v4", "pbrt"),
    os.path.join(os.path.dirname(ROOT), "main", "target", "tools", "pbrt-v4", "pbrt"),
]
ANSI = re.compile(r"\x1b\[[0-9;]*m")


def default_pbrt():
    for p in PBRT_CANDIDATES:
        if os.path.exists(p):
            return p
    return PBRT_CANDIDATES[0]


def cpu_children():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run(cmd, log, timeout, cwd=None):
    """Runs cmd; returns (rc, stdout, stderr, wall s, cpu s). rc None on timeout. Appends to log."""
    c0, t0 = cpu_children(), time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=cwd,
                           errors="replace")
        rc, out, err = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired as e:
        rc = None
        out = e.stdout.decode(errors="replace") if isinstance(e.stdout, bytes) else (e.stdout or "")
        err = e.stderr.decode(errors="replace") if isinstance(e.stderr, bytes) else (e.stderr or "")
    wall, cpu = time.perf_counter() - t0, cpu_children() - c0
    if log:
        with open(log, "a") as f:
            f.write(f"$ {' '.join(cmd)}\n{out[-4000:]}{err[-4000:]}\n[rc {rc}, {wall:.2f} s wall, {cpu:.2f} s cpu]\n")
    return rc, ANSI.sub("", out), ANSI.sub("", err), wall, cpu


def rayfarm_warnings(stderr):
    """The WARN lines rayfarm's log prints (each once, in order), without the log prefix."""
    seen = []
    for line in stderr.splitlines():
        if " WARN " in line or line.startswith("WARN"):
            w = line.split("WARN", 1)[1].strip()
            w = re.sub(r"^[\w:]+: ", "", w)  # the tracing target, e.g. "rayfarm: "
            if w not in seen:
                seen.append(w)
    return seen


def rayfarm_error(rc, stdout, stderr):
    """The first line of rayfarm's error (anyhow's "Error: ..."), or a stand-in when there is none."""
    if rc is None:
        return "timed out"
    lines = [l.strip() for l in stderr.splitlines() if l.strip()]
    for i, l in enumerate(lines):
        if l.startswith("Error:"):
            first = l[len("Error:"):].strip()
            # "Error: building X" keeps its cause: the line after "Caused by:".
            rest = lines[i + 1:]
            if rest and rest[0].startswith("Caused by"):
                cause = next((r for r in rest[1:] if r), "")
                first += " — " + re.sub(r"^\d+:\s*", "", cause)
            return first or (rest[0] if rest else "error")
    for l in lines:
        if " ERROR " in l or "panicked" in l:
            return l
    return f"exit status {rc}" + (f": {lines[-1]}" if lines else "")


def rayfarm_timing(stdout):
    """(render s, parse s, build s) from rayfarm render's summary line, or Nones."""
    m = re.search(r"([0-9.]+) s render \(([0-9.]+) s parse, ([0-9.]+) s build\)", stdout)
    return tuple(float(g) for g in m.groups()) if m else (None, None, None)


def pbrt_render_seconds(stdout):
    """pbrt-v4's own render time: the last "(12.3s)" of its progress bar, or None."""
    found = re.findall(r"\(([0-9.]+)s\)", stdout)
    return float(found[-1]) if found else None


def pbrt_error(stdout, stderr):
    for l in (stderr + "\n" + stdout).splitlines():
        if "Error" in l or "error" in l:
            return l.strip()
    tail = [l for l in (stderr + stdout).splitlines() if l.strip()]
    return tail[-1].strip() if tail else "failed"


def split_comment(line):
    """(code, comment) of one pbrt line: '#' outside a string starts a comment."""
    in_str = False
    for i, ch in enumerate(line):
        if ch == '"':
            in_str = not in_str
        elif ch == "#" and not in_str:
            return line[:i], line[i:]
    return line, ""


FILM_SIZE = re.compile(r'"integer\s+[xy]resolution"\s*(\[\s*[-0-9]+\s*\]|[-0-9]+)')
FILM_FP16 = re.compile(r'"bool\s+savefp16"\s*(\[\s*\w+\s*\]|\w+)')
FILM = re.compile(r'^(\s*Film\s+"[^"]*")')


def rewrite_film(text, width, height):
    """The file with its Film at width×height and savefp16 false (full-float EXR). The old size and
    savefp16 parameters are dropped wherever they are written (they are Film's only), and the new ones
    follow the Film's type. Errors when the file has no Film line of its own."""
    out, found = [], False
    for line in text.split("\n"):
        code, comment = split_comment(line)
        code = FILM_FP16.sub("", FILM_SIZE.sub("", code))
        m = FILM.match(code)
        if m and not found:
            found = True
            code = (m.group(1) + f' "integer xresolution" [ {width} ] "integer yresolution" [ {height} ]'
                    ' "bool savefp16" false' + code[m.end():])
        out.append(code + comment)
    if not found:
        raise ValueError("no Film directive at the start of a line")
    return "\n".join(out)


def film_size(text):
    """(x, y) resolution written in the file's non-comment text, or pbrt-v4's default 1280×720."""
    size = {"x": 1280, "y": 720}
    for line in text.split("\n"):
        code, _ = split_comment(line)
        for m in re.finditer(r'"integer\s+([xy])resolution"\s*\[?\s*([0-9]+)', code):
            size[m.group(1)] = int(m.group(2))
    return size["x"], size["y"]


def sha256_text(text):
    return hashlib.sha256(text.encode()).hexdigest()


def read_exr(path):
    """(H, W, 3) float64 linear RGB of an EXR (any R, G, B channel layout)."""
    import numpy as np
    import OpenEXR

    with OpenEXR.File(path, separate_channels=True) as f:
        ch = f.channels()

        def pick(c):
            if c in ch:  # the image itself before any layer (rayfarm also writes variance.R, …)
                return ch[c].pixels
            for n in ch:
                if n.endswith("." + c) and not n.startswith("variance."):
                    return ch[n].pixels
            raise KeyError(f"{path}: no channel {c} in {list(ch)}")

        return np.stack([pick("R"), pick("G"), pick("B")], axis=-1).astype(np.float64)
