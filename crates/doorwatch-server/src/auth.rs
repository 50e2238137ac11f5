//! API tokens: what a token may do ([`Scope`]), which doors an ingest token may write
//! ([`DoorPattern`]), the token's text and how it is checked.
//!
//! A token is `dw_<id>_<secret>`: `id` 16 hex digits (public: it names the row and is
//! logged), `secret` 64 hex digits (256 random bits from the operating system). The
//! store keeps only SHA-256 of the secret; a presented token is looked up by its id and
//! its secret's hash compared in constant time, so neither the lookup nor the comparison
//! tells an attacker how much of a guess was right. Nothing here does I/O beyond asking
//! the operating system for random bytes.

use serde::{Serialize, Serializer};
use sha2::{Digest, Sha256};
use std::fmt;

/// Errors of token settings.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AuthError {
    /// An unknown scope name.
    #[error("unknown scope `{0}`: expected ingest, read, maintain or admin")]
    Scope(String),
    /// No scope given.
    #[error("a token needs at least one scope (ingest, read, maintain, admin)")]
    NoScope,
    /// A door pattern outside the id alphabet.
    #[error(
        "door pattern `{0}`: expected 1 to 64 characters of letters, digits, `-_.:` and `*` (any run), e.g. `T01-*`"
    )]
    Pattern(String),
    /// A door pattern on a token that cannot write.
    #[error("--doors binds what a token may write: it needs the ingest scope")]
    PatternWithoutIngest,
    /// A bad token name.
    #[error("token name `{0}`: expected 1 to 64 characters of letters, digits and `-_.:`")]
    Name(String),
    /// The operating system gave no random bytes.
    #[error("no random bytes from the operating system: {0}")]
    Random(String),
}

/// What a token may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Scope {
    /// Submit operations and maintenance events (`POST`), possibly for some doors only.
    Ingest,
    /// Read the API and the dashboard.
    Read,
    /// Acknowledge and close alarms.
    Maintain,
    /// Manage tokens.
    Admin,
}

impl Scope {
    /// Every scope, in order.
    pub const ALL: [Scope; 4] = [Scope::Ingest, Scope::Read, Scope::Maintain, Scope::Admin];

    /// The scope's name.
    pub fn as_str(self) -> &'static str {
        match self {
            Scope::Ingest => "ingest",
            Scope::Read => "read",
            Scope::Maintain => "maintain",
            Scope::Admin => "admin",
        }
    }

    fn bit(self) -> u8 {
        1 << (self as u8)
    }
}

impl std::str::FromStr for Scope {
    type Err = AuthError;
    fn from_str(s: &str) -> Result<Scope, AuthError> {
        Scope::ALL
            .into_iter()
            .find(|k| k.as_str() == s.trim())
            .ok_or_else(|| AuthError::Scope(s.to_string()))
    }
}

impl fmt::Display for Scope {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for Scope {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// A set of scopes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Scopes(u8);

impl Scopes {
    /// The set of the given scopes.
    pub fn of(scopes: &[Scope]) -> Scopes {
        Scopes(scopes.iter().fold(0, |b, s| b | s.bit()))
    }

    /// Parses `ingest,read` (commas; repeated names allowed).
    pub fn parse(text: &str) -> Result<Scopes, AuthError> {
        let mut set = Scopes::default();
        for part in text.split(',').filter(|p| !p.trim().is_empty()) {
            set.0 |= part.parse::<Scope>()?.bit();
        }
        if set.0 == 0 {
            return Err(AuthError::NoScope);
        }
        Ok(set)
    }

    /// Whether `scope` is in the set.
    pub fn has(self, scope: Scope) -> bool {
        self.0 & scope.bit() != 0
    }

    /// The scopes in order.
    pub fn list(self) -> Vec<Scope> {
        Scope::ALL.into_iter().filter(|s| self.has(*s)).collect()
    }
}

impl fmt::Display for Scopes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = self.list().iter().map(|s| s.as_str()).collect();
        f.write_str(&names.join(","))
    }
}

impl Serialize for Scopes {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.list().serialize(s)
    }
}

/// Door-id patterns: `*` stands for any run of characters (`T01-*`, `*-D1`); several
/// patterns are alternatives. Patterns use the id alphabet (`A–Z a–z 0–9 - _ . :`), so
/// a comma can separate them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DoorPattern(Vec<String>);

