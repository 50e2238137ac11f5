//! The linear integral filter (LIF) of paper eq. (6). (Being built.)
