//! Reading TORCS track XML (`params` files, version 4, and the attributes of version 3 files)
//! into a [`TrackSpec`]: the main track's width and sides and its list of segments, every
//! number converted to SI by its `unit`.
//!
//! TORCS files start with a DOCTYPE that declares external entities (`&default-surfaces;`,
//! `&default-objects;`) pointing at other files. We never read them: the parser (roxmltree)
//! has no file or network access of its own, and our entity resolver answers every external
//! entity with empty text. Internal entities are expanded by roxmltree, which refuses
//! reference loops; a node limit bounds the memory any file can make us use.
//!
//! Some TORCS files reference entities that their DOCTYPE never declares (e-track-4 uses
//! `&default-objects;` and declares only `&default-surfaces;`). TORCS's expat parser expands
//! such a reference to nothing whenever the DOCTYPE names an external DTD (expat cannot know
//! what that unread DTD declares) and the XML declaration does not say `standalone="yes"`;
//! otherwise it refuses the file. We do the same: roxmltree reports the undeclared name, we
//! declare it as empty text at the start of the internal subset and parse again (see
//! [`declare_undeclared`]). Every other file, and every other error, is left as roxmltree sees it.

use super::units::to_si_factor;
use crate::error::{Result, SimError};

/// Upper bounds that keep a hostile or broken file from exhausting memory or time.
pub const MAX_FILE_BYTES: usize = 16 << 20;
pub const MAX_SEGMENTS: usize = 20_000;
/// Shortest segment (m): slopes are height differences divided by lengths.
pub const MIN_SEGMENT_LENGTH: f64 = 0.001;
/// Largest height of the road above or below the start (m), given or reached by grades.
pub const MAX_HEIGHT: f64 = 10_000.0;
/// Largest grade or elevation tangent (a fraction, dz/ds: 10 = 1000 %).
pub const MAX_SLOPE: f64 = 10.0;
const MAX_XML_NODES: u32 = 2_000_000;
/// Most distinct undeclared entities a file may reference (each costs one more parse; TORCS's
/// own files have at most one).
pub const MAX_UNDECLARED_ENTITIES: usize = 16;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SegmentShape {
    Straight { length: f64 },
    /// A curve; `turn` is +1 for `lft`, -1 for `rgt`. `arc` in rad, radii in m.
    Curve { turn: f64, radius: f64, end_radius: f64, arc: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Profil {
    Spline,
    Linear,
}

/// Width overrides of a side (`Left Side` / `Right Side`, or the version 3 attributes
/// `lside width`, `lside start width`, ...) in one segment or the main track.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SideSpec {
    pub width: Option<f64>,
    pub start_width: Option<f64>,
    pub end_width: Option<f64>,
}

/// One segment of `Track Segments`, with every attribute dirl uses. `None` = not given.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentSpec {
    pub name: String,
    pub shape: SegmentShape,
    pub z_start: Option<f64>,
    pub z_end: Option<f64>,
    pub z_start_left: Option<f64>,
    pub z_start_right: Option<f64>,
    pub z_end_left: Option<f64>,
    pub z_end_right: Option<f64>,
    pub grade: Option<f64>,
    pub banking_start: Option<f64>,
    pub banking_end: Option<f64>,
    pub profil: Profil,
    pub profil_steps: Option<f64>,
    pub profil_steps_length: Option<f64>,
    pub tangent_start: Option<f64>,
    pub tangent_end: Option<f64>,
    pub tangent_start_left: Option<f64>,
    pub tangent_end_left: Option<f64>,
    pub tangent_start_right: Option<f64>,
    pub tangent_end_right: Option<f64>,
    pub left_side: SideSpec,
    pub right_side: SideSpec,
    /// `style` of the segment's `Left Barrier` / `Right Barrier` section, if any.
    pub left_barrier: Option<String>,
    pub right_barrier: Option<String>,
    /// Surfaces, borders and barriers as the segment names them (for the renderer).
    pub look: LookSpec,
}

/// What one side of a segment (or of the main track) says about how it looks, as written in
/// the file; `None` = not given. Read from the `Left Side` / `Left Border` / `Left Barrier`
/// sections (version 4 files) or from the `lside surface`, `lborder width`, ... attributes
/// (version 3 files). Values that are not numbers or out of range count as not given, so they
/// never make a file fail to load (physics reads the border widths and `wall` borders too,
/// see [`super::TrackLook`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SideLookSpec {
    /// The side's (run-off's) `surface`.
    pub surface: Option<String>,
    pub border_surface: Option<String>,
    /// Border `width` (m, 0..100).
    pub border_width: Option<f64>,
    /// Border `height` (m, 0..100).
    pub border_height: Option<f64>,
    /// Border `style`: `plan`, `curb` or `wall`.
    pub border_style: Option<String>,
    pub barrier_surface: Option<String>,
    /// Barrier `style`: `wall` or `fence`.
    pub barrier_style: Option<String>,
    /// Barrier `height` (m, 0..100).
    pub barrier_height: Option<f64>,
}

