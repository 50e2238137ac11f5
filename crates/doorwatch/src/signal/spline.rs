//! Natural cubic splines and their derivatives. (Being built.)
