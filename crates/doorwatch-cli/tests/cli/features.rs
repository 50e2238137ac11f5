//! CLI tests: `doorwatch features`.

use crate::util::{TempDir, doorwatch};
use doorwatch::dataset::{DatasetWriter, Operation, Stroke, Strokes};

/// A smooth synthetic stroke: half-sine speed, current with a friction bump.
fn stroke(sign: f64, bump: f64, n: usize) -> Stroke {
    let dt = 0.004;
    let time_s: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let mut a = 0.0;
    let mut angle_rad = Vec::new();
    let mut current_a = Vec::new();
    for &t in &time_s {
        let w = 40.0 * (std::f64::consts::PI * t / time_s[n - 1]).sin();
        a += w * dt;
        angle_rad.push(sign * a);
        current_a.push(sign * (1.0 + 0.01 * w + bump * (-((t - 1.0) / 0.1f64).powi(2)).exp()));
    }
    Stroke {
        voltage_v: vec![24.0; n],
        time_s,
        current_a,
        angle_rad,
    }
}

fn dataset(dir: &TempDir, bad_second: bool) -> std::path::PathBuf {
    let path = dir.join("ds");
    let mut w = DatasetWriter::create(&path).unwrap();
    for (k, (label, bump)) in [("roller", 0.0), ("nut", 0.5)].into_iter().enumerate() {
        let n = if bad_second && k == 1 { 60 } else { 500 };
        let mut close = stroke(-1.0, bump, n);
        if bad_second && k == 1 {
            // No net motion: features cannot be computed.
            close.angle_rad = vec![0.5; n];
        }
        let op = Operation {
            operation_id: format!("op{k}"),
            door_id: "T01-D1".into(),
            profile_s: 2.0,
            label: Some(label.into()),
            started_at: None,
            ambient_c: None,
            strokes: Strokes {
                open: stroke(1.0, bump, 500),
                close,
            },
        };
        w.write_operation(&op, None, None).unwrap();
    }
    w.finish().unwrap();
    path
}

#[test]
fn csv_has_one_row_per_stroke_with_shares_summing_to_one() {
    let dir = TempDir::new("features-csv");
    let ds = dataset(&dir, false);
    let run = doorwatch(["features", ds.to_str().unwrap(), "--discrete-degree", "8"]).success();
    let out = run.stdout();
    let mut lines = out.lines();
    let header = lines.next().unwrap();
    assert_eq!(
        header,
        "operation_id,door_id,profile_s,direction,label,A0,A1,A2,A3,A4,A5,A6,A7"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 4, "{out}");
    for r in &rows {
        assert_eq!(r.len(), 13);
        let sum: f64 = r[5..].iter().map(|v| v.parse::<f64>().unwrap()).sum();
        assert!((sum - 1.0).abs() < 1e-9, "{r:?}");
    }
    // Open and close strokes are mirror images: orientation makes their features equal.
    assert_eq!(rows[0][5..], rows[1][5..]);
    // The two labels differ in their features.
    assert_ne!(rows[0][5..], rows[2][5..]);
    doorwatch([
        "features",
        ds.to_str().unwrap(),
        "--direction",
        "open",
        "--format",
        "json",
    ])
    .success()
    .stdout_has("\"strokes\"")
    .stdout_has("\"A9\"");
}

#[test]
fn bad_strokes_stop_or_are_reported() {
    let dir = TempDir::new("features-bad");
    let ds = dataset(&dir, true);
    doorwatch(["features", ds.to_str().unwrap()])
        .failure()
        .stderr_has("operation op1 (close)")
        .stderr_has("no net motion");
    let run = doorwatch(["features", ds.to_str().unwrap(), "--skip-bad"])
        .success()
        .stderr_has("skipped 1 item(s)");
    let n = run.stdout().lines().count();
    run.check(n == 4, "header + 3 strokes");
    doorwatch(["features", ds.to_str().unwrap(), "--segment", "0.9,0.1"])
        .failure()
        .stderr_has("segment");
}