/// The surfaces a segment (or the main track) names: the road's and each side's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LookSpec {
    /// The road's `surface`.
    pub surface: Option<String>,
    pub left: SideLookSpec,
    pub right: SideLookSpec,
}

/// The lighting and background a file's `Graphic` section gives (TORCS's `grscene.cpp`
/// reads the same attributes), each colour component in 0..=10 and `None` where the file does
/// not give it. Values that are not numbers or out of range count as not given.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GraphicSpec {
    /// `background color R`, `G`, `B`.
    pub background: [Option<f64>; 3],
    /// `ambient color R`, `G`, `B`: the light's ambient colour.
    pub ambient: [Option<f64>; 3],
    /// `diffuse color R`, `G`, `B`: the light's diffuse colour.
    pub diffuse: [Option<f64>; 3],
    /// `light position x`, `y`, `z` (m, world frame): where the light stands.
    pub light_position: [Option<f64>; 3],
}

/// What a track file says about its main track.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackSpec {
    pub name: String,
    pub category: String,
    pub width: f64,
    /// Main track `profil steps length` (0 when absent, as in TORCS).
    pub profil_steps_length: f64,
    pub left_side: SideSpec,
    pub right_side: SideSpec,
    pub left_barrier: Option<String>,
    pub right_barrier: Option<String>,
    /// The main track's surfaces: the defaults of the first segment.
    pub look: LookSpec,
    /// The `Graphic` section (all `None` without one).
    pub graphic: GraphicSpec,
    pub segments: Vec<SegmentSpec>,
}

fn section<'a, 'i>(node: roxmltree::Node<'a, 'i>, name: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children()
        .find(|c| c.has_tag_name("section") && c.attribute("name").is_some_and(|n| n.eq_ignore_ascii_case(name)))
}

struct Ctx<'s> {
    source: &'s str,
    where_: String,
}

