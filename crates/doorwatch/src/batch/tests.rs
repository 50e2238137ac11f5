use super::*;
use crate::dataset::{Cursor, DatasetWriter, JsonlWriter, ReadOptions, Source, Work};
use crate::{Stroke, Strokes};
use std::path::PathBuf;

fn stroke(n: usize, sign: f64) -> Stroke {
    let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
    Stroke {
        current_a: t.iter().map(|x| 1.0 + x).collect(),
        voltage_v: t.iter().map(|_| 24.0).collect(),
        angle_rad: t.iter().map(|x| sign * x).collect(),
        time_s: t,
    }
}

/// Operation `k` of door `D{k % doors}`; `profile_s` carries `k` for the checks.
fn operation(k: usize, doors: usize) -> Operation {
    Operation {
        operation_id: format!("op{k:03}"),
        door_id: format!("D{}", k % doors),
        profile_s: 1.0 + k as f64,
        label: Some("normal".into()),
        strokes: Strokes {
            open: stroke(50 + k % 7, 1.0),
            close: stroke(50, -1.0),
        },
        ..Operation::default()
    }
}

fn temp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("doorwatch-batch-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    let _ = std::fs::remove_file(&p);
    p
}

fn folder(name: &str, n: usize, doors: usize) -> PathBuf {
    let dir = temp(name);
    let mut w = DatasetWriter::create(&dir).unwrap();
    for k in 0..n {
        w.write_operation(&operation(k, doors), None, None).unwrap();
    }
    w.finish().unwrap();
    dir
}

/// A JSON Lines file of `n` operations; line `bad` (1-based) is not JSON.
fn jsonl(name: &str, n: usize, bad: Option<usize>) -> PathBuf {
    let path = temp(&format!("{name}.jsonl"));
    let mut text = Vec::new();
    {
        let mut w = JsonlWriter::new(&mut text);
        for k in 0..n {
            w.write(&operation(k, 3)).unwrap();
        }
        w.finish().unwrap();
    }
    let mut lines: Vec<String> = String::from_utf8(text)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    if let Some(b) = bad {
        lines[b - 1] = "{ not json".into();
    }
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    path
}

/// The job: the operation's id and length, slowed down unevenly so that workers
/// finish out of order.
struct Echo;

impl Job for Echo {
    type Scratch = u64;
    type Output = (String, String, usize);

    fn scratch(&self) -> u64 {
        0
    }

    fn process(&self, op: &Operation, calls: &mut u64) -> Self::Output {
        *calls += 1;
        let k = op.profile_s as u64;
        std::thread::sleep(std::time::Duration::from_micros((k * 7919) % 5 * 300));
        (
            op.operation_id.clone(),
            op.door_id.clone(),
            op.strokes.open.len(),
        )
    }
}

/// A stateful sink: records everything in order, and the size of every round.
#[derive(Default)]
struct Record {
    ids: Vec<String>,
    skipped: Vec<String>,
    units: usize,
    in_round: usize,
    rounds: Vec<usize>,
    /// Per door: the operations seen so far (state carried from one result to the next).
    per_door: std::collections::BTreeMap<String, usize>,
    fail_after: Option<usize>,
}

impl<U> Sink<U, (String, String, usize)> for Record {
    type Error = String;

    fn unit(&mut self, _: &U, events: Vec<Event<(String, String, usize)>>) -> Result<(), String> {
        self.units += 1;
        self.in_round += 1;
        for e in events {
            match e {
                Event::Output((id, door, _)) => {
                    *self.per_door.entry(door).or_default() += 1;
                    self.ids.push(id);
                }
                Event::Skipped(s) => self
                    .skipped
                    .push(s.operation_id.unwrap_or_else(|| "?".into())),
            }
        }
        if self.fail_after.is_some_and(|n| self.ids.len() >= n) {
            return Err("sink full".into());
        }
        Ok(())
    }

