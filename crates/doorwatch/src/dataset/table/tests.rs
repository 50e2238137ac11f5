use super::fast::Window;
use super::lines::{header_names, shown_cell, split_lines};
use super::*;
use crate::dataset::decimal::tests::Mix;

fn read(text: &str, numeric: &[usize], texts: &[usize]) -> Result<Table, String> {
    read_in(text, numeric, texts, CHUNK)
}

/// [`read`] with the body cut into chunks of about `chunk` bytes.
fn read_in(text: &str, numeric: &[usize], texts: &[usize], chunk: usize) -> Result<Table, String> {
    let path = Path::new("t.csv");
    let f = TableFile::parse(text.as_bytes(), path).map_err(|e| e.to_string())?;
    f.read_chunked(numeric, texts, &mut |_| {}, chunk)
        .map_err(|e| e.to_string())
}

/// The rules of the reader written the plain way, line by line with `fast-float2` (the
/// reader `pca` had before the fast path): the reference of the random tests.
fn reference(text: &str, numeric: &[usize], texts: &[usize]) -> Result<Table, String> {
    let err = |l: usize, c: usize, m: String| Err(format!("t.csv:{l}:{c}: {m}"));
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = split_lines(text);
    let (_, head) = lines.next().unwrap_or((1, ""));
    if head.trim().is_empty() {
        return err(
            1,
            1,
            "empty header; expected a header row of column names".into(),
        );
    }
    let header = header_names(head);
    let width = header.len();
    let mut t = Table {
        header: header.clone(),
        ..Table::default()
    };
    let mut blank = None;
    for (ln, l) in lines {
        if l.trim().is_empty() {
            blank.get_or_insert(ln);
            continue;
        }
        if let Some(b) = blank {
            return err(
                b,
                1,
                format!("empty line; expected {width} comma-separated fields"),
            );
        }
        let cells: Vec<&str> = l.split(',').collect();
        for (c, cell) in cells.iter().enumerate().take(width) {
            if let Some(k) = numeric.iter().position(|&x| x == c) {
                let _ = k;
                let raw = cell.trim();
                match fast_float2::parse::<f64, _>(raw) {
                    Ok(v) if v.is_finite() => {}
                    _ if raw.is_empty() => {
                        return err(
                            ln,
                            c + 1,
                            format!("`{}`: empty cell; expected a finite number", header[c]),
                        );
                    }
                    _ => {
                        return err(
                            ln,
                            c + 1,
                            format!(
                                "`{}`: expected a finite number, found {}",
                                header[c],
                                shown_cell(raw)
                            ),
                        );
                    }
                }
            }
        }
        if cells.len() > width {
            return err(
                ln,
                width + 1,
                format!("{} fields, the header has {width}", cells.len()),
            );
        }
        if cells.len() < width {
            let n = cells.len();
            return err(ln, n + 1, format!("{n} fields, the header has {width}"));
        }
        for &c in numeric {
            t.values
                .push(fast_float2::parse(cells[c].trim()).unwrap_or(f64::NAN));
        }
        for &c in texts {
            t.texts.push(cells[c].trim().to_string());
        }
        t.lines.push(ln);
    }
    if t.lines.is_empty() {
        return Err("t.csv: no data rows after the header".into());
    }
    Ok(t)
}

/// A cell as a table may hold it: mostly plain decimals, sometimes another valid form,
/// sometimes something wrong; and whether it is of the fast path's form.
fn cell(g: &mut Mix) -> (String, bool) {
    const ODD: [&str; 20] = [
        "1e-3",
        "2.5E2",
        ".5",
        "5.",
        "+1",
        "-.5",
        "inf",
        "nan",
        "",
        " 1",
        "1 ",
        "1.5x",
        "--1",
        "1.2.3",
        "\"1\"",
        "-",
        "12345678901234567890",
        "0.12345678901234567",
        "-123456789.5",
        "1\r",
    ];
    let kind = g.next() % 16;
    let t = match kind {
        0 => ODD[(g.next() % ODD.len() as u64) as usize].to_string(),
        1 => format!("{}", f64::from_bits(g.next())),
        2 => format!("{:.10}", (g.unit() - 0.5) * 1e-3),
        3 => format!("{}", (g.next() % 100_000) as i64 - 50_000),
        4..=9 => format!("{:.10}", (g.unit() - 0.5) * 8.0),
        _ => format!("{}", (g.unit() - 0.5) * 400.0),
    };
    let digits = t.trim_start_matches('-');
    let (int, frac) = digits.split_once('.').unwrap_or((digits, ""));
    let plain = kind >= 2 && (1..=8).contains(&int.len()) && frac.len() <= 16;
    (t, plain)
}

