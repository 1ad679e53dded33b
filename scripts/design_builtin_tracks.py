"""Designs dirl's built-in tracks and writes them as TORCS track files.

Each design is a list of segments in which two straights have free lengths; those are solved
so that the track closes on itself exactly (the position after the last segment is linear in
the straight lengths). Spirals are laid out with TORCS's rule (equal-length steps whose radius
changes linearly, scaled to turn exactly `arc`), the same rule crates/dirl-sim implements.

Run: python scripts/design_builtin_tracks.py   (rewrites crates/dirl-sim/src/track/builtin/*.xml)
"""
import math
from pathlib import Path

OUT = Path(__file__).resolve().parent.parent / "crates/dirl-sim/src/track/builtin"


def steps_of(seg):
    kind, *a = seg["shape"]
    if kind == "str":
        return [(seg["length"], 0.0)]
    turn = 1.0 if kind == "lft" else -1.0
    r, er, arc = a
    n = seg.get("steps", 1)
    length = (r + er) / 2 * arc
    cur = length / n
    if er == r:
        return [(cur, turn / r)] * n
    dr = (er - r) / (n - 1)
    ang = sum(cur / (r + k * dr) for k in range(n))
    cur *= arc / ang
    return [(cur, turn / (r + k * dr)) for k in range(n)]


def advance(x, y, h, length, k):
    if k == 0:
        return x + length * math.cos(h), y + length * math.sin(h), h
    h2 = h + k * length
    return x + (math.sin(h2) - math.sin(h)) / k, y - (math.cos(h2) - math.cos(h)) / k, h2


def end_point(segs):
    x = y = h = 0.0
    for s in segs:
        for length, k in steps_of(s):
            x, y, h = advance(x, y, h, length, k)
    return x, y, h


def solve(segs, free):
    """Sets the lengths of the two straights named in `free` so the track closes."""
    base = [dict(s) for s in segs]
    for i in free:
        base[i]["length"] = 0.0
    x0, y0, h = end_point(base)
    assert abs((h % (2 * math.pi)) - 0) < 1e-9 or abs(h - 2 * math.pi) < 1e-9, h
    cols = []
    for i in free:
        trial = [dict(s) for s in base]
        trial[i]["length"] = 1.0
        x1, y1, _ = end_point(trial)
        cols.append((x1 - x0, y1 - y0))
    (a, c), (b, d) = cols
    det = a * d - b * c
    l1 = (-x0 * d + b * y0) / det
    l2 = (-a * y0 + c * x0) / det
    assert l1 > 1 and l2 > 1, (l1, l2)
    for i, length in zip(free, (l1, l2), strict=True):
        base[i]["length"] = length
    x, y, _ = end_point(base)
    assert math.hypot(x, y) < 1e-6
    return base


def seg_xml(i, s):
    kind, *a = s["shape"]
    lines = [f'      <section name="{s.get("name", f"s{i}")}">', f'        <attstr name="type" val="{kind}"/>']
    if kind == "str":
        lines.append(f'        <attnum name="lg" unit="m" val="{s["length"]:.6f}"/>')
    else:
        r, er, arc = a
        lines.append(f'        <attnum name="radius" unit="m" val="{r:g}"/>')
        if er != r:
            lines.append(f'        <attnum name="end radius" unit="m" val="{er:g}"/>')
        lines.append(f'        <attnum name="arc" unit="deg" val="{math.degrees(arc):.6f}"/>')
        lines.append(f'        <attnum name="profil steps" val="{s.get("steps", 1)}"/>')
    for key, attr, unit in (("z_end", "z end", "m"), ("bank_end", "banking end", "deg")):
        if key in s:
            lines.append(f'        <attnum name="{attr}" unit="{unit}" val="{s[key]:g}"/>')
    lines.append("      </section>")
    return "\n".join(lines)


def min_clearance(segs, skip=90.0):
    """Smallest distance between two points of the centre line more than `skip` m apart along it."""
    pts, x, y, h, s = [], 0.0, 0.0, 0.0, 0.0
    for seg in segs:
        for length, k in steps_of(seg):
            n = max(1, int(length / 3))
            for j in range(n):
                px, py, _ = advance(x, y, h, length * j / n, k)
                pts.append((s + length * j / n, px, py))
            x, y, h = advance(x, y, h, length, k)
            s += length
    best = math.inf
    for i, (si, xi, yi) in enumerate(pts):
        for sj, xj, yj in pts[i + 1:]:
            if min(abs(si - sj), s - abs(si - sj)) > skip:
                best = min(best, math.hypot(xi - xj, yi - yj))
    return best


