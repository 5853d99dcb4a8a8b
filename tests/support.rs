//! Shared helpers: locating the `piaf` binary, temporary directories, byte patching of
//! captures with checksums fixed up (to reach the checks behind the checksums).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The `piaf` binary of this build. `cargo test --workspace` builds it before any test
/// runs, because `crates/cli` has integration tests of its own (cargo builds a package's
/// binaries for its integration tests); running this binary alone needs
/// `cargo build -p piaf-cli` first.
pub fn piaf_bin() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        // target/<profile>/deps/main-HASH → target/<profile>/piaf
        let exe = std::env::current_exe().expect("test binary path");
        let profile_dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("test binary lives in target/<profile>/deps");
        let bin = profile_dir.join(format!("piaf{}", std::env::consts::EXE_SUFFIX));
        assert!(
            bin.exists(),
            "piaf binary not found at {}: run `cargo test --workspace` (or `cargo build -p piaf-cli`)",
            bin.display()
        );
        bin
    })
}

/// Runs `piaf` with `args`; returns its output.
pub fn piaf(args: &[&str]) -> Output {
    Command::new(piaf_bin())
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("running piaf")
}

/// Runs `piaf` with `args` in the folder `dir`; returns its output.
pub fn piaf_in(dir: &std::path::Path, args: &[&str]) -> Output {
    Command::new(piaf_bin())
        .current_dir(dir)
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("running piaf")
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn temp_dir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("piaf-test-")
        .tempdir()
        .expect("creating a temporary directory")
}

/// The repository root.
pub fn repo_root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn le_u64(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

/// Recomputes the header, table and prelude checksums after a patch, so that a test
/// reaches the structural check behind them.
pub fn fix_checksums(b: &mut [u8]) {
    let header_len = le_u64(b, 24) as usize;
    let header_crc = crc32fast::hash(&b[64..64 + header_len]);
    b[32..36].copy_from_slice(&header_crc.to_le_bytes());
    let count = le_u32(b, 36) as usize;
    let table = le_u64(b, 40) as usize;
    let table_crc = crc32fast::hash(&b[table..table + count * 48]);
    b[48..52].copy_from_slice(&table_crc.to_le_bytes());
    let prelude_crc = crc32fast::hash(&b[0..60]);
    b[60..64].copy_from_slice(&prelude_crc.to_le_bytes());
}

/// Byte offset of field `field_at` (0 = tag, 24 = offset, 32 = length, …) of section-table
/// entry `entry`.
pub fn table_field(b: &[u8], entry: usize, field_at: usize) -> usize {
    le_u64(b, 40) as usize + entry * 48 + field_at
}
