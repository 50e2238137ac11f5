//! Horizontal bars for inlining in HTML (classes `chart bars`, `ct`, `tick`, `bar`,
//! `bar top` for the largest).

use crate::esc;
use std::fmt::Write;

/// Horizontal bars of `(label, value)`; the largest value spans the width.
pub fn bars(title: &str, items: &[(String, f64)], w: f64) -> String {
    let row = 22.0;
    let h = 30.0 + row * items.len() as f64;
    let (ml, mr) = (80.0, 70.0);
    let max = items
        .iter()
        .map(|(_, v)| v.abs())
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let mut svg = String::new();
    let _ = write!(
        svg,
        r#"<svg class="chart bars" viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img" aria-label="{t}"><title>{t}</title><text class="ct" x="8" y="16">{t}</text>"#,
        t = esc(title)
    );
    let top = items
        .iter()
        .enumerate()
        .filter(|(_, (_, v))| v.is_finite())
        .max_by(|a, b| a.1.1.abs().total_cmp(&b.1.1.abs()))
        .map(|(k, _)| k);
    for (k, (name, v)) in items.iter().enumerate() {
        let y = 26.0 + row * k as f64;
        let len = if max > 0.0 && v.is_finite() {
            v.abs() / max * (w - ml - mr)
        } else {
            0.0
        };
        let cls = if Some(k) == top { "bar top" } else { "bar" };
        let _ = write!(
            svg,
            r#"<text class="tick" x="{}" y="{}" text-anchor="end">{}</text><rect class="{cls}" x="{ml}" y="{y}" width="{len:.1}" height="{}"/><text class="tick" x="{}" y="{}">{}</text>"#,
            ml - 6.0,
            y + 13.0,
            esc(name),
            row - 6.0,
            ml + len + 5.0,
            y + 13.0,
            if v.is_finite() {
                format!("{v:.3}")
            } else {
                "–".into()
            }
        );
    }
    svg.push_str("</svg>");
    svg
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_largest_magnitude_spans_the_width_and_is_marked() {
        let items = vec![
            ("J_c".to_string(), 0.5),
            ("beta_o".to_string(), -2.0),
            ("<x>".to_string(), f64::NAN),
        ];
        let s = super::bars("t", &items, 300.0);
        assert_eq!(s.matches(r#"class="bar top""#).count(), 1);
        assert!(
            s.contains(r#"class="bar top" x="80" y="48" width="150.0""#),
            "{s}"
        );
        assert!(s.contains(r#"width="37.5""#) && s.contains("&lt;x&gt;") && s.contains('–'));
    }
}
