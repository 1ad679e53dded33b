"""Tracks from Python: built-in, TORCS files (the four of ../shared/tracks and, when it is
installed, every track of Debian's torcs-data), errors."""
import math
from pathlib import Path
from xml.parsers import expat

import numpy as np
import pytest
from conftest import SHARED_TRACKS, in_ci

import dirl

TORCS_TRACKS = Path("/usr/share/games/torcs/tracks")
TORCS_TRACK_COUNT = 38  # in Debian's torcs-data (TORCS 1.3.7)
TORCS_TRACK_FILES = sorted(p for p in TORCS_TRACKS.glob("*/*/*.xml") if p.stem == p.parent.name)
# TORCS's `unit`s of lengths and angles (GfParmGetNum), to SI.
UNITS = {"": 1.0, "m": 1.0, "cm": 0.01, "mm": 0.001, "km": 1000.0, "ft": 0.3048, "feet": 0.3048,
         "in": 0.0254, "inch": 0.0254, "inches": 0.0254, "deg": math.pi / 180.0, "rad": 1.0}


def read_torcs_xml(path):
    """The element tree of a TORCS file as (tag, attributes, children), read by expat as TORCS
    reads it, apart from external entities, which are not read: references to entities that
    the DOCTYPE does not declare expand to nothing (expat skips them when an external DTD is
    named)."""
    root = ("", {}, [])
    stack = [root]

    def start(tag, attrs):
        node = (tag, attrs, [])
        stack[-1][2].append(node)
        stack.append(node)

    parser = expat.ParserCreate()
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    parser.ExternalEntityRefHandler = lambda *args: 1  # handled: nothing is read
    parser.SkippedEntityHandler = lambda name, is_parameter_entity: None
    parser.StartElementHandler = start
    parser.EndElementHandler = lambda tag: stack.pop()
    parser.Parse(Path(path).read_bytes(), True)
    return root[2][0]


def _section(node, name):
    return next((c for c in node[2] if c[0] == "section" and c[1].get("name", "").lower() == name.lower()), None)


def _att(node, kind, name):
    return next((c[1] for c in node[2] if c[0] == kind and c[1].get("name") == name), None)


def _num(node, name, default=None):
    att = _att(node, "attnum", name)
    return default if att is None else float(att["val"]) * UNITS[att.get("unit", "").strip().lower()]


def torcs_length(path):
    """The main track's length as TORCS's loader (track4.cpp) builds it from the segment list:
    a straight is `lg` long; a curve `(radius + end radius) / 2 * arc`, cut into steps
    (`profil steps`, or where that is 1 `int(length / profil steps length) + 1`, one step for a
    `linear` profile); a spiral's steps are of one length, their radius changing linearly from
    `radius` to `end radius`, that length scaled so that the steps turn exactly `arc`."""
    main = _section(read_torcs_xml(path), "Main Track")
    global_step = _num(main, "profil steps length", 0.0)
    segments = _section(main, "Track Segments") or _section(main, "segments")
    total = 0.0
    for seg in (c for c in segments[2] if c[0] == "section"):
        if _att(seg, "attstr", "type")["val"] == "str":
            total += _num(seg, "lg")
            continue
        radius = _num(seg, "radius")
        end_radius = _num(seg, "end radius", radius)
        arc = _num(seg, "arc")
        length = (radius + end_radius) / 2.0 * arc
        steps = 1
        if (_att(seg, "attstr", "profil") or {"val": "spline"})["val"] == "spline":
            steps = int(_num(seg, "profil steps", 1.0))
            if steps == 1:
                step = _num(seg, "profil steps length", global_step)
                steps = int(length / step) + 1 if step else 1
        if end_radius != radius and steps > 1:
            dr = (end_radius - radius) / (steps - 1)
            turned = sum(length / steps / (radius + k * dr) for k in range(steps))
            length *= arc / turned
        total += length
    return total


def _torcs_data_missing():
    msg = f"torcs-data is not installed (no tracks under {TORCS_TRACKS}; apt-get install torcs-data)"
    if in_ci():
        pytest.fail(msg + " (CI must not skip; scripts/test.sh installs it under CI=true)")
    pytest.skip(msg)


def test_builtin_tracks_are_listed_and_load():
    names = dirl.list_tracks()
    for name in dirl.BUILTIN_TRACKS:
        assert name in names
        t = dirl.load_track(name)
        assert t.length > 1000 and t.width > 5
        assert t.closure_gap < 0.05
    assert dirl.DEFAULT_TRACK in dirl.BUILTIN_TRACKS


