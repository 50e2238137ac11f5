//! Shared numerical kernels: the linear integral filter ([`lif`]), natural cubic
//! splines ([`spline`]) and quantiles of samples ([`quantile`]).

pub mod lif;
pub mod quantile;
pub mod spline;
