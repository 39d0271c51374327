//! Plain-slice kernels with explicit backward passes, shared by the dfdx tape path
//! ([`crate::tape`]) and the tape-free sampling path ([`crate::fast`]).
//!
//! Every array is row-major and channels last: an activation is `(B, L, C)` with flat index
//! `(b·L + l)·C + c`. Backward functions *add* into their gradient buffers (several consumers of
//! one tensor accumulate; overwriting is the dfdx slice trap of design §5).

pub mod conv;
pub mod elementwise;
pub mod linear;
pub mod matmul;
pub mod norm;

/// How a kernel may use threads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Par {
    /// Single-threaded (the caller parallelises across samples).
    Seq,
    /// Use the rayon pool inside the kernel.
    Rayon,
}