impl Ctx<'_> {
    fn err(&self, msg: impl std::fmt::Display) -> SimError {
        SimError::track(self.source, format!("{}: {msg}", self.where_))
    }

    /// An error naming the first of `values` (name, value if given) whose magnitude exceeds
    /// `max` (`unit` follows the bound in the message).
    fn within(&self, values: &[(&str, Option<f64>)], max: f64, unit: &str) -> Result<()> {
        match values.iter().find(|(_, v)| v.is_some_and(|v| v.abs() > max)) {
            Some((what, _)) => Err(self.err(format!("{what} is out of range +-{max}{unit}"))),
            None => Ok(()),
        }
    }

    /// The SI value of `<attnum name=...>` directly inside `node`, if present.
    fn num(&self, node: roxmltree::Node, name: &str) -> Result<Option<f64>> {
        let Some(att) = node
            .children()
            .find(|c| c.has_tag_name("attnum") && c.attribute("name") == Some(name))
        else {
            return Ok(None);
        };
        let raw = att.attribute("val").ok_or_else(|| self.err(format!("attnum \"{name}\" has no val")))?;
        let v: f64 = raw
            .trim()
            .parse()
            .map_err(|_| self.err(format!("attnum \"{name}\" has a value that is not a number: {raw:?}")))?;
        if !v.is_finite() {
            return Err(self.err(format!("attnum \"{name}\" is not finite: {raw:?}")));
        }
        let unit = att.attribute("unit").unwrap_or("");
        let f = to_si_factor(unit).ok_or_else(|| self.err(format!("attnum \"{name}\" has an unknown unit {unit:?}")))?;
        let si = v * f;
        if !si.is_finite() {
            return Err(self.err(format!("attnum \"{name}\" is out of range: {raw:?} {unit}")));
        }
        Ok(Some(si))
    }

    fn str_<'a>(&self, node: roxmltree::Node<'a, '_>, name: &str) -> Option<&'a str> {
        node.children()
            .find(|c| c.has_tag_name("attstr") && c.attribute("name") == Some(name))
            .and_then(|a| a.attribute("val"))
    }

    /// The widths of one side (`Left` / `Right`; `l` / `r` in version 3 names) of `node`, a
    /// segment or (`main`) the main track: from its `Left Side` section (version 4 files), or
    /// else from the version 3 attributes of the node itself, as TORCS's two readers take
    /// them: the main track's `lside width`, a segment's `lside start width` and `lside end
    /// width` (TORCS's version 3 reader reads no `lside width` on a segment).
    fn side(&self, node: roxmltree::Node, side: &str, prefix: &str, main: bool) -> Result<SideSpec> {
        let name = format!("{side} Side");
        let spec = match section(node, &name) {
            Some(s) => SideSpec {
                width: self.num(s, "width")?,
                start_width: self.num(s, "start width")?,
                end_width: self.num(s, "end width")?,
            },
            None if main => SideSpec { width: self.num(node, &format!("{prefix}side width"))?, ..SideSpec::default() },
            None => SideSpec {
                width: None,
                start_width: self.num(node, &format!("{prefix}side start width"))?,
                end_width: self.num(node, &format!("{prefix}side end width"))?,
            },
        };
        for w in [spec.width, spec.start_width, spec.end_width].into_iter().flatten() {
            if !(0.0..=1000.0).contains(&w) {
                return Err(self.err(format!("{name} width {w:?} m is out of range 0..1000")));
            }
        }
        Ok(spec)
    }

    /// A number that only changes the look: `None` when absent, not a number, or outside
    /// `0..=max`.
    fn look_num(&self, node: roxmltree::Node, name: &str, max: f64) -> Option<f64> {
        self.num(node, name).ok().flatten().filter(|v| (0.0..=max).contains(v))
    }

    /// The look of one side (`Left` / `Right`, `l` / `r` in version 3 names) of `node`.
    fn side_look(&self, node: roxmltree::Node, side: &str, prefix: &str) -> SideLookSpec {
        // attribute `what` of part `part` (Side, Border, Barrier): the section's, else the
        // version 3 attribute of the node itself.
        let text = |part: &str, what: &str| {
            section(node, &format!("{side} {part}"))
                .and_then(|s| self.str_(s, what))
                .or_else(|| self.str_(node, &format!("{prefix}{} {what}", part.to_ascii_lowercase())))
                .map(str::to_string)
        };
        let number = |part: &str, what: &str| {
            section(node, &format!("{side} {part}"))
                .and_then(|s| self.look_num(s, what, 100.0))
                .or_else(|| self.look_num(node, &format!("{prefix}{} {what}", part.to_ascii_lowercase()), 100.0))
        };
        SideLookSpec {
            surface: text("Side", "surface"),
            border_surface: text("Border", "surface"),
            border_width: number("Border", "width"),
            border_height: number("Border", "height"),
            border_style: text("Border", "style"),
            barrier_surface: text("Barrier", "surface"),
            barrier_style: text("Barrier", "style"),
            barrier_height: number("Barrier", "height"),
        }
    }

    /// The surfaces that `node` (a segment or the main track) names.
    fn look(&self, node: roxmltree::Node) -> LookSpec {
        LookSpec {
            surface: self.str_(node, "surface").map(str::to_string),
            left: self.side_look(node, "Left", "l"),
            right: self.side_look(node, "Right", "r"),
        }
    }

    /// The `Graphic` section of the file's root, if any.
    fn graphic(&self, root: roxmltree::Node) -> GraphicSpec {
        let Some(g) = section(root, "Graphic") else { return GraphicSpec::default() };
        let colour = |what: &str| ["R", "G", "B"].map(|c| self.look_num(g, &format!("{what} color {c}"), 10.0));
        let position = ["x", "y", "z"]
            .map(|c| self.num(g, &format!("light position {c}")).ok().flatten().filter(|v| v.abs() <= 1e9));
        GraphicSpec {
            background: colour("background"),
            ambient: colour("ambient"),
            diffuse: colour("diffuse"),
            light_position: position,
        }
    }

    fn barrier(&self, node: roxmltree::Node, name: &str) -> Option<String> {
        section(node, name).map(|s| self.str_(s, "style").unwrap_or("wall").to_string())
    }
}

/// External entities resolve to nothing: we never open the files (or URLs) they name.
fn no_external<'i>(_public_id: Option<&str>, _uri: &str) -> std::result::Result<Option<&'i str>, String> {
    Ok(Some(""))
}

/// roxmltree's options for track files: a DTD is allowed, external entities are empty, and the
/// node count is bounded.
fn parsing_options<'i>() -> roxmltree::ParsingOptions<'i> {
    roxmltree::ParsingOptions { allow_dtd: true, nodes_limit: MAX_XML_NODES, entity_resolver: Some(&no_external) }
}

/// Where empty entity declarations go in a file's DOCTYPE.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Subset {
    /// The internal subset starts at this byte (just after its `[`).
    StartsAt(usize),
    /// There is no internal subset; the DOCTYPE's closing `>` is at this byte.
    None(usize),
}

