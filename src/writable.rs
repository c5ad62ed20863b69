//! Whether a folder takes new files, asked the only way that is sure: a
//! probe file made (never over an existing one) and removed again. The
//! server's start-up (the database's folder, the cache's) and `exemplar
//! preflight` ask it.

use std::path::Path;

/// Makes and removes a probe file in `dir` (which must exist); the error
/// is the operating system's (read-only, permission denied, …).
pub fn probe(dir: &Path) -> std::io::Result<()> {
    let file = dir.join(format!(".exemplar-write-check.{}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&file)?;
    let _ = std::fs::remove_file(&file);
    Ok(())
}
