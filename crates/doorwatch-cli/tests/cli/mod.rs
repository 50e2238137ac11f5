//! CLI tests, one file per subcommand family.

mod help;