/// Where `text` lets undeclared entities expand to nothing as TORCS (expat) does: its DOCTYPE
/// names an external DTD (`SYSTEM` or `PUBLIC`) and its XML declaration does not say
/// `standalone="yes"`. `None` when it does not, or when the prolog cannot be read (roxmltree
/// then reports what is wrong). Only called on text whose prolog roxmltree has accepted.
fn external_doctype(text: &str) -> Option<Subset> {
    let b = text.as_bytes();
    let mut i = if text.starts_with('\u{feff}') { 3 } else { 0 };
    let skip_spaces = |i: &mut usize| {
        while b.get(*i).is_some_and(|c| matches!(c, b' ' | b'\t' | b'\r' | b'\n')) {
            *i += 1;
        }
    };
    let rest = |i: usize| text.get(i..).unwrap_or("");
    if rest(i).starts_with("<?xml") && b.get(i + 5).is_some_and(|c| c.is_ascii_whitespace()) {
        let end = i + rest(i).find("?>")?;
        if says_standalone(text.get(i..end)?) {
            return None;
        }
        i = end + 2;
    }
    // Comments, processing instructions and spaces may come before the DOCTYPE.
    loop {
        skip_spaces(&mut i);
        let r = rest(i);
        if r.starts_with("<!--") {
            i += 4 + r.get(4..)?.find("-->")? + 3;
        } else if r.starts_with("<?") {
            i += 2 + r.get(2..)?.find("?>")? + 2;
        } else if r.starts_with("<!DOCTYPE") {
            i += 9;
            break;
        } else {
            return None;
        }
    }
    // '<!DOCTYPE' S Name (S ExternalID)? S? ('[' intSubset ']' S?)? '>'
    skip_spaces(&mut i);
    while b.get(i).is_some_and(|c| !c.is_ascii_whitespace() && *c != b'[' && *c != b'>') {
        i += 1;
    }
    skip_spaces(&mut i);
    let literals = if rest(i).starts_with("SYSTEM") {
        1
    } else if rest(i).starts_with("PUBLIC") {
        2
    } else {
        return None; // no external DTD: TORCS refuses undeclared entities too
    };
    i += 6;
    for _ in 0..literals {
        skip_spaces(&mut i);
        let quote = *b.get(i).filter(|c| matches!(c, b'"' | b'\''))?;
        i += 1 + rest(i + 1).find(char::from(quote))? + 1;
    }
    skip_spaces(&mut i);
    match b.get(i) {
        Some(b'[') => Some(Subset::StartsAt(i + 1)),
        Some(b'>') => Some(Subset::None(i)),
        _ => None,
    }
}

/// Whether the text of an XML declaration (`<?xml ... ` without `?>`) says `standalone="yes"`.
fn says_standalone(decl: &str) -> bool {
    let Some(at) = decl.find("standalone") else { return false };
    let after = decl.get(at + "standalone".len()..).unwrap_or("").trim_start();
    let Some(value) = after.strip_prefix('=') else { return false };
    let value = value.trim_start();
    value.starts_with("\"yes\"") || value.starts_with("'yes'")
}

/// A copy of `text` in which each entity of `first` (the one roxmltree reported at `pos`) and
/// of any further undeclared ones is declared as empty text, so that its references expand to
/// nothing, as in TORCS. Refuses (naming the entity) a file whose DOCTYPE names no external
/// DTD or that says `standalone="yes"`, as TORCS does, and one with more than
/// [`MAX_UNDECLARED_ENTITIES`] undeclared entities. The declarations are empty and reference
/// nothing, so roxmltree's checks (loops, the node limit) apply to the copy unchanged; names
/// come from roxmltree's own reading of the references and are XML names, which cannot break
/// out of a declaration. Declaring a name first is safe: roxmltree reported it, so no
/// declaration of it exists.
fn declare_undeclared(text: &str, first: String, pos: roxmltree::TextPos, source: &str) -> Result<String> {
    let unknown = |name: &str, pos: roxmltree::TextPos, why: &str| {
        let what = format!("unknown entity reference '{name}' at {pos} ({why})");
        SimError::track(source, format!("not a well-formed XML file: {what}"))
    };
    let Some(subset) = external_doctype(text) else {
        return Err(unknown(
            &first,
            pos,
            "undeclared; only a file whose DOCTYPE names an external DTD, and is not standalone, may leave entities \
             undeclared, as in TORCS",
        ));
    };
    let is_name = |n: &str| !n.is_empty() && !n.chars().any(|c| c.is_whitespace() || "\"'<>&%;[]".contains(c));
    let mut names: Vec<String> = Vec::new();
    let (mut name, mut pos) = (first, pos);
    loop {
        if !is_name(&name) || names.contains(&name) {
            return Err(unknown(&name, pos, "could not be declared empty"));
        }
        if names.len() == MAX_UNDECLARED_ENTITIES {
            return Err(unknown(&name, pos, &format!("more than {MAX_UNDECLARED_ENTITIES} undeclared entities")));
        }
        names.push(name);
        let decls: String = names.iter().map(|n| format!("<!ENTITY {n} \"\">")).collect();
        let (at, decls) = match subset {
            Subset::StartsAt(at) => (at, decls),
            Subset::None(at) => (at, format!(" [{decls}]")),
        };
        let Some((head, tail)) = text.split_at_checked(at) else {
            return Err(unknown(names.last().map_or("", String::as_str), pos, "could not be declared empty"));
        };
        let patched = format!("{head}{decls}{tail}");
        match roxmltree::Document::parse_with_options(&patched, parsing_options()) {
            Ok(_) => return Ok(patched),
            Err(roxmltree::Error::UnknownEntityReference(n, p)) => (name, pos) = (n, p),
            Err(e) => return Err(SimError::track(source, format!("not a well-formed XML file: {e}"))),
        }
    }
}