impl DoorPattern {
    /// Parses one or more patterns separated by commas.
    pub fn parse(text: &str) -> Result<DoorPattern, AuthError> {
        let mut out = Vec::new();
        for p in text.split(',') {
            let ok = !p.is_empty()
                && p.len() <= 64
                && p.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b"-_.:*".contains(&b));
            if !ok {
                return Err(AuthError::Pattern(p.to_string()));
            }
            out.push(p.to_string());
        }
        Ok(DoorPattern(out))
    }

    /// Whether `door` matches one of the patterns.
    pub fn matches(&self, door: &str) -> bool {
        self.0.iter().any(|p| glob(p.as_bytes(), door.as_bytes()))
    }
}

impl fmt::Display for DoorPattern {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0.join(","))
    }
}

impl Serialize for DoorPattern {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// `*`-only glob, iterative with one backtrack point (linear for our short patterns).
fn glob(p: &[u8], s: &[u8]) -> bool {
    let (mut i, mut j) = (0, 0);
    let mut star: Option<(usize, usize)> = None;
    while j < s.len() {
        if i < p.len() && p[i] == b'*' {
            star = Some((i, j));
            i += 1;
        } else if i < p.len() && p[i] == s[j] {
            i += 1;
            j += 1;
        } else if let Some((si, sj)) = star {
            i = si + 1;
            j = sj + 1;
            star = Some((si, sj + 1));
        } else {
            return false;
        }
    }
    p[i..].iter().all(|&c| c == b'*')
}

/// Checks a token's name (the id alphabet, 1–64 bytes).
pub fn check_name(name: &str) -> Result<(), AuthError> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-_.:".contains(&b));
    if ok {
        Ok(())
    } else {
        Err(AuthError::Name(name.to_string()))
    }
}

/// A token's id and secret.
pub struct Secret {
    /// The public part (16 hex digits).
    pub id: String,
    secret: [u8; 32],
}

impl Secret {
    /// A new random token.
    pub fn generate() -> Result<Secret, AuthError> {
        let mut id = [0u8; 8];
        let mut secret = [0u8; 32];
        getrandom::fill(&mut id).map_err(|e| AuthError::Random(e.to_string()))?;
        getrandom::fill(&mut secret).map_err(|e| AuthError::Random(e.to_string()))?;
        Ok(Secret {
            id: hex(&id),
            secret,
        })
    }

    /// Reads `dw_<id>_<secret>`; `None` if it is not of that form.
    pub fn parse(text: &str) -> Option<Secret> {
        let rest = text.strip_prefix("dw_")?;
        let (id, sec) = rest.split_once('_')?;
        if id.len() != 16 || !id.bytes().all(|b| b.is_ascii_hexdigit()) {
            return None;
        }
        let bytes = unhex(sec)?;
        let secret: [u8; 32] = bytes.try_into().ok()?;
        Some(Secret {
            id: id.to_ascii_lowercase(),
            secret,
        })
    }

    /// The text handed to the user (once).
    pub fn text(&self) -> String {
        format!("dw_{}_{}", self.id, hex(&self.secret))
    }

    /// SHA-256 of the secret: what the store keeps.
    pub fn hash(&self) -> [u8; 32] {
        Sha256::digest(self.secret).into()
    }

    /// Whether the secret's hash equals `stored`, in time independent of where they differ.
    pub fn verify(&self, stored: &[u8]) -> bool {
        constant_time_eq(&self.hash(), stored)
    }
}

impl fmt::Debug for Secret {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Secret {{ id: {}, .. }}", self.id)
    }
}

/// Equality of two byte strings in time that depends only on their lengths.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let diff = a.iter().zip(b).fold(0u8, |d, (x, y)| d | (x ^ y));
    std::hint::black_box(diff) == 0
}

/// Lower-case hex.
pub fn hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        s.push(DIGITS[usize::from(b >> 4)] as char);
        s.push(DIGITS[usize::from(b & 15)] as char);
    }
    s
}

fn unhex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    s.as_bytes()
        .chunks(2)
        .map(|c| {
            let d = |x: u8| (x as char).to_digit(16);
            Some((d(c[0])? * 16 + d(c[1])?) as u8)
        })
        .collect()
}

/// A secret string (a token's text, a password) that `Debug` does not print.
#[derive(Clone, PartialEq, Eq, Default)]
pub struct SecretText(String);

