//! dirl's own tracks, shipped inside the crate as TORCS track files (so they exercise the
//! same loader) and designed by `scripts/design_builtin_tracks.py` to close exactly.

/// The track the main job trains on when none is named.
pub const DEFAULT_TRACK: &str = "dirl-speedway";

/// Names of the built-in tracks.
pub const BUILTIN_TRACKS: &[&str] = &["dirl-speedway", "dirl-technical", "dirl-spirals"];

/// The XML text of a built-in track.
pub fn builtin_xml(name: &str) -> Option<&'static str> {
    Some(match name {
        "dirl-speedway" => include_str!("builtin/dirl-speedway.xml"),
        "dirl-technical" => include_str!("builtin/dirl-technical.xml"),
        "dirl-spirals" => include_str!("builtin/dirl-spirals.xml"),
        _ => return None,
    })
}
