//! Shared numerical kernels: the linear integral filter, cubic splines.
