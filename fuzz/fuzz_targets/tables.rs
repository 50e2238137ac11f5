//! The readers of `truth.csv`, `answers.csv` and `dataset.toml` on arbitrary bytes.
#![no_main]

use doorwatch::dataset::{parse_answers_csv, parse_info_toml, parse_truth_csv};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(rows) = parse_truth_csv(data, Path::new("truth.csv"), None) {
        assert!(
            rows.iter()
                .all(|t| [t.j, t.alpha, t.beta, t.ke].iter().all(|v| v.is_finite()))
        );
    }
    if let Ok(rows) = parse_answers_csv(data, Path::new("answers.csv"), None) {
        assert!(
            rows.iter()
                .all(|a| (0.0..=1.0).contains(&a.severity) && !a.label.is_empty())
        );
    }
    if let Ok(info) = parse_info_toml(data, Path::new("dataset.toml")) {
        assert!(
            info.torque_constant
                .is_none_or(|k| k.is_finite() && k > 0.0)
        );
    }
});
