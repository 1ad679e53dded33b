use std::fmt;

/// Everything that can go wrong with a [`crate::ReplayRing`]. Messages name the problem so that
/// the Python binding can pass them on as they are.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// An argument has the wrong length/shape: `what` has `got`, expected `expected`.
    #[error("{what} has shape {got}, expected {expected}")]
    Shape { what: &'static str, got: String, expected: String },
    /// Observations of another element type than the ring was made for.
    #[error("{what} has dtype {got}, expected {expected}")]
    Dtype { what: &'static str, got: String, expected: String },
    /// A batch needs more slots than the ring has.
    #[error("a batch of {n} transitions needs {slots} slots, more than the ring's capacity {capacity}")]
    BatchTooLarge { n: usize, slots: usize, capacity: usize },
    /// Invalid constructor arguments.
    #[error("{0}")]
    Config(String),
    /// `sample` on a ring that holds no complete transition. While several writers insert
    /// into a ring that they lap (capacity not much above the slots of their concurrent
    /// batches), `len()` can read 0 for a moment and `sample` return this although complete
    /// transitions exist: a writer accounts for the transitions it evicted before their own
    /// writer has accounted for writing them (found by Miri, tests/miri.rs). Transient, like
    /// `Starved`; it cannot happen with a single writer or once inserts stop.
    #[error("cannot sample from an empty replay ring (len() == 0)")]
    Empty,
    /// Rejection sampling gave up (only possible when nearly every slot is a ghost or
    /// is being overwritten, e.g. a tiny ring under heavy concurrent insertion).
    #[error("could not find {0} complete transitions to sample (ring too small or too busy)")]
    Starved(usize),
    /// A file given to `load` is not a ring saved by `save` (of this version).
    #[error("{0}")]
    Format(String),
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

pub type Result<T> = std::result::Result<T, ReplayError>;

/// Formats a shape the way numpy prints it: `(4, 3, 64, 64)`, `(4,)`.
pub(crate) struct ShapeFmt<'a>(pub &'a [String]);

impl fmt::Display for ShapeFmt<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "(")?;
        for (i, d) in self.0.iter().enumerate() {
            if i > 0 {
                write!(f, ", ")?;
            }
            write!(f, "{d}")?;
        }
        if self.0.len() == 1 {
            write!(f, ",")?;
        }
        write!(f, ")")
    }
}

/// `"(N, 3, 64, 64)"` for an expected shape with a leading batch dimension.
pub fn shape_str(lead: Option<&str>, dims: &[usize]) -> String {
    let mut v: Vec<String> = lead.map(|s| s.to_string()).into_iter().collect();
    v.extend(dims.iter().map(|d| d.to_string()));
    ShapeFmt(&v).to_string()
}