@pytest.mark.parametrize("name", sorted(SHARED_TRACKS))
def test_shared_torcs_tracks_match_torcs_lengths(shared_track, name):
    t = dirl.load_track(shared_track(name))
    assert abs(t.length - SHARED_TRACKS[name]) < 0.5, (t.length, SHARED_TRACKS[name])
    assert t.closure_gap < 0.5


@pytest.mark.parametrize("name", sorted(SHARED_TRACKS))
def test_torcs_length_of_the_test_matches_torcs(shared_track, name):
    # The computation the torcs-data test compares dirl with gives TORCS's own figures.
    assert abs(torcs_length(shared_track(name)) - SHARED_TRACKS[name]) < 0.05


def test_torcs_data_has_all_its_tracks():
    if not TORCS_TRACK_FILES:
        _torcs_data_missing()
    assert len(TORCS_TRACK_FILES) == TORCS_TRACK_COUNT, [str(p) for p in TORCS_TRACK_FILES]


@pytest.mark.parametrize(
    "path", TORCS_TRACK_FILES or [None], ids=lambda p: f"{p.parent.parent.name}/{p.stem}" if p else "missing"
)
def test_torcs_data_tracks_load_with_torcs_lengths(path):
    if path is None:
        _torcs_data_missing()
    t = dirl.load_track(path)
    want = torcs_length(path)
    assert abs(t.length - want) < 0.5, (t.length, want)
    assert t.closure_gap < 0.5, t.closure_gap


def _track_file(tmp_path, prolog, body):
    f = tmp_path / "t.xml"
    f.write_text(
        f'{prolog}<params name="t"><section name="Main Track"><attnum name="width" val="12"/>'
        f'<section name="Track Segments">{body}'
        '<section name="a"><attstr name="type" val="str"/><attnum name="lg" val="1&gone;00"/></section>'
        "</section></section></params>"
    )
    return f


def test_undeclared_entities_expand_to_nothing_as_in_torcs(tmp_path):
    # As in torcs-data's e-track-4: a DOCTYPE naming an external DTD, an entity it never declares.
    prolog = '<?xml version="1.0"?><!DOCTYPE params SYSTEM "params.dtd" [<!ENTITY s SYSTEM "/etc/passwd">]>'
    f = _track_file(tmp_path, prolog, "&s;&default-objects;")
    assert dirl.load_track(f).length == pytest.approx(100.0)
    assert torcs_length(f) == pytest.approx(100.0)
    # Without an external DTD, TORCS (expat) refuses them, and so does dirl.
    f = _track_file(tmp_path, "", "&default-objects;")
    with pytest.raises(dirl.TrackError, match=r"t\.xml.*unknown entity reference 'default-objects'"):
        dirl.load_track(f)
    with pytest.raises(expat.ExpatError, match="undefined entity"):
        read_torcs_xml(f)


def test_centerline_is_a_closed_loop_of_the_right_length():
    t = dirl.load_track("dirl-technical")
    pts = t.centerline(2.0)
    assert pts.dtype == np.float64 and pts.shape[1] == 3
    seg = np.diff(np.vstack([pts, pts[:1]]), axis=0)
    perimeter = np.linalg.norm(seg[:, :2], axis=1).sum()
    assert abs(perimeter - t.length) / t.length < 1e-3
    with pytest.raises(ValueError, match="spacing_m"):
        t.centerline(0.0)


def test_bad_tracks_raise_track_error_naming_the_problem(tmp_path):
    with pytest.raises(dirl.TrackError, match="unknown track name"):
        dirl.load_track("no-such-track")
    with pytest.raises(dirl.TrackError, match="directory"):
        dirl.load_track(tmp_path)
    empty = tmp_path / "empty.xml"
    empty.write_text("")
    with pytest.raises(dirl.TrackError, match="empty"):
        dirl.load_track(empty)
    binary = tmp_path / "binary.xml"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(dirl.TrackError, match="binary.xml"):
        dirl.load_track(binary)
    bad = tmp_path / "bad.xml"
    bad.write_text(
        '<params><section name="Main Track"><attnum name="width" val="10"/>'
        '<section name="Track Segments"><section name="turn 9"><attstr name="type" val="lft"/>'
        '<attnum name="arc" val="90" unit="deg"/></section></section></section></params>'
    )
    with pytest.raises(dirl.TrackError, match=r"bad\.xml.*turn 9.*radius"):
        dirl.load_track(bad)
    with pytest.raises(TypeError):
        dirl.load_track(42)
