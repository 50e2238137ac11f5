//! The `centroid` identification baseline: the nearest fault-class centroid of the six
//! offsets, standardised by the pooled healthy mean and standard deviation.

use super::DiagnoseError;
use super::classifier::{err, mean_sd};
use serde::{Deserialize, Serialize};

/// The `centroid` baseline: nearest fault-class centroid of the offsets standardized
/// by the pooled healthy mean and standard deviation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CentroidModel {
    /// Pooled healthy mean of the six offsets.
    pub mean: [f64; 6],
    /// Pooled healthy standard deviation of the six offsets.
    pub sd: [f64; 6],
    /// Class labels and standardized centroids.
    pub classes: Vec<(String, [f64; 6])>,
}

impl CentroidModel {
    /// Fits on healthy and labelled fault offsets.
    pub(crate) fn fit(
        healthy: &[[f64; 6]],
        faults: &[(&str, [f64; 6])],
        min_class_size: usize,
    ) -> Result<Self, DiagnoseError> {
        let rows: Vec<&[f64]> = healthy.iter().map(|r| &r[..]).collect();
        if rows.len() < 3 {
            return Err(err("fewer than 3 healthy operations"));
        }
        let (m, s) = mean_sd(&rows, 6);
        if s.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(err("an offset does not vary over the healthy operations"));
        }
        let mean: [f64; 6] = std::array::from_fn(|k| m[k]);
        let sd: [f64; 6] = std::array::from_fn(|k| s[k]);
        let mut names: Vec<&str> = faults.iter().map(|(l, _)| *l).collect();
        names.sort_unstable();
        names.dedup();
        let mut classes = Vec::new();
        for name in names {
            let members: Vec<&[f64; 6]> = faults
                .iter()
                .filter(|(l, _)| *l == name)
                .map(|(_, z)| z)
                .collect();
            if members.len() < min_class_size {
                continue;
            }
            let c = std::array::from_fn(|k| {
                members
                    .iter()
                    .map(|z| (z[k] - mean[k]) / sd[k])
                    .sum::<f64>()
                    / members.len() as f64
            });
            classes.push((name.to_string(), c));
        }
        Ok(Self { mean, sd, classes })
    }

    /// The nearest class and its distance, `None` without classes.
    pub fn classify(&self, offsets: &[f64; 6]) -> Option<(usize, f64)> {
        let u: [f64; 6] = std::array::from_fn(|k| (offsets[k] - self.mean[k]) / self.sd[k]);
        self.classes
            .iter()
            .enumerate()
            .map(|(i, (_, c))| (i, (0..6).map(|k| (u[k] - c[k]).powi(2)).sum::<f64>().sqrt()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnose::classifier::tests::data;

    #[test]
    fn centroid_picks_the_nearest_class() {
        let (h, f) = data(3);
        let h6: Vec<[f64; 6]> = h
            .iter()
            .map(|z| std::array::from_fn(|k| if k < 4 { z[k] } else { z[k - 4] }))
            .collect();
        let f6: Vec<(&str, [f64; 6])> = f
            .iter()
            .map(|(l, z)| {
                (
                    l.as_str(),
                    std::array::from_fn(|k| if k < 4 { z[k] } else { 0.0 }),
                )
            })
            .collect();
        let m = CentroidModel::fit(&h6, &f6, 3).unwrap();
        let (i, _) = m.classify(&[0.1, 0.1, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(m.classes[i].0, "a");
    }
}
