//! Well-formed track files generated from structured input: every attribute dirl reads, with
//! values from the ordinary to the absurd (NaN, inf, huge, negative, every unit), so that the
//! fuzzer spends its time in the value checks and the geometry rather than in XML syntax. The
//! tracks that load are queried, and short ones get collision meshes, an expert and physics.
#![no_main]

use arbitrary::Arbitrary;
use dirl_sim::track::Track;
use libfuzzer_sys::fuzz_target;
use std::fmt::Write;

const UNITS: &[&str] = &["", "m", "cm", "mm", "km", "ft", "in", "deg", "rad", "%", "mph", "bogus"];

#[derive(Arbitrary, Debug)]
enum Num {
    /// Any f64 bit pattern (NaN, inf, subnormal, 1e308, ...).
    Raw(f64),
    /// A tenth of a small integer, the common case.
    Small(i16),
    Int(u32),
}

#[derive(Arbitrary, Debug)]
struct Att {
    value: Num,
    unit: u8,
}

impl Att {
    fn write(&self, out: &mut String, name: &str) {
        let v = match self.value {
            Num::Raw(v) => format!("{v:e}"),
            Num::Small(v) => format!("{}", f64::from(v) / 10.0),
            Num::Int(v) => v.to_string(),
        };
        let unit = UNITS[self.unit as usize % UNITS.len()];
        let _ = write!(out, r#"<attnum name="{name}" unit="{unit}" val="{v}"/>"#);
    }
}

#[derive(Arbitrary, Debug)]
struct Side {
    width: Option<Att>,
    start_width: Option<Att>,
    end_width: Option<Att>,
    barrier: Option<u8>,
}

fn write_side(out: &mut String, which: &str, side: &Option<Side>) {
    let Some(side) = side else { return };
    let _ = write!(out, r#"<section name="{which} Side">"#);
    for (name, att) in [("width", &side.width), ("start width", &side.start_width), ("end width", &side.end_width)] {
        if let Some(a) = att {
            a.write(out, name);
        }
    }
    out.push_str("</section>");
    if let Some(b) = side.barrier {
        let style = ["wall", "fence", "curb", "no barrier"][b as usize % 4];
        let _ = write!(out, r#"<section name="{which} Barrier"><attstr name="style" val="{style}"/></section>"#);
    }
}

const SEG_NUMS: &[&str] = &[
    "lg",
    "radius",
    "end radius",
    "arc",
    "z start",
    "z end",
    "z start left",
    "z start right",
    "z end left",
    "z end right",
    "grade",
    "banking start",
    "banking end",
    "profil steps",
    "profil steps length",
    "profil start tangent",
    "profil end tangent",
    "profil start tangent left",
    "profil end tangent left",
    "profil start tangent right",
    "profil end tangent right",
];

#[derive(Arbitrary, Debug)]
struct Seg {
    kind: u8,
    profil: u8,
    /// (index into SEG_NUMS, value): the attributes this segment sets.
    nums: Vec<(u8, Att)>,
    left: Option<Side>,
    right: Option<Side>,
}

#[derive(Arbitrary, Debug)]
struct Spec {
    width: Att,
    steps_length: Option<Att>,
    left: Option<Side>,
    right: Option<Side>,
    segments: Vec<Seg>,
    physics: bool,
}

fn to_xml(spec: &Spec) -> String {
    let mut x = String::from(r#"<?xml version="1.0"?><params name="fuzz"><section name="Main Track">"#);
    spec.width.write(&mut x, "width");
    if let Some(a) = &spec.steps_length {
        a.write(&mut x, "profil steps length");
    }
    write_side(&mut x, "Left", &spec.left);
    write_side(&mut x, "Right", &spec.right);
    x.push_str(r#"<section name="Track Segments">"#);
    for (i, seg) in spec.segments.iter().enumerate() {
        let kind = ["str", "lft", "rgt", "xyz"][seg.kind as usize % 4];
        let _ = write!(x, r#"<section name="s{i}"><attstr name="type" val="{kind}"/>"#);
        match seg.profil % 3 {
            0 => {}
            1 => x.push_str(r#"<attstr name="profil" val="linear"/>"#),
            _ => x.push_str(r#"<attstr name="profil" val="spline"/>"#),
        }
        for (k, att) in &seg.nums {
            att.write(&mut x, SEG_NUMS[*k as usize % SEG_NUMS.len()]);
        }
        write_side(&mut x, "Left", &seg.left);
        write_side(&mut x, "Right", &seg.right);
        x.push_str("</section>");
    }
    x.push_str("</section></section></params>");
    x
}

fuzz_target!(|spec: Spec| {
    let xml = to_xml(&spec);
    // To turn a crash into an XML regression file: DIRL_FUZZ_PRINT=1 cargo fuzz run
    // track_segments <crash file> prints the generated track file.
    if std::env::var_os("DIRL_FUZZ_PRINT").is_some() {
        eprintln!("{xml}");
    }
    if let Ok(track) = Track::from_xml(&xml, "fuzz.xml") {
        dirl_fuzz::exercise(&track);
        if spec.physics {
            dirl_fuzz::exercise_env(track);
        }
    }
});
