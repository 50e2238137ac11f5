use crate::util::doorwatch;

#[test]
fn help_lists_every_subcommand() {
    let run = doorwatch(["--help"]).success();
    let mut run = run;
    for sub in [
        "demo", "simulate", "estimate", "pca", "features", "roughset", "train", "diagnose",
        "evaluate", "serve", "replay", "token",
    ] {
        run = run.stdout_has(sub);
    }
}

#[test]
fn unknown_subcommand_fails_with_a_message() {
    doorwatch(["no-such-command"])
        .failure()
        .stderr_has("unrecognized subcommand");
}
