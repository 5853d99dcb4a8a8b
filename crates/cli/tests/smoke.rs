//! Usage-level checks of the `piaf` binary. Their presence also makes
//! `cargo test --workspace` build the binary that the end-to-end tests in the
//! workspace's `tests/` drive.

use std::process::Command;

fn piaf(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_piaf"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn help_lists_the_commands() {
    let o = piaf(&["--help"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for command in ["inspect", "compare"] {
        assert!(
            text.contains(command),
            "{command} missing from --help:\n{text}"
        );
    }
}

#[test]
fn usage_errors_exit_2_and_say_what_is_wrong() {
    let o = piaf(&["inspect"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("<CAPTURE>"));
    let o = piaf(&["frobnicate"]);
    assert_eq!(o.status.code(), Some(2));
}