def write(name, title, desc, width, side, segs):
    clearance = min_clearance(segs)
    assert clearance > width + 2 * side + 10, f"{name}: parts of the track are only {clearance:.1f} m apart"
    body = "\n".join(seg_xml(i, s) for i, s in enumerate(segs))
    total = sum(step for s in segs for step, _ in steps_of(s))
    text = f"""<?xml version="1.0" encoding="UTF-8"?>
<!-- {title}: a built-in track of dirl, designed by scripts/design_builtin_tracks.py.
     {desc} Length {total:.2f} m. Same format as TORCS's track files. -->
<!DOCTYPE params SYSTEM "params.dtd">
<params name="{title}" type="param" mode="mw">
  <section name="Header">
    <attstr name="name" val="{name}"/>
    <attstr name="category" val="road"/>
    <attnum name="version" val="4"/>
    <attstr name="author" val="dirl"/>
    <attstr name="description" val="{desc}"/>
  </section>
  <section name="Main Track">
    <attnum name="width" unit="m" val="{width:g}"/>
    <attnum name="profil steps length" unit="m" val="10"/>
    <section name="Left Side"><attnum name="width" unit="m" val="{side:g}"/></section>
    <section name="Right Side"><attnum name="width" unit="m" val="{side:g}"/></section>
    <section name="Left Barrier"><attstr name="style" val="wall"/></section>
    <section name="Right Barrier"><attstr name="style" val="wall"/></section>
    <section name="Track Segments">
{body}
    </section>
  </section>
</params>
"""
    (OUT / f"{name}.xml").write_text(text)
    print(f"{name}: {len(segs)} segments, {total:.2f} m, clearance {clearance:.1f} m")


D = math.radians
S = lambda name, length=0.0, **kw: dict(name=name, shape=("str",), length=length, **kw)
L = lambda name, r, arc, er=None, **kw: dict(name=name, shape=("lft", r, er or r, D(arc)), **kw)
R = lambda name, r, arc, er=None, **kw: dict(name=name, shape=("rgt", r, er or r, D(arc)), **kw)

speedway = [
    S("start straight", 300, z_end=0), L("turn 1", 100, 45, bank_end=-4), L("turn 1b", 90, 45, z_end=1.5, bank_end=-6),
    S("back chute"), L("turn 2", 90, 45, bank_end=-3), R("kink", 400, 20, bank_end=0), L("turn 2b", 80, 65, z_end=2),
    S("back straight"), L("turn 3", 150, 90, bank_end=-6, z_end=1), L("turn 4", 280, 90, bank_end=-2),
    S("run to line", 150, z_end=0, bank_end=0),
]
technical = [
    S("start", 200), R("t1", 45, 90), S("a", 200), L("t2", 30, 90), R("t3", 60, 60), S("b", 90),
    L("hairpin", 25, 180), S("c"), R("t5", 80, 75), L("t6", 80, 45), S("d", 60), L("t7", 35, 80),
    R("chicane a", 50, 35), L("chicane b", 50, 35), S("e"), L("t9", 60, 110),
]
spirals = [
    S("start", 250), L("spiral in", 200, 60, er=60, steps=20), L("apex", 60, 40, steps=6),
    L("spiral out", 60, 80, er=180, steps=20), S("a"), R("s-bend a", 120, 45, er=60, steps=10),
    L("s-bend b", 60, 45, er=120, steps=10), S("b", 60), L("s3", 80, 90, er=50, steps=16), S("c"),
    L("s4", 50, 60, er=140, steps=16), L("tail", 140, 30, steps=6), S("finish", 80),
]


def fix_turn(segs):
    """Adds the arc still missing to 360 degrees to the last curve."""
    total = sum(s["shape"][3] * (1 if s["shape"][0] == "lft" else -1) for s in segs if s["shape"][0] != "str")
    last = max(i for i, s in enumerate(segs) if s["shape"][0] != "str")
    kind, r, er, arc = segs[last]["shape"]
    sign = 1 if kind == "lft" else -1
    segs[last]["shape"] = (kind, r, er, arc + sign * (2 * math.pi - total))
    assert segs[last]["shape"][3] > 0
    return segs


if __name__ == "__main__":
    write("dirl-speedway", "dirl Speedway", "Fast flowing circuit with long straights and wide banked curves (default).",
          15, 6, solve(fix_turn(speedway), [3, 7]))
    write("dirl-technical", "dirl Technical", "Technical road course with tight curves, a hairpin and a chicane.",
          12, 5, solve(fix_turn(technical), [7, 14]))
    write("dirl-spirals", "dirl Spirals", "Curves that tighten and open (spirals with end radius).",
          13, 5, solve(fix_turn(spirals), [4, 9]))
