//! Text that reaches the log: control characters escaped, so that a crafted id, topic
//! or message cannot forge log lines (a newline in an id stays `\n` on one line).

use std::borrow::Cow;

/// `s` with every control character (newline, carriage return, escape, …, and the
/// Unicode controls) written as its Rust escape (`\n`, `\u{1b}`); unchanged otherwise.
pub fn log_safe(s: &str) -> Cow<'_, str> {
    if !s.chars().any(char::is_control) {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    Cow::Owned(out)
}

#[cfg(test)]
mod tests {
    use super::log_safe;

    #[test]
    fn control_characters_are_escaped_and_the_rest_kept() {
        assert_eq!(log_safe("T01-D1 ok é"), "T01-D1 ok é");
        assert_eq!(
            log_safe("a\nINFO forged\r\u{1b}[31m\u{85}"),
            "a\\nINFO forged\\r\\u{1b}[31m\\u{85}"
        );
    }
}
