//! SVG charts for doorwatch, shared by the report (`doorwatch report`, stand-alone SVG
//! files) and the service's dashboard (SVG inlined in HTML, styled by the page's CSS).
//! Hand-written, no dependencies, no fonts embedded (the viewer's sans-serif is used),
//! nothing fetched.
//!
//! - [`esc`]: escaping text for SVG and HTML;
//! - [`ticks`]: "nice" tick positions and their labels;
//! - [`svg`]: a stand-alone SVG document and its elements;
//! - [`axes`]: a plot area with linear or log10 y, its frame, ticks and titles, legends;
//! - [`chart`]: a whole line/point chart with limit lines, for inlining in HTML;
//! - [`bars`]: horizontal bars, for inlining in HTML.

pub mod axes;
pub mod bars;
pub mod chart;
pub mod svg;
pub mod ticks;

pub use axes::{Axes, PALETTE, legend};
pub use bars::bars;
pub use chart::{HLine, Series, Style, chart};
pub use svg::Svg;
pub use ticks::{fmt_tick, tick_label, ticks};

/// Escapes text for SVG and HTML (`&`, `<`, `>`, `"`, `'`).
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

#[cfg(test)]
mod tests {
    #[test]
    fn escapes_markup_and_quotes() {
        assert_eq!(super::esc("a<b&c"), "a&lt;b&amp;c");
        assert_eq!(super::esc(r#""x" 'y'>"#), "&quot;x&quot; &#39;y&#39;&gt;");
    }
}
