//! A line/point chart for inlining in HTML: series on linear axes with nice ticks,
//! horizontal limit lines, a legend. Styled by the page's CSS classes (`chart`, `ct`,
//! `plot`, `grid`, `tick`, `axis`, `limit`, `limtext`, `series`, `legend`, `empty`).

use crate::esc;
use crate::ticks::{fmt_tick, ticks};
use std::fmt::Write;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// A polyline.
    Line,
    /// Dots (with per-point colours if given).
    Points,
    /// A polyline with dots.
    LinePoints,
}

/// One series.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Points (non-finite ones are skipped).
    pub points: Vec<(f64, f64)>,
    /// CSS colour.
    pub color: String,
    /// Per-point colours (overrides `color` for dots), same length as `points`.
    pub point_colors: Option<Vec<String>>,
    /// How to draw it.
    pub style: Style,
}

/// A horizontal reference line (a statistical limit).
#[derive(Debug, Clone)]
pub struct HLine {
    /// Its value.
    pub y: f64,
    /// Label.
    pub label: String,
    /// CSS colour.
    pub color: String,
}

/// A chart of `series` and limit lines, `w`×`h` pixels.
pub fn chart(
    title: &str,
    xlabel: &str,
    series: &[Series],
    hlines: &[HLine],
    w: f64,
    h: f64,
) -> String {
    let (ml, mr, mt, mb) = (62.0, 14.0, 26.0, 34.0);
    let pts = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    for l in hlines.iter().filter(|l| l.y.is_finite()) {
        y0 = y0.min(l.y);
        y1 = y1.max(l.y);
    }
    let mut svg = String::new();
    let _ = write!(
        svg,
        r#"<svg class="chart" viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img" aria-label="{t}"><title>{t}</title><text class="ct" x="{ml}" y="16">{t}</text>"#,
        t = esc(title)
    );
    if !x0.is_finite() {
        let _ = write!(
            svg,
            r#"<text class="empty" x="{}" y="{}">no data</text></svg>"#,
            w / 2.0 - 25.0,
            h / 2.0
        );
        return svg;
    }
    if x1 - x0 < 1e-12 {
        x0 -= 0.5;
        x1 += 0.5;
    }
    if y1 - y0 <= 1e-9 * y1.abs().max(y0.abs()) {
        let d = if y1 != 0.0 { y1.abs() * 0.05 } else { 1.0 };
        y0 -= d;
        y1 += d;
    }
    let pad = (y1 - y0) * 0.06;
    let (y0, y1) = (
        if y0 >= 0.0 && y0 - pad < 0.0 {
            0.0
        } else {
            y0 - pad
        },
        y1 + pad,
    );
    let (pw, ph) = (w - ml - mr, h - mt - mb);
    let sx = |x: f64| ml + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| mt + (1.0 - (y - y0) / (y1 - y0)) * ph;
    let _ = write!(
        svg,
        r#"<rect class="plot" x="{ml}" y="{mt}" width="{pw}" height="{ph}"/>"#
    );
    let (yt, ys) = ticks(y0, y1, 5);
    for v in yt {
        let y = sy(v);
        let _ = write!(
            svg,
            r#"<line class="grid" x1="{ml}" x2="{}" y1="{y:.1}" y2="{y:.1}"/><text class="tick" x="{}" y="{:.1}" text-anchor="end">{}</text>"#,
            ml + pw,
            ml - 5.0,
            y + 4.0,
            fmt_tick(v, ys)
        );
    }
    let (xt, xs) = ticks(x0, x1, 6);
    for v in xt {
        let x = sx(v);
        let _ = write!(
            svg,
            r#"<text class="tick" x="{x:.1}" y="{}" text-anchor="middle">{}</text>"#,
            mt + ph + 15.0,
            fmt_tick(v, xs)
        );
    }
    let _ = write!(
        svg,
        r#"<text class="axis" x="{}" y="{}" text-anchor="middle">{}</text>"#,
        ml + pw / 2.0,
        h - 4.0,
        esc(xlabel)
    );
    for l in hlines.iter().filter(|l| l.y.is_finite()) {
        let y = sy(l.y);
        let _ = write!(
            svg,
            r#"<line class="limit" x1="{ml}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="{c}"/><text class="limtext" x="{}" y="{:.1}" text-anchor="end" fill="{c}">{}</text>"#,
            ml + pw,
            ml + pw - 3.0,
            y - 4.0,
            esc(&l.label),
            c = esc(&l.color)
        );
    }
    let mut legend_x = ml + 150.0;
    for s in series {
        let finite: Vec<(usize, f64, f64)> = s
            .points
            .iter()
            .enumerate()
            .filter(|(_, (x, y))| x.is_finite() && y.is_finite())
            .map(|(k, (x, y))| (k, sx(*x), sy(*y)))
            .collect();
        if matches!(s.style, Style::Line | Style::LinePoints) && finite.len() > 1 {
            let mut d = String::with_capacity(finite.len() * 14);
            for (k, (_, x, y)) in finite.iter().enumerate() {
                let _ = write!(d, "{}{x:.1},{y:.1}", if k == 0 { "M" } else { "L" });
            }
            let _ = write!(
                svg,
                r#"<path class="series" d="{d}" stroke="{}"/>"#,
                esc(&s.color)
            );
        }
        if matches!(s.style, Style::Points | Style::LinePoints) {
            for (k, x, y) in &finite {
                let c = s
                    .point_colors
                    .as_ref()
                    .and_then(|c| c.get(*k))
                    .unwrap_or(&s.color);
                let _ = write!(
                    svg,
                    r#"<circle cx="{x:.1}" cy="{y:.1}" r="2.6" fill="{}"/>"#,
                    esc(c)
                );
            }
        }
        if !s.name.is_empty() {
            let _ = write!(
                svg,
                r#"<rect x="{legend_x}" y="8" width="10" height="10" fill="{}"/><text class="legend" x="{}" y="17">{}</text>"#,
                esc(&s.color),
                legend_x + 14.0,
                esc(&s.name)
            );
            legend_x += 24.0 + 7.0 * s.name.chars().count() as f64;
        }
    }
    svg.push_str("</svg>");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn charts_escape_text_and_handle_empty_and_flat_data() {
        let s = chart("<T²>", "x", &[], &[], 300.0, 150.0);
        assert!(s.contains("&lt;T²&gt;") && s.contains("no data"));
        let flat = Series {
            name: "a".into(),
            points: vec![(1.0, 2.0), (2.0, 2.0), (3.0, f64::NAN)],
            color: "red".into(),
            point_colors: None,
            style: Style::LinePoints,
        };
        let s = chart(
            "t",
            "x",
            &[flat],
            &[HLine {
                y: 3.0,
                label: "limit".into(),
                color: "red".into(),
            }],
            300.0,
            150.0,
        );
        assert_eq!(s.matches("<circle").count(), 2);
        assert!(s.contains("class=\"limit\""));
        assert!(!s.contains("NaN"));
    }
}
