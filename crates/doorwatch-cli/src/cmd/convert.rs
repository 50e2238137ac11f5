//! `doorwatch convert`.

use crate::cmd::common::progress;
use anyhow::{Context, Result};
use doorwatch::dataset::{
    Answer, DatasetWriter, JsonlWriter, OnError, ReadOptions, SizeHint, Source, Truth,
    is_jsonl_path, is_parquet_path,
};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// What to do with an operation that breaks a rule of the format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OnErrorArg {
    /// Stop at the first bad operation; nothing is written.
    Fail,
    /// Leave bad operations out, list each with its error on stderr, and go on.
    Skip,
}

impl From<OnErrorArg> for ReadOptions {
    fn from(a: OnErrorArg) -> Self {
        ReadOptions {
            on_error: match a {
                OnErrorArg::Fail => OnError::Fail,
                OnErrorArg::Skip => OnError::Skip,
            },
        }
    }
}

const LONG_HELP: &str = "\
The output form follows the name given to --to: a name ending in .jsonl or .ndjson is
written as JSON Lines (one operation per line), a name ending in .parquet as a Parquet
fleet archive (one row per stroke with list columns, dataset.toml in the file metadata;
docs/format.md; needs a build with `--features parquet`), anything else as a dataset
folder (manifest.csv + strokes/*.csv). Floats are written in shortest round-trip form, so a
conversion in either direction gives back exactly the same numbers, bit for bit.

Folder -> folder also carries truth.csv, answers.csv and dataset.toml. JSON Lines has no
place for them, so converting a folder to JSON Lines says on stderr what is left behind.
The output appears only once the conversion has succeeded (it is written beside it under
a temporary name and renamed at the end); a failed conversion leaves nothing behind.

Examples:
  doorwatch convert data/rig --to rig.jsonl
  doorwatch convert data/rig --to rig.parquet
  doorwatch convert export.jsonl --to data/export --on-error skip";

/// Arguments of `doorwatch convert`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// Dataset folder (holding `manifest.csv`) or JSON Lines file to read.
    pub path: PathBuf,
    /// Output: `NAME.jsonl` / `NAME.ndjson` for JSON Lines, `NAME.parquet` for a Parquet
    /// archive, otherwise a dataset folder (which must not exist, or be empty).
    #[arg(long, value_name = "OUT")]
    pub to: PathBuf,
    /// `fail`: stop at the first bad operation and write nothing; `skip`: leave bad
    /// operations out and list each with its error on stderr.
    #[arg(long, value_enum, default_value_t = OnErrorArg::Fail)]
    pub on_error: OnErrorArg,
    /// Replace an existing JSON Lines or Parquet output file (folders are never replaced).
    #[arg(long)]
    pub force: bool,
}

/// Where the output is written while the conversion runs.
fn partial_path(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    out.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

/// Removes the partial output on drop unless disarmed.
struct Cleanup(Option<PathBuf>);

impl Drop for Cleanup {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            if p.is_dir() {
                let _ = std::fs::remove_dir_all(&p);
            } else {
                let _ = std::fs::remove_file(&p);
            }
        }
    }
}

enum Sink {
    Folder(DatasetWriter),
    Jsonl(JsonlWriter<std::io::BufWriter<std::fs::File>>),
    #[cfg(feature = "parquet")]
    Parquet(Box<doorwatch::dataset::ParquetWriter>),
}

/// Runs `doorwatch convert`.
pub fn run(args: Args) -> Result<()> {
    let opts: ReadOptions = args.on_error.into();
    let to_parquet = is_parquet_path(&args.to);
    if to_parquet && !cfg!(feature = "parquet") {
        anyhow::bail!(
            "{}: this doorwatch was built without Parquet support: rebuild with \
             `cargo build --release --features parquet`",
            args.to.display()
        );
    }
    // A Parquet archive is a single file, replaced like a JSON Lines file.
    let to_jsonl = is_jsonl_path(&args.to) || to_parquet;
    let same = std::fs::canonicalize(&args.path)
        .ok()
        .is_some_and(|a| std::fs::canonicalize(&args.to).ok().is_some_and(|b| a == b));
    if same {
        anyhow::bail!("{}: the output is the input", args.to.display());
    }
    if to_jsonl {
        if args.to.is_dir() {
            anyhow::bail!(
                "{}: is a folder, expected a JSON Lines file name",
                args.to.display()
            );
        }
        if args.to.exists() && !args.force {
            anyhow::bail!(
                "{}: already exists (use --force to replace it)",
                args.to.display()
            );
        }
    } else if args.to.exists() {
        let empty = std::fs::read_dir(&args.to)
            .map(|mut d| d.next().is_none())
            .unwrap_or(false);
        if !empty {
            anyhow::bail!(
                "{}: already exists and is not an empty folder; choose a new folder name \
                 (or a name ending in .jsonl for JSON Lines)",
                args.to.display()
            );
        }
    }

    let src = Source::open(&args.path, &opts)?;
    let info = src.info()?;
    let truth = src.truth()?;
    let answers = src.answers()?;
    // A Parquet file carries dataset.toml in its metadata; an archive its common settings.
    let has_info = match src.as_folder() {
        Some(d) => d.has_info(),
        None => info != Default::default(),
    };

    let partial = partial_path(&args.to);
    let mut cleanup = Cleanup(Some(partial.clone()));
    let mut sink = if to_jsonl {
        if let Some(parent) = partial.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("{}: cannot create", parent.display()))?;
        }
        #[cfg(feature = "parquet")]
        if to_parquet {
            let w = doorwatch::dataset::ParquetWriter::create(
                &partial,
                has_info.then_some(&info),
                Default::default(),
            )?;
            Sink::Parquet(Box::new(w))
        } else {
            Sink::Jsonl(JsonlWriter::create(&partial)?)
        }
        #[cfg(not(feature = "parquet"))]
        Sink::Jsonl(JsonlWriter::create(&partial)?)
    } else {
        let mut w = DatasetWriter::create(&partial)?;
        if has_info {
            w.write_info(&info)?;
        }
        Sink::Folder(w)
    };
    let mut truth_of: HashMap<String, Vec<Truth>> = HashMap::new();
    for t in truth.iter().flatten() {
        truth_of
            .entry(t.operation_id.clone())
            .or_default()
            .push(t.clone());
    }
    let answer_of: HashMap<String, Answer> = answers
        .iter()
        .flatten()
        .map(|a| (a.operation_id.clone(), a.clone()))
        .collect();

    let len = match src.size_hint() {
        SizeHint::Operations(n) | SizeHint::Bytes(n) => n,
    };
    let pb = progress(len, "converting");
    let mut written = 0usize;
    let mut skipped = 0usize;
    let mut batches = src.batches(&opts, 256)?;
    while let Some(b) = batches.next() {
        let b = b?;
        for s in &b.skipped {
            skipped += 1;
            pb.suspend(|| eprintln!("warning: skipped: {}", s.error));
        }
        for op in &b.operations {
            match &mut sink {
                Sink::Jsonl(w) => w.write(op)?,
                #[cfg(feature = "parquet")]
                Sink::Parquet(w) => w.write(op)?,
                Sink::Folder(w) => w.write_operation(
                    op,
                    truth_of.get(&op.operation_id).map(Vec::as_slice),
                    answer_of.get(&op.operation_id),
                )?,
            }
            written += 1;
        }
        pb.set_position(batches.position());
    }
    pb.finish_and_clear();
    match sink {
        Sink::Jsonl(w) => {
            w.finish()?;
        }
        #[cfg(feature = "parquet")]
        Sink::Parquet(w) => w.finish()?,
        Sink::Folder(w) => w.finish()?,
    }
    if args.to.exists() {
        if to_jsonl {
            std::fs::remove_file(&args.to)
                .with_context(|| format!("{}: cannot replace", args.to.display()))?;
        } else {
            // Checked empty above.
            std::fs::remove_dir(&args.to)
                .with_context(|| format!("{}: cannot replace", args.to.display()))?;
        }
    }
    std::fs::rename(&partial, &args.to)
        .with_context(|| format!("cannot move {} to {}", partial.display(), args.to.display()))?;
    cleanup.0 = None;

    if to_jsonl {
        let mut left = Vec::new();
        let form = if to_parquet { "Parquet" } else { "JSON Lines" };
        if truth.is_some() {
            left.push("truth.csv");
        }
        if answers.is_some() {
            left.push("answers.csv");
        }
        if has_info && !to_parquet {
            left.push("dataset.toml");
        }
        if !left.is_empty() {
            eprintln!(
                "note: {form} holds only the operations{}; not carried: {}",
                if to_parquet { " and dataset.toml" } else { "" },
                left.join(", ")
            );
        }
    }
    println!(
        "wrote {written} operation{} to {} ({}){}",
        if written == 1 { "" } else { "s" },
        args.to.display(),
        if to_parquet {
            "Parquet"
        } else if to_jsonl {
            "JSON Lines"
        } else {
            "dataset folder"
        },
        if skipped > 0 {
            format!("; skipped {skipped} (listed above)")
        } else {
            String::new()
        }
    );
    Ok(())
}
