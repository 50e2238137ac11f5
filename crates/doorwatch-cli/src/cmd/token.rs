//! `doorwatch token`: the service's API tokens (create, list, revoke), kept hashed in
//! its SQLite history.

use anyhow::Context;
use doorwatch_server::auth::{DoorPattern, Scopes};
use doorwatch_server::store::{DbTarget, Tokens};
use std::path::PathBuf;

const LONG_HELP: &str = "\
`doorwatch serve` answers only requests that carry a token (`Authorization: Bearer \
dw_…`) with the scope the route needs, or a dashboard session signed in with one:

  ingest    POST operations and maintenance events (with --doors: only those doors)
  read      the API's GET routes and the dashboard
  maintain  acknowledge and close alarms
  admin     list tokens (GET /api/v1/tokens)

A token is printed once, when it is made; the history keeps only its SHA-256. Revoking \
takes effect within 2 s, also in a running service.

Examples:

  doorwatch token create --db doorwatch.sqlite --name train-01 --scope ingest --doors 'T01-*'
  doorwatch token create --db doorwatch.sqlite --name control-room --scope read,maintain
  doorwatch token list --db doorwatch.sqlite
  doorwatch token revoke --db doorwatch.sqlite train-01";

/// `doorwatch token …`.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Make a token and print it (once).
    #[command(after_long_help = LONG_HELP)]
    Create(CreateArgs),
    /// List the tokens (names, scopes, doors, dates; never the secrets).
    List(ListArgs),
    /// Revoke a token by name or id.
    Revoke(RevokeArgs),
}

/// The history the tokens live in, as `serve` names it.
#[derive(Debug, clap::Args)]
pub struct DbArgs {
    /// The service's history: a SQLite file (created if missing) or a postgres:// URL.
    #[arg(long, value_name = "FILE|URL", default_value = "doorwatch.sqlite")]
    pub db: PathBuf,
    /// The PostgreSQL password: the first line of this file (else PGPASSWORD).
    #[arg(long, value_name = "FILE")]
    pub db_password_file: Option<PathBuf>,
}

/// Arguments of `token create`.
#[derive(Debug, clap::Args)]
pub struct CreateArgs {
    #[command(flatten)]
    pub db: DbArgs,
    /// A name for the token, logged with every use (letters, digits, `-_.:`).
    #[arg(long, value_name = "NAME")]
    pub name: String,
    /// What it may do: ingest, read, maintain, admin (comma-separated or repeated).
    #[arg(long, value_name = "SCOPE", required = true)]
    pub scope: Vec<String>,
    /// For an ingest token: the doors it may write, `*` patterns (`T01-*`), comma-separated.
    #[arg(long, value_name = "PATTERN")]
    pub doors: Option<String>,
}

/// Arguments of `token list`.
#[derive(Debug, clap::Args)]
pub struct ListArgs {
    #[command(flatten)]
    pub db: DbArgs,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `token revoke`.
#[derive(Debug, clap::Args)]
pub struct RevokeArgs {
    #[command(flatten)]
    pub db: DbArgs,
    /// The token's name or id.
    #[arg(value_name = "NAME_OR_ID")]
    pub token: String,
}

/// Runs `doorwatch token …`.
pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Create(a) => {
            let scopes = Scopes::parse(&a.scope.join(","))?;
            let doors = a.doors.as_deref().map(DoorPattern::parse).transpose()?;
            let tokens = open(&a.db)?;
            let (rec, text) = tokens.create(&a.name, scopes, doors)?;
            eprintln!(
                "token `{}` (id {}, scopes {}{}) — shown once, keep it secret:",
                rec.name,
                rec.token_id,
                rec.scopes,
                rec.doors
                    .map(|d| format!(", doors {d}"))
                    .unwrap_or_default()
            );
            println!("{text}");
        }
        Command::List(a) => {
            let rows = open(&a.db)?.list()?;
            if a.json {
                println!("{}", serde_json::to_string_pretty(&rows)?);
            } else {
                println!(
                    "{:<16}  {:<24}  {:<28}  {:<12}  {:<24}  revoked",
                    "id", "name", "scopes", "doors", "created"
                );
                for t in rows {
                    println!(
                        "{:<16}  {:<24}  {:<28}  {:<12}  {:<24}  {}",
                        t.token_id,
                        t.name,
                        t.scopes.to_string(),
                        t.doors.map(|d| d.to_string()).unwrap_or_else(|| "*".into()),
                        t.created_at,
                        t.revoked_at.unwrap_or_else(|| "-".into())
                    );
                }
            }
        }
        Command::Revoke(a) => {
            let t = open(&a.db)?.revoke(&a.token)?;
            println!(
                "revoked token `{}` (id {}) at {}",
                t.name,
                t.token_id,
                t.revoked_at.unwrap_or_default()
            );
        }
    }
    Ok(())
}

fn open(a: &DbArgs) -> anyhow::Result<Tokens> {
    let target = DbTarget::parse(&a.db, a.db_password_file.as_deref())?;
    Tokens::open_db(&target).with_context(|| format!("opening the history {}", a.db.display()))
}

/// The token a client sends: the first line of `file`, else `DOORWATCH_TOKEN`, else none.
pub fn api_token(
    file: Option<&std::path::Path>,
) -> anyhow::Result<Option<doorwatch_server::auth::SecretText>> {
    use doorwatch_server::auth::SecretText;
    if let Some(f) = file {
        let meta = std::fs::metadata(f).with_context(|| format!("reading {}", f.display()))?;
        if meta.len() > 4096 {
            anyhow::bail!(
                "{}: a token file holds one token (at most 4 KiB)",
                f.display()
            );
        }
        let text =
            std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
        let t = text.lines().next().unwrap_or("").trim();
        if t.is_empty() {
            anyhow::bail!("{}: empty token file", f.display());
        }
        return Ok(Some(SecretText::new(t)));
    }
    Ok(std::env::var("DOORWATCH_TOKEN")
        .ok()
        .map(|t| t.trim().to_string())
        .filter(|t| !t.is_empty())
        .map(SecretText::new))
}
