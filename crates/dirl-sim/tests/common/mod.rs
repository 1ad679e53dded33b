//! Finding the real TORCS track files that tests use: ../shared/tracks (beside the checkout),
//! $DIRL_SHARED_TRACKS, or an installed torcs-data. Under CI=true a missing file is a failure,
//! never a skip.
#![allow(dead_code)]

use std::path::PathBuf;

pub const SHARED_TRACKS: &[(&str, &str, f64)] = &[
    ("g-track-1", "road", 2057.56),
    ("g-track-2", "road", 3185.83),
    ("g-track-3", "road", 2843.09),
    ("street-1", "road", 3823.04),
];

pub fn shared_track(name: &str) -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut candidates = Vec::new();
    if let Ok(d) = std::env::var("DIRL_SHARED_TRACKS") {
        candidates.push(PathBuf::from(d).join(format!("{name}.xml")));
    }
    candidates.push(root.join("../shared/tracks").join(format!("{name}.xml")));
    for cat in ["road", "oval", "dirt"] {
        candidates.push(PathBuf::from(format!("/usr/share/games/torcs/tracks/{cat}/{name}/{name}.xml")));
    }
    if let Some(p) = candidates.into_iter().find(|p| p.is_file()) {
        return Some(p);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true" || v == "1") {
        panic!("track file {name}.xml not found in ../shared/tracks, $DIRL_SHARED_TRACKS or torcs-data (CI must not skip)");
    }
    eprintln!("SKIP: track file {name}.xml not found (../shared/tracks, $DIRL_SHARED_TRACKS, torcs-data)");
    None
}
