//! Every track of an installed Debian `torcs-data` (38 of them, under
//! /usr/share/games/torcs/tracks/<category>/<name>/<name>.xml) loads and closes on itself.
//! Without torcs-data the test is skipped, except under CI=true, where it fails.
//! (tests/test_tracks.py also checks each length against one computed from the file.)

use std::path::{Path, PathBuf};

use dirl_sim::track::Track;

const TORCS_TRACKS: &str = "/usr/share/games/torcs/tracks";
const TORCS_TRACK_COUNT: usize = 38;

/// `<category>/<name>/<name>.xml` under `root`, sorted.
fn track_files(root: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for category in std::fs::read_dir(root).into_iter().flatten().flatten() {
        for dir in std::fs::read_dir(category.path()).into_iter().flatten().flatten() {
            let file = dir.path().join(format!("{}.xml", dir.file_name().to_string_lossy()));
            if file.is_file() {
                files.push(file);
            }
        }
    }
    files.sort();
    files
}

/// The installed torcs-data track files; None (the test skips) when there are none, except
/// under CI=true, where that fails.
fn installed_track_files() -> Option<Vec<PathBuf>> {
    let files = track_files(Path::new(TORCS_TRACKS));
    if files.is_empty() {
        if std::env::var("CI").is_ok_and(|v| v == "true" || v == "1") {
            panic!("no TORCS tracks under {TORCS_TRACKS}: install torcs-data (CI must not skip)");
        }
        eprintln!("SKIP: torcs-data is not installed (no tracks under {TORCS_TRACKS})");
        return None;
    }
    Some(files)
}

#[test]
fn every_installed_torcs_track_loads_and_closes() {
    let Some(files) = installed_track_files() else { return };
    assert_eq!(files.len(), TORCS_TRACK_COUNT, "{files:?}");
    let mut failures = Vec::new();
    for file in &files {
        match Track::load_file(file) {
            Ok(t) if t.length() > 100.0 && t.closure_gap() < 0.5 => {}
            Ok(t) => {
                let (length, gap) = (t.length(), t.closure_gap());
                failures.push(format!("{}: length {length} m, closure gap {gap} m", file.display()));
            }
            Err(e) => failures.push(e.to_string()),
        }
    }
    assert!(failures.is_empty(), "{} of {} tracks fail:\n{}", failures.len(), files.len(), failures.join("\n"));
}

#[test]
fn every_installed_torcs_track_has_a_graphic_section_and_none_is_a_night_track() {
    // What docs/rendering.md says of torcs-data's `Graphic` sections: every file has one,
    // and none is a night (a dark background or a dim light). The lights range from
    // e-track-4's (ambient 0.4, diffuse 0.6) to ambient 0.08 with diffuse 1 (alpine-2).
    let Some(files) = installed_track_files() else { return };
    let mean = |c: [f32; 3]| (c[0] + c[1] + c[2]) / 3.0;
    for file in &files {
        let g = Track::load_file(file).unwrap().look.graphic;
        let name = file.display();
        assert!(g.ambient.is_some(), "{name}: no ambient colour");
        let diffuse = g.diffuse.unwrap_or(dirl_sim::track::Graphic::TORCS_DIFFUSE);
        assert!(mean(diffuse) >= 0.55, "{name}: diffuse {diffuse:?}");
        if let Some(bg) = g.background {
            assert!(mean(bg) >= 0.29, "{name}: background {bg:?}");
        }
        if let Some(p) = g.light_position {
            assert!(p[2] > 0.0, "{name}: the light is below the horizon ({p:?})");
        }
    }
}
