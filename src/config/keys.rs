//! Private files: the worker-id key, created once, and any file written
//! owner-only and atomically (also the admin token and backups).

use std::path::Path;

use anyhow::Context;

/// Reads the worker-id HMAC key, creating a random one on first run.
pub fn load_or_create_key(path: &Path) -> anyhow::Result<Vec<u8>> {
    match read_key(path)? {
        Some(key) => Ok(key),
        None => create_key(path),
    }
}

/// Reads the worker-id HMAC key; None if there is no file at `path`.
pub fn read_key(path: &Path) -> anyhow::Result<Option<Vec<u8>>> {
    match std::fs::read(path) {
        Ok(bytes) => {
            let key = hex::decode(String::from_utf8_lossy(&bytes).trim())
                .with_context(|| format!("the key file {} is not hex", path.display()))?;
            anyhow::ensure!(
                key.len() >= 16,
                "the key in {} is too short",
                path.display()
            );
            Ok(Some(key))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading the key file {}", path.display())),
    }
}

/// Creates a random worker-id key at `path` (and its folder).
pub fn create_key(path: &Path) -> anyhow::Result<Vec<u8>> {
    use rand::RngCore;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut key = vec![0u8; 32];
    rand::rng().fill_bytes(&mut key);
    write_private(path, hex::encode(&key).as_bytes())
        .with_context(|| format!("writing the key file {}", path.display()))?;
    tracing::info!("created the worker-id key {}", path.display());
    Ok(key)
}

/// Writes a private file (mode 0600) atomically: a temporary file in the
/// same directory, synced, then renamed over `path`, so that a crash leaves
/// either no file or the whole one, never a truncated one.
pub fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let result = (|| {
        let mut f = options.open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable once the directory is synced.
        std::fs::File::open(dir)?.sync_all()
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_worker_key_is_created_once_and_then_reused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/worker.key");
        let a = load_or_create_key(&path).unwrap();
        let b = load_or_create_key(&path).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.len(), 32);
    }
}
