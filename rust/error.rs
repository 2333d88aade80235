//! The one error type of the engine. It depends on no other module of the crate; the Python
//! binding maps each variant to a named exception in one place (`python.rs`).

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A parameter outside its allowed range: `(parameter, allowed range, value given)`.
    InvalidParameter {
        name: &'static str,
        allowed: String,
        got: String,
    },
    /// An element index that does not exist.
    IndexOutOfRange { index: u64, len: u64 },
    /// An operation that needs an in-sample leaf was given another element (`flag` is the
    /// name of its flag).
    NotInSample { index: u32, flag: &'static str },
    /// The arrays would exceed what `u32` indices can address.
    CapacityExceeded { requested: u64, limit: u64 },
    /// An allocation that grows with the sample failed.
    OutOfMemory { bytes: u64 },
    /// A run that cannot make progress: its stress steps cannot reach the next event, or the
    /// stress would pass 1e300.
    NoProgress { why: String },
    /// The stress needed to go on is beyond 1e300.
    StressOverflow { why: String },
    /// A saved state that this engine could not have made: `field` names the part at fault.
    InvalidState { field: &'static str, why: String },
    /// The operation is not allowed in the engine's present state (e.g. a split after the
    /// compression started).
    WrongState { why: String },
    /// An allocation failed part-way through an increment earlier: the sample no longer
    /// agrees with its history.
    Damaged,
}

impl Error {
    /// An [`Error::InvalidParameter`].
    pub fn parameter(
        name: &'static str,
        allowed: impl Into<String>,
        got: impl fmt::Display,
    ) -> Error {
        Error::InvalidParameter {
            name,
            allowed: allowed.into(),
            got: got.to_string(),
        }
    }

    /// An [`Error::InvalidState`].
    pub fn state(field: &'static str, why: impl Into<String>) -> Error {
        Error::InvalidState {
            field,
            why: why.into(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter { name, allowed, got } => {
                write!(f, "{name} must be {allowed}, got {got}")
            }
            Error::IndexOutOfRange { index, len } => {
                write!(
                    f,
                    "element {index} does not exist (the arrays hold {len} elements)"
                )
            }
            Error::NotInSample { index, flag } => write!(
                f,
                "element {index} is not an in-sample triangle (its flag is {flag}); only \
                 in-sample leaves can be split or searched"
            ),
            Error::CapacityExceeded { requested, limit } => write!(
                f,
                "{requested} elements requested, but element indices are 32-bit: at most {limit}"
            ),
            Error::OutOfMemory { bytes } => write!(
                f,
                "could not allocate {bytes} bytes for the sample: lower max_triangles, \
                 until_triangles or the grid"
            ),
            Error::NoProgress { why } | Error::StressOverflow { why } => f.write_str(why),
            Error::InvalidState { field, why } => write!(f, "{field}: {why}"),
            Error::WrongState { why } => f.write_str(why),
            Error::Damaged => f.write_str(
                "an allocation failed part-way through an increment, so the sample no longer \
                 agrees with its history: load the last saved state",
            ),
        }
    }
}

impl std::error::Error for Error {}

pub type Result<T> = std::result::Result<T, Error>;

/// Make room for `extra` more items in `v`, or say how many bytes could not be had: growth
/// that follows the input must never abort the process.
pub fn try_grow<T>(v: &mut Vec<T>, extra: usize) -> Result<()> {
    v.try_reserve_exact(extra).map_err(|_| Error::OutOfMemory {
        bytes: (extra as u64).saturating_mul(std::mem::size_of::<T>() as u64),
    })
}

/// Push onto `v`, growing by an eighth (at least `min_extra`) when full: past an up-front
/// reservation a sample usually needs only a few per cent more, and doubling would waste up
/// to half of the memory.
#[inline]
pub fn push_grow<T>(v: &mut Vec<T>, item: T, min_extra: usize) -> Result<()> {
    if v.len() == v.capacity() {
        try_grow(v, (v.len() / 8).max(min_extra))?;
    }
    v.push(item);
    Ok(())
}
