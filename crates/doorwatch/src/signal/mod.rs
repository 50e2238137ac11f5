//! Shared numerical kernels: the linear integral filter ([`lif`]) and natural cubic
//! splines ([`spline`]).

pub mod lif;
pub mod spline;