/// Parses the text of a TORCS track file. `source` names the file in error messages.
pub fn parse_track_xml(text: &str, source: &str) -> Result<TrackSpec> {
    if text.len() > MAX_FILE_BYTES {
        return Err(SimError::track(source, format!("file is larger than {} MiB", MAX_FILE_BYTES >> 20)));
    }
    let not_well_formed = |e: roxmltree::Error| SimError::track(source, format!("not a well-formed XML file: {e}"));
    let patched: String;
    let doc = match roxmltree::Document::parse_with_options(text, parsing_options()) {
        Ok(doc) => doc,
        Err(roxmltree::Error::UnknownEntityReference(name, pos)) => {
            patched = declare_undeclared(text, name, pos, source)?;
            roxmltree::Document::parse_with_options(&patched, parsing_options()).map_err(not_well_formed)?
        }
        Err(e) => return Err(not_well_formed(e)),
    };
    let root = doc.root_element();
    let mut ctx = Ctx { source, where_: "file".to_string() };
    if !root.has_tag_name("params") {
        return Err(ctx.err(format!("root element is <{}>, expected <params>", root.tag_name().name())));
    }
    let header_name = section(root, "Header").and_then(|h| ctx.str_(h, "name")).map(str::to_string);
    let category = section(root, "Header").and_then(|h| ctx.str_(h, "category")).unwrap_or("").to_string();
    let main = section(root, "Main Track").ok_or_else(|| ctx.err("no <section name=\"Main Track\">"))?;
    ctx.where_ = "Main Track".into();
    let width = ctx.num(main, "width")?.ok_or_else(|| ctx.err("no \"width\""))?;
    if !(1.0..=200.0).contains(&width) {
        return Err(ctx.err(format!("width {width:?} m is out of range 1..200")));
    }
    let profil_steps_length = ctx.num(main, "profil steps length")?.unwrap_or(0.0);
    if !(0.0..=1e5).contains(&profil_steps_length) {
        return Err(ctx.err(format!("profil steps length {profil_steps_length:?} is out of range")));
    }
    let left_side = ctx.side(main, "Left", "l", true)?;
    let right_side = ctx.side(main, "Right", "r", true)?;
    let left_barrier = ctx.barrier(main, "Left Barrier");
    let right_barrier = ctx.barrier(main, "Right Barrier");
    let look = ctx.look(main);
    let graphic = ctx.graphic(root);
    let list = section(main, "Track Segments")
        .or_else(|| section(main, "segments"))
        .ok_or_else(|| ctx.err("no segment list (section \"Track Segments\" or \"segments\")"))?;

    let mut segments = Vec::new();
    for (index, seg) in list.children().filter(|c| c.has_tag_name("section")).enumerate() {
        if segments.len() >= MAX_SEGMENTS {
            return Err(ctx.err(format!("more than {MAX_SEGMENTS} segments")));
        }
        let name = seg.attribute("name").unwrap_or("").to_string();
        ctx.where_ = format!("segment {index} \"{name}\"");
        let kind = ctx.str_(seg, "type").ok_or_else(|| ctx.err("no \"type\""))?;
        let shape = match kind {
            "str" => {
                let length = ctx.num(seg, "lg")?.ok_or_else(|| ctx.err("straight without \"lg\""))?;
                if !(MIN_SEGMENT_LENGTH..=1e5).contains(&length) {
                    return Err(ctx.err(format!("length {length:?} m is out of range [{MIN_SEGMENT_LENGTH}, 100000]")));
                }
                SegmentShape::Straight { length }
            }
            "lft" | "rgt" => {
                let radius = ctx.num(seg, "radius")?.ok_or_else(|| ctx.err("curve without \"radius\""))?;
                let end_radius = ctx.num(seg, "end radius")?.unwrap_or(radius);
                let arc = ctx.num(seg, "arc")?.ok_or_else(|| ctx.err("curve without \"arc\""))?;
                for (what, r) in [("radius", radius), ("end radius", end_radius)] {
                    if !(0.5..=1e5).contains(&r) {
                        return Err(ctx.err(format!("{what} {r:?} m is out of range [0.5, 100000]")));
                    }
                }
                if !(arc > 0.0 && arc <= 4.0 * std::f64::consts::TAU) {
                    return Err(ctx.err(format!("arc {arc:?} rad is out of range (0, 8 pi]")));
                }
                let length = (radius + end_radius) / 2.0 * arc;
                if length < MIN_SEGMENT_LENGTH {
                    return Err(ctx.err(format!("the curve is {length:?} m long, less than {MIN_SEGMENT_LENGTH} m")));
                }
                let turn = if kind == "lft" { 1.0 } else { -1.0 };
                SegmentShape::Curve { turn, radius, end_radius, arc }
            }
            other => return Err(ctx.err(format!("unknown type {other:?} (expected str, lft or rgt)"))),
        };
        let profil = match ctx.str_(seg, "profil") {
            None | Some("spline") => Profil::Spline,
            Some("linear") => Profil::Linear,
            Some(other) => return Err(ctx.err(format!("unknown profil {other:?}"))),
        };
        let profil_steps = ctx.num(seg, "profil steps")?;
        if let Some(n) = profil_steps
            && !(1.0..=10_000.0).contains(&n)
        {
            return Err(ctx.err(format!("profil steps {n:?} is out of range 1..10000")));
        }
        let spec = SegmentSpec {
            name,
            shape,
            z_start: ctx.num(seg, "z start")?,
            z_end: ctx.num(seg, "z end")?,
            z_start_left: ctx.num(seg, "z start left")?,
            z_start_right: ctx.num(seg, "z start right")?,
            z_end_left: ctx.num(seg, "z end left")?,
            z_end_right: ctx.num(seg, "z end right")?,
            grade: ctx.num(seg, "grade")?,
            banking_start: ctx.num(seg, "banking start")?,
            banking_end: ctx.num(seg, "banking end")?,
            profil,
            profil_steps,
            profil_steps_length: ctx.num(seg, "profil steps length")?,
            tangent_start: ctx.num(seg, "profil start tangent")?,
            tangent_end: ctx.num(seg, "profil end tangent")?,
            tangent_start_left: ctx.num(seg, "profil start tangent left")?,
            tangent_end_left: ctx.num(seg, "profil end tangent left")?,
            tangent_start_right: ctx.num(seg, "profil start tangent right")?,
            tangent_end_right: ctx.num(seg, "profil end tangent right")?,
            left_side: ctx.side(seg, "Left", "l", false)?,
            right_side: ctx.side(seg, "Right", "r", false)?,
            left_barrier: ctx.barrier(seg, "Left Barrier"),
            right_barrier: ctx.barrier(seg, "Right Barrier"),
            look: ctx.look(seg),
        };
        let heights = [
            ("z start", spec.z_start),
            ("z end", spec.z_end),
            ("z start left", spec.z_start_left),
            ("z start right", spec.z_start_right),
            ("z end left", spec.z_end_left),
            ("z end right", spec.z_end_right),
        ];
        ctx.within(&heights, MAX_HEIGHT, " m")?;
        if let Some(g) = spec.grade
            && g.abs() > MAX_SLOPE
        {
            return Err(ctx.err(format!("grade {g:?} is out of range +-{MAX_SLOPE} (a fraction: 1 = 100 %)")));
        }
        let tangents = [
            ("profil start tangent", spec.tangent_start),
            ("profil end tangent", spec.tangent_end),
            ("profil start tangent left", spec.tangent_start_left),
            ("profil end tangent left", spec.tangent_end_left),
            ("profil start tangent right", spec.tangent_start_right),
            ("profil end tangent right", spec.tangent_end_right),
        ];
        ctx.within(&tangents, MAX_SLOPE, "")?;
        for (what, b) in [("banking start", spec.banking_start), ("banking end", spec.banking_end)] {
            if b.is_some_and(|b| b.abs() >= 1.5) {
                return Err(ctx.err(format!("{what} {:?} rad is out of range (-1.5, 1.5)", b.unwrap())));
            }
        }
        segments.push(spec);
    }
    ctx.where_ = "Track Segments".into();
    if segments.is_empty() {
        return Err(ctx.err("the segment list is empty"));
    }
    Ok(TrackSpec {
        name: header_name.unwrap_or_else(|| source.to_string()),
        category,
        width,
        profil_steps_length,
        left_side,
        right_side,
        left_barrier,
        right_barrier,
        look,
        graphic,
        segments,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wrap(segments: &str) -> String {
        format!(
            r#"<?xml version="1.0"?>
<!DOCTYPE params SYSTEM "params.dtd" [
<!ENTITY default-surfaces SYSTEM "/etc/passwd">
]>
<params name="t"><section name="Header"><attstr name="name" val="Test"/></section>
<section name="Surfaces">&default-surfaces;</section>
<section name="Main Track"><attnum name="width" val="12"/>
<section name="Track Segments">{segments}</section></section></params>"#
        )
    }

    #[test]
    fn external_entities_are_dropped_not_read() {
        let spec = parse_track_xml(
            &wrap(r#"<section name="a"><attstr name="type" val="str"/><attnum name="lg" val="100"/></section>"#),
            "t.xml",
        )
        .unwrap();
        assert_eq!(spec.name, "Test");
        assert_eq!(spec.segments.len(), 1);
    }

    #[test]
    fn units_are_converted() {
        let spec = parse_track_xml(
            &wrap(
                r#"<section name="a"><attstr name="type" val="str"/><attnum name="lg" unit="ft" val="100"/>
                   <attnum name="grade" unit="%" val="4"/></section>
                   <section name="b"><attstr name="type" val="rgt"/><attnum name="radius" unit="cm" val="5000"/>
                   <attnum name="arc" unit="deg" val="90"/></section>"#,
            ),
            "t.xml",
        )
        .unwrap();
        assert_eq!(spec.segments[0].shape, SegmentShape::Straight { length: 30.48 });
        assert!((spec.segments[0].grade.unwrap() - 0.04).abs() < 1e-12);
        match spec.segments[1].shape {
            SegmentShape::Curve { turn, radius, end_radius, arc } => {
                assert_eq!(turn, -1.0);
                assert!((radius - 50.0).abs() < 1e-9 && (end_radius - 50.0).abs() < 1e-9);
                assert!((arc - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
            }
            _ => panic!("expected a curve"),
        }
    }

    #[test]
    fn errors_name_the_segment() {
        let e = parse_track_xml(
            &wrap(r#"<section name="bad one"><attstr name="type" val="lft"/><attnum name="arc" val="1"/></section>"#),
            "t.xml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("t.xml") && e.contains("bad one") && e.contains("radius"), "{e}");
        let e = parse_track_xml(
            &wrap(r#"<section name="s"><attstr name="type" val="str"/><attnum name="lg" val="abc"/></section>"#),
            "t.xml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("segment 0 \"s\"") && e.contains("not a number"), "{e}");
        assert!(parse_track_xml("<params", "x").unwrap_err().to_string().contains("well-formed"));
        assert!(parse_track_xml(&wrap(""), "x").unwrap_err().to_string().contains("empty"));
    }

    #[test]
    fn xinclude_is_not_processed() {
        // A file that XInclude would pull in as more segments: the parser never opens it.
        let dir = std::env::temp_dir().join(format!("dirl-xinclude-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let extra = dir.join("more.xml");
        std::fs::write(&extra, r#"<section name="b"><attstr name="type" val="str"/><attnum name="lg" val="50"/></section>"#)
            .unwrap();
        let seg = r#"<section name="a"><attstr name="type" val="str"/><attnum name="lg" val="100"/></section>"#;
        let text = wrap(&format!(r#"{seg}<xi:include xmlns:xi="http://www.w3.org/2001/XInclude" href="{}"/>"#, extra.display()));
        let spec = parse_track_xml(&text, "xi.xml").unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(spec.segments.len(), 1);
    }

    /// A one-straight track file: `prolog` (XML declaration, DOCTYPE) before `<params>`,
    /// `val` as the straight's `lg`, `extra` inside the segment list.
    fn torcs_file(prolog: &str, val: &str, extra: &str) -> String {
        format!(
            r#"{prolog}
<params name="t"><section name="Header"><attstr name="name" val="Test"/></section>
<section name="Surfaces">&default-surfaces;</section>
<section name="Main Track"><attnum name="width" val="12"/>
<section name="Track Segments"><section name="a"><attstr name="type" val="str"/><attnum name="lg" val="{val}"/></section>
{extra}</section></section></params>"#
        )
    }

    fn straight_length(spec: &TrackSpec) -> f64 {
        match spec.segments[0].shape {
            SegmentShape::Straight { length } => length,
            SegmentShape::Curve { .. } => f64::NAN,
        }
    }

    const TORCS_DOCTYPE: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<!-- a comment with <!DOCTYPE x [ and ]> in it -->
<?a-pi [ SYSTEM ?>
<!DOCTYPE params SYSTEM "../../../src/libs/tgf/params.dtd" [
<!-- general definitions for tracks -->
<!ENTITY default-surfaces SYSTEM "../../../data/tracks/surfaces.xml">
<!ENTITY w "5&gone;0">
]>"#;

    #[test]
    fn undeclared_entities_expand_to_nothing_as_in_torcs() {
        // In content (as e-track-4's `&default-objects;`), in an attribute value, and inside an
        // internal entity's text; comments and CDATA are left alone.
        let extra = "&default-objects;<!-- &in-a-comment; --><![CDATA[&in-cdata;]]>\
                     <section name=\"b\"><attstr name=\"type\" val=\"str\"/><attnum name=\"lg\" val=\"&w;\"/></section>";
        let spec = parse_track_xml(&torcs_file(TORCS_DOCTYPE, "1&nothing;00", extra), "e.xml").unwrap();
        assert_eq!(spec.segments.len(), 2);
        assert_eq!(straight_length(&spec), 100.0);
        assert_eq!(spec.segments[1].shape, SegmentShape::Straight { length: 50.0 });
        // Predefined entities and character references are unchanged.
        let spec = parse_track_xml(&torcs_file(TORCS_DOCTYPE, "1&#48;0&undeclared;", ""), "e.xml").unwrap();
        assert_eq!(straight_length(&spec), 100.0);
        let e = parse_track_xml(&torcs_file(TORCS_DOCTYPE, "1&amp;0", ""), "e.xml").unwrap_err().to_string();
        assert!(e.contains("\"1&0\""), "{e}");
        // An external DTD without an internal subset, or named by PUBLIC, also allows them.
        for prolog in [
            r#"<!DOCTYPE params SYSTEM "params.dtd" >"#,
            r#"<?xml version='1.0' standalone='no'?><!DOCTYPE params PUBLIC "-//TORCS//params" 'params.dtd'>"#,
        ] {
            let spec = parse_track_xml(&torcs_file(prolog, "7&x;0", "&y;"), "p.xml").unwrap();
            assert_eq!(straight_length(&spec), 70.0, "{prolog}");
        }
    }

    #[test]
    fn undeclared_entities_are_refused_where_torcs_refuses_them() {
        // No external DTD, or a standalone document: expat (TORCS) refuses them, so do we.
        for prolog in [
            "",
            r#"<?xml version="1.0"?>"#,
            r#"<!DOCTYPE params [<!ENTITY default-surfaces "">]>"#,
            r#"<?xml version="1.0" standalone="yes"?><!DOCTYPE params SYSTEM "params.dtd" [<!ENTITY default-surfaces SYSTEM "s.xml">]>"#,
        ] {
            let e = parse_track_xml(&torcs_file(prolog, "100", "&default-objects;"), "r.xml").unwrap_err().to_string();
            assert!(e.contains("r.xml") && e.contains("unknown entity reference"), "{prolog}: {e}");
        }
        let standalone = r#"<?xml version="1.0" standalone = 'yes' ?>
<!DOCTYPE params SYSTEM "params.dtd" [<!ENTITY default-surfaces SYSTEM "s.xml">]>"#;
        let e = parse_track_xml(&torcs_file(standalone, "1&gone;0", ""), "r.xml").unwrap_err().to_string();
        assert!(e.contains("'gone'") && e.contains("external DTD"), "{e}");
        // A bounded number of them.
        let many: String = (0..=MAX_UNDECLARED_ENTITIES).map(|i| format!("&u{i};")).collect();
        let e = parse_track_xml(&torcs_file(TORCS_DOCTYPE, "100", &many), "m.xml").unwrap_err().to_string();
        assert!(e.contains(&format!("more than {MAX_UNDECLARED_ENTITIES} undeclared")), "{e}");
        let fewer: String = (0..MAX_UNDECLARED_ENTITIES).map(|i| format!("&u{i};")).collect();
        assert!(parse_track_xml(&torcs_file(TORCS_DOCTYPE, "100", &fewer), "m.xml").is_ok());
    }

    #[test]
    fn external_entities_stay_unread_beside_undeclared_ones() {
        // A file that an external entity names (as a path and as a file: URL) holds another
        // segment; it is never read, whether or not the file also has undeclared entities.
        let dir = std::env::temp_dir().join(format!("dirl-external-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let extra = dir.join("more.xml");
        std::fs::write(&extra, r#"<section name="b"><attstr name="type" val="str"/><attnum name="lg" val="50"/></section>"#)
            .unwrap();
        let prolog = format!(
            r#"<!DOCTYPE params SYSTEM "{dtd}" [<!ENTITY default-surfaces SYSTEM "{p}"><!ENTITY more SYSTEM "{p}">
               <!ENTITY more-url SYSTEM "file://{p}"><!ENTITY more-public PUBLIC "-//x//y" "{p}">]>"#,
            dtd = extra.display(),
            p = extra.display()
        );
        for undeclared in ["", "&undeclared;"] {
            let refs = format!("&more;&more-url;&more-public;{undeclared}");
            let spec = parse_track_xml(&torcs_file(&prolog, "100", &refs), "x.xml").unwrap();
            assert_eq!(spec.segments.len(), 1, "{undeclared:?}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn entity_bombs_are_refused_where_undeclared_entities_are_allowed() {
        // The same bomb as above, in a TORCS-style file (external DTD), with undeclared
        // entities at its leaves and beside it: still refused.
        for leaf in ["xxxxxxxxxx", "&leaf;&leaf;&leaf;&leaf;&leaf;&leaf;&leaf;&leaf;&leaf;&leaf;"] {
            let mut dtd = format!("<!ENTITY a0 \"{leaf}\">\n");
            for i in 1..12 {
                let p = i - 1;
                dtd.push_str(&format!("<!ENTITY a{i} \"&a{p};&a{p};&a{p};&a{p};&a{p};&a{p};&a{p};&a{p};&a{p};&a{p};\">\n"));
            }
            let prolog = format!("<?xml version=\"1.0\"?><!DOCTYPE params SYSTEM \"params.dtd\" [{dtd}]>");
            let text = torcs_file(&prolog, "100&a11;", "&undeclared;&a11;");
            let e = parse_track_xml(&text, "bomb.xml").unwrap_err().to_string();
            assert!(e.contains("bomb.xml") && e.contains("loop"), "{e}");
        }
    }

    #[test]
    fn entity_expansion_bombs_are_refused() {
        let mut dtd = String::from("<!ENTITY a0 \"xxxxxxxxxx\">\n");
        for i in 1..12 {
            let p = i - 1;
            dtd.push_str(&format!("<!ENTITY a{i} \"&a{p};&a{p};&a{p};&a{p};&a{p};&a{p};&a{p};&a{p};&a{p};&a{p};\">\n"));
        }
        let text = format!("<?xml version=\"1.0\"?><!DOCTYPE params [{dtd}]><params>&a11;</params>");
        assert!(parse_track_xml(&text, "bomb.xml").is_err());
    }
}
