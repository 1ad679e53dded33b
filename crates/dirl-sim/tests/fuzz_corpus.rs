//! The fuzzer's inputs on stable Rust: every file of the committed seed corpus
//! (fuzz/corpus/track_xml/) and every input that once crashed a fuzz target
//! (tests/fuzz-regressions/, named after what went wrong) goes through `Track::from_bytes`,
//! and the tracks that load through the same queries and checks as under the fuzzer
//! (fuzz/src/lib.rs, included here). Any input must give a track or an error, never a panic.

#[path = "../../../fuzz/src/lib.rs"]
mod checks;

use std::path::{Path, PathBuf};

use dirl_sim::track::Track;

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    out.sort();
    out
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Parses `path` and, if it loads, runs the fuzz targets' checks (physics for short tracks).
fn run(path: &Path) -> Result<Track, String> {
    let bytes = std::fs::read(path).unwrap();
    match Track::from_bytes(&bytes, &path.display().to_string()) {
        Ok(track) => {
            checks::exercise(&track);
            checks::exercise_env(track.clone());
            Ok(track)
        }
        Err(e) => Err(e.to_string()),
    }
}

#[test]
fn every_seed_of_the_fuzz_corpus_loads_or_is_an_error() {
    let corpus = files(&root().join("../../fuzz/corpus/track_xml"));
    assert!(corpus.len() >= 15, "the seed corpus has only {} files", corpus.len());
    let mut loaded = 0;
    for path in &corpus {
        if run(path).is_ok() {
            loaded += 1;
        }
    }
    // The built-in tracks and the two small hand-written ones load; the malformed ones do not.
    assert!(loaded >= 5, "only {loaded} of {} seeds loaded", corpus.len());
}

#[test]
fn every_fuzz_regression_is_an_error_not_a_crash() {
    let dir = root().join("tests/fuzz-regressions");
    let found = files(&dir);
    assert!(!found.is_empty());
    for path in &found {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let result = run(path);
        // What each one must say, so that a regression cannot hide behind another error.
        let want = match name.as_str() {
            // 40 straights of 100 km and a 2,500 km curve: the station table (a pose a metre)
            // and centerline() asked for 156 GB.
            "centerline-of-a-6500-km-track.xml" => "longer than 100 km",
            // A height of 1e306 km (finite in the file, infinite in metres) and a grade of
            // 1e300: heights became NaN and reached the queries.
            "nan-height-from-huge-z-and-grade.xml" => "out of range",
            // (track_segments) A straight 5e-315 m long with profil linear: its slope, a
            // height difference divided by that length, was infinite and the heights NaN.
            "nan-slope-of-a-subnormal-length-segment.xml" => "length 5.30500645e-315 m is out of range",
            other => panic!("{other}: add its expected error to this test"),
        };
        match result {
            Ok(_) => panic!("{name}: loaded, expected an error containing {want:?}"),
            Err(e) => assert!(e.contains(want), "{name}: {e}"),
        }
    }
}

/// Builds a one-segment-list track file.
fn track_xml(segments: &str) -> String {
    format!(
        r#"<params name="t"><section name="Main Track"><attnum name="width" val="12"/>
        <section name="Track Segments">{segments}</section></section></params>"#
    )
}

fn square(extra: &str) -> String {
    let mut s = String::new();
    for i in 0..4 {
        s.push_str(&format!(r#"<section name="s{i}"><attstr name="type" val="str"/><attnum name="lg" val="100"/>{extra}</section>"#));
        s.push_str(&format!(
            r#"<section name="c{i}"><attstr name="type" val="rgt"/><attnum name="radius" val="30"/><attnum name="arc" unit="deg" val="90"/></section>"#
        ));
    }
    track_xml(&s)
}

#[test]
fn absurd_values_are_refused_with_the_reason() {
    assert!(Track::from_xml(&square(""), "ok.xml").is_ok());
    for (extra, want) in [
        // Finite in the file, infinite once converted to metres.
        (r#"<attnum name="z start left" unit="km" val="1e306"/>"#, "out of range"),
        (r#"<attnum name="z end right" val="20000"/>"#, "z end right is out of range"),
        (r#"<attnum name="grade" val="1e300"/>"#, "grade"),
        (r#"<attnum name="profil end tangent" val="-50"/>"#, "profil end tangent is out of range"),
        (r#"<attnum name="profil steps" val="1e9"/>"#, "profil steps"),
        (r#"<attnum name="profil steps length" val="1e-300"/>"#, "steps is more than"),
    ] {
        let e = Track::from_xml(&square(extra), "bad.xml").err().unwrap_or_else(|| panic!("{extra} loaded")).to_string();
        assert!(e.contains(want) && e.contains("bad.xml"), "{extra}: {e}");
    }
    // Grades that are each in range but together climb beyond the height limit.
    let climb: String = (0..30)
        .map(|i| format!(r#"<section name="u{i}"><attstr name="type" val="str"/><attnum name="lg" val="1000"/><attnum name="grade" val="1"/></section>"#))
        .collect();
    let e = Track::from_xml(&track_xml(&climb), "climb.xml").unwrap_err().to_string();
    assert!(e.contains("reach a height"), "{e}");
    // 1,001 straights of 100 m are 100.1 km.
    let long: String = (0..1001)
        .map(|i| format!(r#"<section name="l{i}"><attstr name="type" val="str"/><attnum name="lg" val="100"/></section>"#))
        .collect();
    let e = Track::from_xml(&track_xml(&long), "long.xml").unwrap_err().to_string();
    assert!(e.contains("longer than 100 km") && e.contains("segment 1000"), "{e}");
}

#[test]
fn centerline_spacing_has_a_floor() {
    let t = Track::load("dirl-speedway").unwrap();
    let n = t.centerline(0.0).len();
    assert_eq!(n, t.centerline(0.01).len());
    assert_eq!(n, t.centerline(f64::NAN).len());
    assert!(n as f64 <= t.length() / 0.01 + 1.0);
}