/// A random table: `width` columns, some rows long, a few odd endings.
fn table(g: &mut Mix, width: usize, rows: usize, odd: bool) -> String {
    let names: Vec<String> = (0..width).map(|c| format!("c{c}")).collect();
    let mut s = names.join(",");
    s.push('\n');
    for _ in 0..rows {
        let cells: Vec<String> = (0..width)
            .map(|_| {
                let (t, plain) = cell(g);
                if plain || odd { t } else { "0.5".into() }
            })
            .collect();
        s.push_str(&cells.join(","));
        s.push_str(if g.next().is_multiple_of(5) {
            "\r\n"
        } else {
            "\n"
        });
    }
    s
}

fn bits(t: &Table) -> Vec<u64> {
    t.values.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn random_tables_read_as_the_reference_reads_them() {
    let mut g = Mix(21);
    let (mut ok, mut bad) = (0, 0);
    for round in 0..3000 {
        let width = 1 + (g.next() % 12) as usize;
        let rows = 1 + (g.next() % 40) as usize;
        let odd = round % 3 == 0;
        let mut text = table(&mut g, width, rows, odd);
        if g.next().is_multiple_of(4) {
            text.pop(); // the last line may lack its ending
            if text.ends_with('\r') {
                text.pop();
            }
        }
        if g.next().is_multiple_of(10) {
            text.push_str("\n\n");
        }
        if g.next().is_multiple_of(12) {
            // A blank line (or two) somewhere: an error unless only blank lines follow.
            let at = text
                .match_indices('\n')
                .map(|(i, _)| i + 1)
                .collect::<Vec<_>>();
            let at = at[(g.next() % at.len() as u64) as usize];
            text.insert_str(
                at,
                if g.next().is_multiple_of(2) {
                    "\n"
                } else {
                    " \r\n\n"
                },
            );
        }
        // Some columns numeric, some text, the rest skipped, in a random order.
        let mut cols: Vec<usize> = (0..width).collect();
        for i in (1..cols.len()).rev() {
            cols.swap(i, (g.next() % (i as u64 + 1)) as usize);
        }
        let n_num = (g.next() % (width as u64 + 1)) as usize;
        let n_text = (g.next() % ((width - n_num) as u64 + 1)) as usize;
        let (numeric, texts) = (&cols[..n_num], &cols[n_num..n_num + n_text]);
        let got = read(&text, numeric, texts);
        let want = reference(&text, numeric, texts);
        // Read in small chunks (a line or a few each), in parallel: the same table, or
        // the same error.
        let chunk = 1 + (g.next() % 200) as usize;
        let chunked = read_in(&text, numeric, texts, chunk);
        assert_eq!(
            chunked.as_ref().map(|t| (bits(t), &t.lines, &t.texts)),
            got.as_ref().map(|t| (bits(t), &t.lines, &t.texts)),
            "chunks of {chunk}: {text:?}"
        );
        match (&got, &want) {
            (Ok(a), Ok(b)) => {
                assert_eq!(bits(a), bits(b), "{text:?}");
                assert_eq!(
                    (&a.lines, &a.texts, &a.header),
                    (&b.lines, &b.texts, &b.header)
                );
                ok += 1;
            }
            (Err(a), Err(b)) => {
                assert_eq!(a, b, "{text:?}");
                bad += 1;
            }
            _ => panic!("{text:?} {numeric:?} {texts:?}: {got:?} vs {want:?}"),
        }
    }
    assert!(ok > 1000 && bad > 300, "{ok} read, {bad} errors");
}

#[test]
fn the_fast_path_gives_the_bits_of_str_parse() {
    let mut g = Mix(22);
    let (mut fast, mut must) = (0, 0);
    for _ in 0..100_000 {
        let width = 1 + (g.next() % 9) as usize;
        let (cells, plain): (Vec<String>, Vec<bool>) = (0..width).map(|_| cell(&mut g)).unzip();
        let end = if g.next().is_multiple_of(4) {
            "\r\n"
        } else {
            "\n"
        };
        let row = format!("{}{end}", cells.join(","));
        // A header before (the word loads reach back), 128 bytes of text after.
        let text = format!("h\n{row}{}", "0\n".repeat(64));
        let b = text.as_bytes();
        let roles: Vec<Role> = (0..width).map(Role::Number).collect();
        let mut values = vec![0.0; width];
        let all_plain = plain.iter().all(|&p| p) && cells.iter().all(|c| c.len() < 64);
        must += usize::from(all_plain);
        let Some(next) = Window::new().row(b, 2, &roles, &mut values, &mut []) else {
            // Rare values near a rounding boundary may decline; plain rows otherwise not.
            assert!(!all_plain || cells.iter().any(|c| c.len() > 17), "{row:?}");
            continue;
        };
        fast += 1;
        assert_eq!(next, 2 + row.len(), "{row:?}");
        for (v, c) in values.iter().zip(&cells) {
            // (The last cell may be `1\r` before a `\n`: a `\r\n` ending.)
            let c = c.strip_suffix('\r').unwrap_or(c);
            let want: f64 = c.parse().unwrap_or_else(|_| panic!("{row:?}: {c:?}"));
            assert_eq!(v.to_bits(), want.to_bits(), "{row:?}: {c:?}");
        }
    }
    assert!(fast * 10 > must * 9, "{fast} fast of {must} plain rows");
}

#[test]
fn long_rows_and_many_columns_take_the_fast_path_across_blocks() {
    // 40 columns of 12-byte cells: rows of ~520 bytes, cells straddling block edges.
    let mut g = Mix(23);
    let width = 40;
    let text = table(&mut g, width, 500, false);
    let numeric: Vec<usize> = (0..width).step_by(2).collect();
    let texts: Vec<usize> = (1..width).step_by(4).collect();
    let got = read(&text, &numeric, &texts).unwrap();
    let want = reference(&text, &numeric, &texts).unwrap();
    assert_eq!(bits(&got), bits(&want));
    assert_eq!(got.texts, want.texts);
    assert_eq!(got.rows(), 500);
    // And row by row the window reads them itself (all but the last 128 bytes).
    let roles: Vec<Role> = (0..width).map(Role::Number).collect();
    let mut w = Window::new();
    let (mut pos, mut rows) = (text.find('\n').unwrap() + 1, 0);
    let mut values = vec![0.0; width];
    while let Some(next) = w.row(text.as_bytes(), pos, &roles, &mut values, &mut []) {
        pos = next;
        rows += 1;
    }
    assert!(rows >= 499, "{rows}");
}

#[test]
fn errors_name_file_line_column() {
    let abc: &[usize] = &[0, 1, 2];
    let cases: [(&str, &[usize], &str); 11] = [
        (
            "a,b,c\n1,2,3\n4,x,6\n",
            abc,
            "t.csv:3:2: `b`: expected a finite number, found `x`",
        ),
        (
            "a,b,c\n1,2,3\n4,,6\n",
            abc,
            "t.csv:3:2: `b`: empty cell; expected a finite number",
        ),
        (
            "a,b,c\n1,2,3\n4,5,NaN\n",
            abc,
            "t.csv:3:3: `c`: expected a finite number, found `NaN`",
        ),
        (
            "a,b,c\n1,2,3\n4,5\n",
            abc,
            "t.csv:3:3: 2 fields, the header has 3",
        ),
        (
            "a,b,c\n1,2,3\n4,5,6,7\n",
            abc,
            "t.csv:3:4: 4 fields, the header has 3",
        ),
        (
            "a,b,c\n1,2,3\n\n7,8,9\n",
            abc,
            "t.csv:3:1: empty line; expected 3 comma-separated fields",
        ),
        (
            "a,b,a\n1,2,3\n",
            abc,
            "t.csv:1:3: column name `a` repeats column 1",
        ),
        (
            "a,,c\n1,2,3\n",
            abc,
            "t.csv:1:2: empty column name in the header",
        ),
        (
            "",
            abc,
            "t.csv:1:1: empty header; expected a header row of column names",
        ),
        ("a,b\n", &[0, 1], "t.csv: no data rows after the header"),
        (
            "a,b\n1,2\n\u{0},3\n",
            &[0],
            "t.csv:3:1: `a`: expected a finite number, found `\u{0}`",
        ),
    ];
    for (text, numeric, want) in cases {
        assert_eq!(read(text, numeric, &[]).unwrap_err(), want, "{text:?}");
    }
    let e = TableFile::parse(b"a\n1\n\xff\n", Path::new("t.csv")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "t.csv:3:1: invalid UTF-8: the table must be UTF-8 text"
    );
    assert!(read("a,b\n1,2\n", &[0, 0], &[]).is_err());
    assert!(read("a,b\n1,2\n", &[2], &[]).is_err());
}

#[test]
fn bom_crlf_quoted_names_and_text_cells() {
    let t = read(
        "\u{feff}\"id\", x ,y\r\nop1 , 1.5,-2\r\n op2,3e2, 4 \r\n\r\n",
        &[2, 1],
        &[0],
    )
    .unwrap();
    assert_eq!(t.header, ["id", "x", "y"]);
    assert_eq!(t.values, [-2.0, 1.5, 4.0, 300.0]);
    assert_eq!(t.texts, ["op1", "op2"]);
    assert_eq!(t.lines, [2, 3]);
}
