//! End-to-end tests of the `doorwatch` binary, one module per subcommand family.
//! Every run goes through [`util::Cmd`], which prints the command, its stdout and its
//! stderr when an assertion fails.

mod util;

mod cli;
