//! The record decoder's line and field rules, shared by every CSV reader of the crate:
//! lines, header names, cell text in messages, and quoted fields.

/// The lines of `text` with their 1-based numbers, each without its `\n` and one final
/// `\r`; like [`str::lines`], a final line ending does not start another (empty) line.
/// (`str::split('\n')` compares every match through `memcmp`: slow on big tables.)
pub fn split_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    let mut rest = text;
    let mut number = 0;
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        let (line, next) = match memchr::memchr(b'\n', rest.as_bytes()) {
            Some(p) => (&rest[..p], &rest[p + 1..]),
            None => (rest, ""),
        };
        rest = next;
        number += 1;
        Some((number, line.strip_suffix('\r').unwrap_or(line)))
    })
}

/// The names of a header line: split at `,`, trimmed, one pair of surrounding quotes
/// removed.
pub fn header_names(line: &str) -> Vec<String> {
    line.split(',')
        .map(|f| {
            let f = f.trim();
            f.strip_prefix('"')
                .and_then(|g| g.strip_suffix('"'))
                .unwrap_or(f)
                .to_string()
        })
        .collect()
}

/// A cell's text in a message: its first 40 characters between backticks, `…` when cut.
pub fn shown_cell(s: &str) -> String {
    let t: String = s.chars().take(40).collect();
    if s.chars().count() > 40 {
        format!("`{t}…`")
    } else {
        format!("`{t}`")
    }
}

/// What is wrong with a quoted record: the 1-based field and the message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordError {
    /// 1-based field number.
    pub column: usize,
    /// What is wrong.
    pub message: String,
}

/// Splits one line into fields with RFC 4180 quoting (`"…"`, `""` for a quote inside;
/// no line breaks inside a field): unquoted fields are trimmed, quoted ones kept as
/// written; white space may surround the quotes. Trailing `\r`s are ignored.
pub fn split_quoted(line: &str) -> Result<Vec<String>, RecordError> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut chars = line.trim_end_matches('\r').chars().peekable();
    let mut quoted = false;
    let mut was_quoted = false;
    loop {
        match chars.next() {
            None => {
                if quoted {
                    return Err(RecordError {
                        column: out.len() + 1,
                        message: "unterminated quoted field".into(),
                    });
                }
                out.push(if was_quoted {
                    cur.clone()
                } else {
                    cur.trim().to_string()
                });
                return Ok(out);
            }
            Some('"') if quoted => {
                if chars.peek() == Some(&'"') {
                    chars.next();
                    cur.push('"');
                } else {
                    quoted = false;
                }
            }
            Some('"') if cur.trim().is_empty() && !was_quoted => {
                cur.clear();
                quoted = true;
                was_quoted = true;
            }
            Some(',') if !quoted => {
                out.push(if was_quoted {
                    std::mem::take(&mut cur)
                } else {
                    cur.trim().to_string()
                });
                cur.clear();
                was_quoted = false;
            }
            Some(c) => {
                if was_quoted && !quoted {
                    if c.is_whitespace() {
                        continue;
                    }
                    return Err(RecordError {
                        column: out.len() + 1,
                        message: format!("unexpected `{c}` after a closing quote"),
                    });
                }
                cur.push(c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_end_like_str_lines() {
        for text in [
            "", "a", "a\n", "a\r\nb", "a\n\nb\n", "a\r\r\n", "\n", "a\rb\n",
        ] {
            let ours: Vec<&str> = split_lines(text).map(|(_, l)| l).collect();
            let std: Vec<&str> = text.lines().collect();
            assert_eq!(ours, std, "{text:?}");
            let numbers: Vec<usize> = split_lines(text).map(|(n, _)| n).collect();
            assert_eq!(numbers, (1..=std.len()).collect::<Vec<_>>());
        }
    }

    #[test]
    fn quoted_fields() {
        assert_eq!(
            split_quoted(" a , \"x, \"\"y\"\"\" ,b\r").unwrap(),
            ["a", "x, \"y\"", "b"]
        );
        assert_eq!(split_quoted("a,\"b").unwrap_err().column, 2);
        let e = split_quoted("a,\"b\"c").unwrap_err();
        assert_eq!(e.column, 2);
        assert!(e.message.contains("`c` after a closing quote"), "{e:?}");
        assert_eq!(
            header_names(" a ,\"b\",c\r"),
            ["a", "b", "c\r".trim()].map(String::from)
        );
        assert_eq!(
            shown_cell(&"x".repeat(41)),
            format!("`{}…`", "x".repeat(40))
        );
    }
}
