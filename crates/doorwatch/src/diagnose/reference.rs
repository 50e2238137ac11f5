//! The healthy reference: mean healthy parameters (and residual band powers) per
//! open/close time setting, and the relative offsets of Table 2.

use super::config::ReferenceMode;
use serde::{Deserialize, Serialize};

/// The healthy reference of one open/close setting (or of all settings pooled).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SettingReference {
    /// The setting, s; `None` for the pooled reference.
    pub profile_s: Option<f64>,
    /// Healthy operations the parameters come from.
    pub operations: usize,
    /// Mean healthy parameters, Table 2 order (`J_c, α_c, β_c, J_o, α_o, β_o`).
    pub params: [f64; 6],
    /// Healthy operations the band powers come from.
    pub signature_operations: usize,
    /// Mean healthy power (squared RMS amplitude) of each residual band, closing-stroke
    /// bands then opening-stroke bands.
    pub band_power: Vec<f64>,
}

/// Where a setting falls among the trained ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lookup {
    /// A trained setting (index into [`Reference::settings`]).
    Exact(usize),
    /// Between two trained settings `i < j`; `w` is the weight of `j`.
    Between(usize, usize, f64),
    /// Outside the trained range: the nearest trained setting.
    Nearest(usize),
    /// No per-setting reference: the pooled one.
    Pooled,
}

/// The healthy reference of a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// Per-setting or pooled.
    pub mode: ReferenceMode,
    /// Per-setting references, ascending `profile_s` (empty when pooled).
    pub settings: Vec<SettingReference>,
    /// All healthy operations pooled.
    pub pooled: SettingReference,
}

/// One healthy training operation as the reference sees it.
pub(crate) struct HealthyRow<'a> {
    pub profile_s: f64,
    pub params: [f64; 6],
    pub bands: Option<&'a [f64]>,
}

/// Two settings closer than this (s) are the same setting.
pub const SETTING_TOLERANCE_S: f64 = 1e-6;