    fn round(&mut self) -> Result<(), String> {
        self.rounds.push(std::mem::take(&mut self.in_round));
        Ok(())
    }
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

fn ids(range: std::ops::Range<usize>) -> Vec<String> {
    range.map(|k| format!("op{k:03}")).collect()
}

#[test]
fn order_is_kept_with_several_threads_and_rounds_are_bounded() {
    let dir = folder("order", 97, 5);
    let opts = ReadOptions::default();
    let src = Source::open(&dir, &opts).unwrap();
    for threads in [1, 3, 4] {
        let mut units = SourceUnits::new(&src, &opts, Cursor::default()).unwrap();
        let mut sink = Record::default();
        let o = Options { per_thread: 2 };
        let stats = pool(threads)
            .install(|| run(&mut units, &Echo, &mut sink, &o))
            .unwrap();
        assert_eq!(sink.ids, ids(0..97), "{threads} threads");
        assert_eq!(stats.operations, 97);
        assert_eq!((stats.units, stats.skipped), (97, 0));
        // Rounds of per_thread × threads folder operations, the last one shorter.
        let full = 2 * threads;
        assert_eq!(stats.max_round, full);
        assert!(sink.rounds.iter().all(|&r| r <= full), "{:?}", sink.rounds);
        assert_eq!(sink.rounds.iter().sum::<usize>(), 97);
        assert_eq!(sink.rounds.len(), 97usize.div_ceil(full));
        assert_eq!(stats.rounds, sink.rounds.len() as u64);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn json_lines_weigh_two_and_a_resumed_stream_starts_at_its_cursor() {
    let path = jsonl("weights", 30, None);
    let opts = ReadOptions::default();
    let src = Source::open(&path, &opts).unwrap();
    let mut units = SourceUnits::new(&src, &opts, Cursor::default()).unwrap();
    let mut sink = Record::default();
    let stats = pool(2)
        .install(|| run(&mut units, &Echo, &mut sink, &Options { per_thread: 4 }))
        .unwrap();
    assert_eq!(sink.ids, ids(0..30));
    // 4 × 2 = 8 of weight per round: 4 lines.
    assert_eq!(stats.max_round, 4);

    // The cursor after unit 11 (a journal's checkpoint) resumes with operation 11.
    struct Cursors(Vec<Cursor>);
    impl Sink<Work, (String, String, usize)> for Cursors {
        type Error = String;
        fn unit(&mut self, u: &Work, _: Vec<Event<(String, String, usize)>>) -> Result<(), String> {
            self.0.push(u.end);
            Ok(())
        }
    }
    let mut units = SourceUnits::new(&src, &opts, Cursor::default()).unwrap();
    let mut cursors = Cursors(Vec::new());
    run(&mut units, &Echo, &mut cursors, &Options::default()).unwrap();
    let mut units = SourceUnits::new(&src, &opts, cursors.0[10]).unwrap();
    let mut sink = Record::default();
    run(&mut units, &Echo, &mut sink, &Options::default()).unwrap();
    assert_eq!(sink.ids, ids(11..30));
    std::fs::remove_file(path).unwrap();
}

#[test]
fn skips_are_counted_and_delivered_in_place() {
    let path = jsonl("skips", 12, Some(5));
    let opts = ReadOptions::skip();
    let src = Source::open(&path, &opts).unwrap();
    let mut units = SourceUnits::new(&src, &opts, Cursor::default()).unwrap();
    let mut sink = Record::default();
    let stats = pool(3)
        .install(|| run(&mut units, &Echo, &mut sink, &Options { per_thread: 1 }))
        .unwrap();
    let mut want = ids(0..12);
    want.remove(4);
    assert_eq!(sink.ids, want);
    assert_eq!(sink.skipped, vec!["?".to_string()]);
    assert_eq!((stats.operations, stats.skipped, stats.units), (11, 1, 12));
    std::fs::remove_file(path).unwrap();
}

#[test]
fn a_bad_operation_stops_the_run_after_the_units_before_it() {
    let path = jsonl("fail", 40, Some(23));
    let opts = ReadOptions::default();
    let src = Source::open(&path, &opts).unwrap();
    for threads in [1, 4] {
        let mut units = SourceUnits::new(&src, &opts, Cursor::default()).unwrap();
        let mut sink = Record::default();
        let r = pool(threads).install(|| run(&mut units, &Echo, &mut sink, &Options::default()));
        match r {
            Err(BatchError::Operation(e)) => {
                assert!(e.to_string().contains(":23"), "{e}")
            }
            other => panic!("expected an operation error, got {other:?}"),
        }
        assert_eq!(sink.ids, ids(0..22), "{threads} threads");
    }
    std::fs::remove_file(path).unwrap();
}

#[test]
fn a_sink_error_stops_the_run() {
    let dir = folder("sinkerr", 30, 2);
    let opts = ReadOptions::default();
    let src = Source::open(&dir, &opts).unwrap();
    let mut units = SourceUnits::new(&src, &opts, Cursor::default()).unwrap();
    let mut sink = Record {
        fail_after: Some(5),
        ..Record::default()
    };
    let r = pool(2).install(|| run(&mut units, &Echo, &mut sink, &Options::default()));
    assert!(
        matches!(r, Err(BatchError::Sink(ref m)) if m == "sink full"),
        "{r:?}"
    );
    assert_eq!(sink.ids, ids(0..5));
    let r = run(&mut units, &Echo, &mut sink, &Options { per_thread: 0 });
    assert!(matches!(r, Err(BatchError::Options(_))));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn door_units_keep_each_doors_order_and_the_doors_first_appearance() {
    let dir = folder("doors", 23, 4);
    let opts = ReadOptions::default();
    let src = Source::open(&dir, &opts).unwrap();
    struct Doors(Vec<(String, Vec<String>)>);
    impl Sink<DoorUnit, (String, String, usize)> for Doors {
        type Error = String;
        fn unit(
            &mut self,
            u: &DoorUnit,
            events: Vec<Event<(String, String, usize)>>,
        ) -> Result<(), String> {
            let DoorUnit::Door { door_id, entries } = u else {
                return Err("unexpected opening unit".into());
            };
            let ids: Vec<String> = events
                .into_iter()
                .map(|e| match e {
                    Event::Output((id, door, _)) => {
                        assert_eq!(&door, door_id);
                        id
                    }
                    Event::Skipped(_) => "skipped".into(),
                })
                .collect();
            assert_eq!(ids.len(), entries.len());
            self.0.push((door_id.clone(), ids));
            Ok(())
        }
    }
    for threads in [1, 3] {
        let mut units = DoorUnits::new(&src, &opts).unwrap();
        let mut sink = Doors(Vec::new());
        let stats = pool(threads)
            .install(|| run(&mut units, &Echo, &mut sink, &Options { per_thread: 1 }))
            .unwrap();
        assert_eq!((stats.units, stats.operations), (4, 23));
        let want: Vec<(String, Vec<String>)> = (0..4)
            .map(|d| {
                (
                    format!("D{d}"),
                    (0..23)
                        .filter(|k| k % 4 == d)
                        .map(|k| format!("op{k:03}"))
                        .collect(),
                )
            })
            .collect();
        assert_eq!(sink.0, want, "{threads} threads");
    }
    // Not a folder: a clear error.
    let path = jsonl("doors", 3, None);
    let jsrc = Source::open(&path, &opts).unwrap();
    let e = DoorUnits::new(&jsrc, &opts).err().map(|e| e.to_string());
    assert!(
        e.as_deref().is_some_and(|m| m.contains("dataset folder")),
        "{e:?}"
    );
    std::fs::remove_file(path).unwrap();
    std::fs::remove_dir_all(dir).unwrap();
}
