"""Tracks from Python: built-in, TORCS files, errors."""
import numpy as np
import pytest
from conftest import SHARED_TRACKS

import dirl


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
