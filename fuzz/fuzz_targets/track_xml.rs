//! Arbitrary bytes as a track file: the path of `Track::load_file` once the file is read
//! (UTF-8 check, XML parse, segment list, geometry, station table), then the track queries.
#![no_main]

use dirl_sim::track::Track;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(track) = Track::from_bytes(data, "fuzz.xml") {
        dirl_fuzz::exercise(&track);
    }
});