impl SecretText {
    /// Wraps `s`.
    pub fn new(s: impl Into<String>) -> SecretText {
        SecretText(s.into())
    }
    /// The secret itself.
    pub fn expose(&self) -> &str {
        &self.0
    }
}

impl fmt::Debug for SecretText {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SecretText(..)")
    }
}

/// Who is asking: the token (its id and name), its scopes and, for an ingest token
/// bound to doors, the doors it may write.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Principal {
    /// The token's id.
    pub token_id: String,
    /// The token's name (logged with every use).
    pub name: String,
    /// What it may do.
    pub scopes: Scopes,
    /// The doors it may write (`None`: every door).
    pub doors: Option<DoorPattern>,
}

impl Principal {
    /// The service without authentication (`--no-auth`): everything.
    pub fn anyone() -> Principal {
        Principal {
            token_id: String::new(),
            name: "(no auth)".into(),
            scopes: Scopes::of(&Scope::ALL),
            doors: None,
        }
    }

    /// Whether it may write `door`'s operations and events.
    pub fn may_write(&self, door: &str) -> bool {
        self.scopes.has(Scope::Ingest) && self.doors.as_ref().is_none_or(|p| p.matches(door))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_match_like_shell_globs_with_star_only() {
        let p = DoorPattern::parse("T01-*").expect("pattern");
        assert!(p.matches("T01-D1"));
        assert!(p.matches("T01-"));
        assert!(!p.matches("T011-D1"));
        assert!(!p.matches("T02-D1"));
        let q = DoorPattern::parse("*-D1,T03-D*2").expect("patterns");
        assert!(q.matches("T09-D1"));
        assert!(q.matches("T03-D12"));
        assert!(q.matches("T03-D2"));
        assert!(!q.matches("T03-D21"));
        assert!(DoorPattern::parse("*").expect("star").matches("anything"));
        for bad in ["", "T01 *", "T01-?", "a,,b", &"x".repeat(65), "T0\u{2010}1"] {
            assert!(DoorPattern::parse(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn scopes_parse_and_refuse_unknown_names() {
        let s = Scopes::parse("read, ingest,read").expect("scopes");
        assert!(s.has(Scope::Read) && s.has(Scope::Ingest) && !s.has(Scope::Admin));
        assert_eq!(s.to_string(), "ingest,read");
        assert_eq!(
            Scopes::parse("writer"),
            Err(AuthError::Scope("writer".into()))
        );
        assert_eq!(Scopes::parse(" , "), Err(AuthError::NoScope));
    }

    #[test]
    fn a_token_round_trips_and_only_its_own_secret_verifies() {
        let t = Secret::generate().expect("random");
        let text = t.text();
        assert_eq!(text.len(), 3 + 16 + 1 + 64);
        let back = Secret::parse(&text).expect("parse");
        assert_eq!(back.id, t.id);
        assert!(back.verify(&t.hash()));
        let other = Secret::generate().expect("random");
        assert_ne!(other.text(), text, "two tokens differ");
        assert!(!other.verify(&t.hash()));
        // A changed digit of the secret does not verify.
        let mut chars: Vec<char> = text.chars().collect();
        let last = chars.len() - 1;
        chars[last] = if chars[last] == '0' { '1' } else { '0' };
        let forged: String = chars.into_iter().collect();
        assert!(!Secret::parse(&forged).expect("parse").verify(&t.hash()));
        for bad in ["", "dw_", "Bearer x", "dw_0123_00", &text[..text.len() - 1]] {
            assert!(Secret::parse(bad).is_none(), "{bad:?}");
        }
    }

    #[test]
    fn sha256_is_the_standard_one() {
        // FIPS 180-2 test vector: SHA-256("abc").
        let d: [u8; 32] = Sha256::digest(b"abc").into();
        assert_eq!(
            hex(&d),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn an_ingest_token_bound_to_doors_writes_only_those() {
        let p = Principal {
            token_id: "0".repeat(16),
            name: "train-01".into(),
            scopes: Scopes::of(&[Scope::Ingest]),
            doors: Some(DoorPattern::parse("T01-*").expect("pattern")),
        };
        assert!(p.may_write("T01-D3"));
        assert!(!p.may_write("T02-D3"));
        let reader = Principal {
            scopes: Scopes::of(&[Scope::Read]),
            doors: None,
            ..p
        };
        assert!(!reader.may_write("T01-D3"));
        assert!(Principal::anyone().may_write("X"));
    }
}
