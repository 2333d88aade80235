//! The one error type of the engine. The Python binding maps each variant to a named exception
//! in one place (`python.rs`).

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
    /// An operation that needs an in-sample leaf was given another element.
    NotInSample { index: u32, flag: u8 },
    /// The arrays would exceed what `u32` indices can address.
    CapacityExceeded { requested: u64, limit: u64 },
    /// The arrays could not be allocated.
    OutOfMemory { bytes: u64 },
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
                "element {index} is not an in-sample triangle (its flag is {}); only in-sample \
                 leaves can be split or searched",
                crate::tree::Flag::name_of(*flag)
            ),
            Error::CapacityExceeded { requested, limit } => write!(
                f,
                "{requested} elements requested, but element indices are 32-bit: at most {limit}"
            ),
            Error::OutOfMemory { bytes } => write!(
                f,
                "could not allocate {bytes} bytes for the arrays: lower max_triangles or \
                 until_triangles"
            ),
        }
    }
}

impl std::error::Error for Error {}

pub type Result<T> = std::result::Result<T, Error>;
