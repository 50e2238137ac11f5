//! "Nice" tick positions (steps of 1, 2, 2.5 or 5 times a power of ten) and labels.

/// About `n` "nice" tick positions covering `[lo, hi]` (at most 50), and their step.
/// A range that is empty, reversed or not finite gets the single tick `lo` (step 0).
pub fn ticks(lo: f64, hi: f64, n: usize) -> (Vec<f64>, f64) {
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return (vec![lo], 0.0);
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() * step;
    let mut t = Vec::new();
    let mut v = first;
    while v <= hi + step * 1e-9 && t.len() < 50 {
        t.push(if v.abs() < step * 1e-9 { 0.0 } else { v });
        v += step;
    }
    (t, step)
}

/// A tick label with at most three decimals, trailing zeros dropped (`0.25`, `1500`;
/// `1e-4` outside `[0.001, 1e5)`). The report's labels.
pub fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// A tick label with as many decimals as the step needs (`0.015` for a step of 0.005;
/// `2.0e-5` outside `[0.001, 1e5)`). The dashboard's labels.
pub fn fmt_tick(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.1e}");
    }
    let dec = (-step.log10().floor()).max(0.0) as usize;
    format!("{v:.dec$}", dec = dec.min(6))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_and_cover_the_range() {
        assert_eq!(ticks(0.0, 10.0, 5).0, vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let (t, step) = ticks(0.0, 1.0, 5);
        assert_eq!(step, 0.2);
        assert_eq!(t.len(), 6);
        let (t, _) = ticks(-0.37, 0.81, 5);
        assert!(t[0] >= -0.37 && t[t.len() - 1] <= 0.81);
        assert!(t.contains(&0.0));
        // span 0.014 / 5 = 0.0028 → the next nice step is 0.005.
        let (t, step) = ticks(0.013, 0.027, 5);
        assert!((step - 0.005).abs() < 1e-15, "{step}");
        assert_eq!(t.len(), 3);
        assert!(t.iter().all(|v| (0.013..=0.027).contains(v)));
        assert_eq!(fmt_tick(t[0], step), "0.015");
        assert_eq!(ticks(1.0, 1.0, 5), (vec![1.0], 0.0));
        assert_eq!(ticks(2.0, f64::NAN, 5).0, vec![2.0]);
    }

    #[test]
    fn labels_are_short() {
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(1500.0), "1500");
        assert_eq!(tick_label(2e-4), "2e-4");
        assert_eq!(fmt_tick(2e-5, 1e-5), "2.0e-5");
        assert_eq!(fmt_tick(0.4, 0.2), "0.4");
    }
}