fn mean_of(rows: &[&HealthyRow<'_>], profile_s: Option<f64>, nbands: usize) -> SettingReference {
    let mut params = [0.0; 6];
    for r in rows {
        for (p, v) in params.iter_mut().zip(r.params) {
            *p += v;
        }
    }
    for p in params.iter_mut() {
        *p /= rows.len().max(1) as f64;
    }
    let mut band_power = vec![0.0; nbands];
    let mut n_sig = 0;
    for b in rows.iter().filter_map(|r| r.bands) {
        n_sig += 1;
        for (p, a) in band_power.iter_mut().zip(b) {
            *p += a * a;
        }
    }
    for p in band_power.iter_mut() {
        *p /= n_sig.max(1) as f64;
    }
    SettingReference {
        profile_s,
        operations: rows.len(),
        params,
        signature_operations: n_sig,
        band_power,
    }
}

impl Reference {
    /// Builds the reference from healthy rows (at least one). Settings with fewer than
    /// `min_size` healthy operations get no reference of their own (they are
    /// interpolated like unseen settings); with none left, or with
    /// [`ReferenceMode::Pooled`], every setting uses the pooled reference.
    pub(crate) fn fit(
        mode: ReferenceMode,
        min_size: usize,
        rows: &[HealthyRow<'_>],
        nbands: usize,
    ) -> Self {
        let all: Vec<&HealthyRow<'_>> = rows.iter().collect();
        let pooled = mean_of(&all, None, nbands);
        let mut settings = Vec::new();
        if mode == ReferenceMode::PerSetting {
            let mut values: Vec<f64> = rows.iter().map(|r| r.profile_s).collect();
            values.sort_by(f64::total_cmp);
            values.dedup_by(|a, b| (*a - *b).abs() <= SETTING_TOLERANCE_S);
            for v in values {
                let group: Vec<&HealthyRow<'_>> = rows
                    .iter()
                    .filter(|r| (r.profile_s - v).abs() <= SETTING_TOLERANCE_S)
                    .collect();
                if group.len() >= min_size {
                    settings.push(mean_of(&group, Some(v), nbands));
                }
            }
        }
        Self {
            mode,
            settings,
            pooled,
        }
    }

    /// Where `profile_s` falls among the trained settings.
    pub fn lookup(&self, profile_s: f64) -> Lookup {
        let s = &self.settings;
        if s.is_empty() || !profile_s.is_finite() {
            return Lookup::Pooled;
        }
        let at = |i: usize| s[i].profile_s.unwrap_or(f64::NAN);
        if let Some(i) = (0..s.len()).find(|&i| (at(i) - profile_s).abs() <= SETTING_TOLERANCE_S) {
            return Lookup::Exact(i);
        }
        if profile_s < at(0) {
            return Lookup::Nearest(0);
        }
        if profile_s > at(s.len() - 1) {
            return Lookup::Nearest(s.len() - 1);
        }
        let j = (1..s.len())
            .find(|&j| at(j) > profile_s)
            .unwrap_or(s.len() - 1);
        let i = j - 1;
        Lookup::Between(i, j, (profile_s - at(i)) / (at(j) - at(i)))
    }

    /// The index of the trained setting whose healthy spread applies (the nearest one),
    /// `None` for the pooled reference.
    pub fn spread_index(&self, lk: Lookup) -> Option<usize> {
        match lk {
            Lookup::Exact(i) | Lookup::Nearest(i) => Some(i),
            Lookup::Between(i, j, w) => Some(if w <= 0.5 { i } else { j }),
            Lookup::Pooled => None,
        }
    }

    /// The reference parameters at a lookup.
    pub fn params(&self, lk: Lookup) -> [f64; 6] {
        match lk {
            Lookup::Exact(i) | Lookup::Nearest(i) => self.settings[i].params,
            Lookup::Between(i, j, w) => {
                let (a, b) = (&self.settings[i].params, &self.settings[j].params);
                std::array::from_fn(|k| a[k] * (1.0 - w) + b[k] * w)
            }
            Lookup::Pooled => self.pooled.params,
        }
    }

    /// The reference band power `k` at a lookup.
    pub fn band_power(&self, lk: Lookup, k: usize) -> f64 {
        match lk {
            Lookup::Exact(i) | Lookup::Nearest(i) => self.settings[i].band_power[k],
            Lookup::Between(i, j, w) => {
                self.settings[i].band_power[k] * (1.0 - w) + self.settings[j].band_power[k] * w
            }
            Lookup::Pooled => self.pooled.band_power[k],
        }
    }

    /// A remark for a setting that is not a trained one, `None` otherwise.
    pub fn remark(&self, lk: Lookup, profile_s: f64) -> Option<String> {
        let at = |i: usize| self.settings[i].profile_s.unwrap_or(f64::NAN);
        match lk {
            Lookup::Exact(_) => None,
            Lookup::Between(i, j, _) => Some(format!(
                "setting {profile_s} s was not trained: reference interpolated between {} s and {} s",
                at(i),
                at(j)
            )),
            Lookup::Nearest(i) => Some(format!(
                "setting {profile_s} s is outside the trained settings: the reference of {} s is used",
                at(i)
            )),
            Lookup::Pooled if self.mode == ReferenceMode::PerSetting => Some(
                "no setting had enough healthy training operations: the pooled reference is used"
                    .into(),
            ),
            Lookup::Pooled => None,
        }
    }

    /// Relative offsets `x/x_ref − 1` of Table 2 (the paper's "offset divided by the
    /// normal data").
    pub fn offsets(&self, lk: Lookup, x: &[f64; 6]) -> [f64; 6] {
        let r = self.params(lk);
        std::array::from_fn(|k| x[k] / r[k] - 1.0)
    }

    /// The offsets of a healthy *training* operation `x` from its setting's reference
    /// with `x` itself left out: `r' = (n r − x)/(n − 1)` for a reference of `n ≥ 2`
    /// operations. A training operation is part of its own reference, so its in-sample
    /// offset scatters by `(1 − 1/n)` of a new operation's `(1 + 1/n)`; held out, by
    /// `1 + 1/(n − 1)`. Other lookups, or `n < 2`: [`Reference::offsets`].
    pub fn held_out_offsets(&self, lk: Lookup, x: &[f64; 6]) -> [f64; 6] {
        let s = match lk {
            Lookup::Exact(i) => &self.settings[i],
            Lookup::Pooled => &self.pooled,
            _ => return self.offsets(lk, x),
        };
        if s.operations < 2 {
            return self.offsets(lk, x);
        }
        let n = s.operations as f64;
        std::array::from_fn(|k| x[k] / ((n * s.params[k] - x[k]) / (n - 1.0)) - 1.0)
    }

    /// The trained settings, s.
    pub fn trained_settings(&self) -> Vec<f64> {
        self.settings.iter().filter_map(|s| s.profile_s).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(p: f64, v: f64) -> HealthyRow<'static> {
        HealthyRow {
            profile_s: p,
            params: [v; 6],
            bands: None,
        }
    }

    #[test]
    fn per_setting_lookup_and_interpolation() {
        let rows: Vec<_> = [2.5, 2.5, 3.0, 3.0, 4.0, 4.0, 5.0]
            .iter()
            .zip([1.0, 3.0, 4.0, 4.0, 8.0, 8.0, 100.0])
            .map(|(&p, v)| row(p, v))
            .collect();
        let r = Reference::fit(ReferenceMode::PerSetting, 2, &rows, 0);
        assert_eq!(r.trained_settings(), vec![2.5, 3.0, 4.0]);
        assert_eq!(r.lookup(3.0), Lookup::Exact(1));
        assert_eq!(r.params(r.lookup(2.5))[0], 2.0);
        let lk = r.lookup(3.5);
        assert_eq!(lk, Lookup::Between(1, 2, 0.5));
        assert_eq!(r.params(lk)[3], 6.0);
        assert_eq!(r.spread_index(lk), Some(1));
        assert_eq!(r.lookup(1.0), Lookup::Nearest(0));
        assert_eq!(r.lookup(5.0), Lookup::Nearest(2));
        assert!(r.remark(r.lookup(5.0), 5.0).unwrap().contains("outside"));
        assert!(r.remark(lk, 3.5).unwrap().contains("interpolated"));
        assert_eq!(r.remark(Lookup::Exact(0), 2.5), None);
        let off = r.offsets(Lookup::Exact(0), &[3.0; 6]);
        assert!((off[0] - 0.5).abs() < 1e-15);
        let pooled = Reference::fit(ReferenceMode::Pooled, 2, &rows, 0);
        assert_eq!(pooled.lookup(3.0), Lookup::Pooled);
        assert_eq!(pooled.pooled.operations, 7);
    }

    /// A training operation's offset from the mean of the *other* operations of its
    /// setting: `x / ((n r − x)/(n − 1)) − 1`; unseen settings keep the plain offset.
    #[test]
    fn held_out_offsets_leave_the_operation_out() {
        let rows: Vec<_> = [2.5, 2.5, 2.5, 4.0, 4.0]
            .iter()
            .zip([1.0, 3.0, 5.0, 8.0, 8.0])
            .map(|(&p, v)| row(p, v))
            .collect();
        let r = Reference::fit(ReferenceMode::PerSetting, 2, &rows, 0);
        // Setting 2.5 s: mean 3; without x = 1 the others' mean is 4.
        let off = r.held_out_offsets(Lookup::Exact(0), &[1.0; 6]);
        assert!((off[0] - (1.0 / 4.0 - 1.0)).abs() < 1e-15);
        let off = r.held_out_offsets(Lookup::Exact(0), &[5.0; 6]);
        assert!((off[5] - (5.0 / 2.0 - 1.0)).abs() < 1e-15);
        let lk = r.lookup(3.0);
        assert_eq!(r.held_out_offsets(lk, &[3.0; 6]), r.offsets(lk, &[3.0; 6]));
        let pooled = Reference::fit(ReferenceMode::Pooled, 2, &rows, 0);
        // Pooled: mean 5 over 5 operations; without x = 1 the others' mean is 6.
        let off = pooled.held_out_offsets(Lookup::Pooled, &[1.0; 6]);
        assert!((off[2] - (1.0 / 6.0 - 1.0)).abs() < 1e-15);
    }
}
