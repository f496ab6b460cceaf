//! The on-disk cache of compiled components, authenticated.
//!
//! Deserializing compiled code is `unsafe`: wasmtime runs it as machine code. The folder is the
//! user's, so each file carries a keyed BLAKE3 MAC of its bytes under a key this machine made
//! (`key`, 32 random bytes, readable by its owner only); a file whose MAC does not verify (planted
//! by someone who cannot read the key, torn, copied from another machine) is deleted and the
//! component compiled again. Files are written under unique temporary names, synced, then
//! renamed, so a reader never sees half a file and two processes never write the same temp file.

use std::io::Write;
use std::path::Path;

const MAC_LEN: usize = 32;
const KEY_FILE: &str = "key";

/// The folder's key, made on first use.
pub(crate) fn key(dir: &Path) -> std::io::Result<[u8; 32]> {
    let path = dir.join(KEY_FILE);
    match std::fs::read(&path) {
        Ok(bytes) if bytes.len() == 32 => {
            let mut k = [0u8; 32];
            k.copy_from_slice(&bytes);
            return Ok(k);
        }
        // A short or long key file is not ours: make a new one (every file it signed is refused).
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    let mut k = [0u8; 32];
    getrandom::fill(&mut k).map_err(|e| std::io::Error::other(format!("no randomness for the compiled-cache key: {e}")))?;
    std::fs::create_dir_all(dir)?;
    write_atomically(&path, &k)?;
    // Another process may have made its key first: the file on disk is the key.
    let bytes = std::fs::read(&path)?;
    if bytes.len() == 32 {
        k.copy_from_slice(&bytes);
    }
    Ok(k)
}

/// The compiled bytes at `path` if their MAC verifies under `key`; a file that does not verify
/// is removed.
pub(crate) fn read(path: &Path, key: &[u8; 32]) -> Option<Vec<u8>> {
    let bytes = std::fs::read(path).ok()?;
    if bytes.len() > MAC_LEN {
        let (mac, body) = bytes.split_at(MAC_LEN);
        // blake3::Hash compares in constant time.
        if blake3::Hash::from_slice(mac).ok()? == blake3::keyed_hash(key, body) {
            return Some(body.to_vec());
        }
    }
    tracing::warn!(file = %path.display(), "a compiled plugin failed its integrity check: removed, compiling again");
    let _ = std::fs::remove_file(path);
    None
}

/// Writes `body` with its MAC.
pub(crate) fn write(path: &Path, key: &[u8; 32], body: &[u8]) -> std::io::Result<()> {
    let mut bytes = Vec::with_capacity(MAC_LEN + body.len());
    bytes.extend_from_slice(blake3::keyed_hash(key, body).as_bytes());
    bytes.extend_from_slice(body);
    write_atomically(path, &bytes)
}

/// Writes `bytes` to `path` through a temporary file in the same folder (`tempfile` makes it
/// with a unique name, readable by its owner only), synced, then renamed over `path`.
fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map(drop).map_err(|e| e.error)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_signed_file_reads_back_and_a_tampered_or_foreign_one_is_removed() {
        let dir = tempfile::tempdir().expect("tmp");
        let k = key(dir.path()).expect("key");
        assert_eq!(key(dir.path()).expect("again"), k, "the key persists");
        let path = dir.path().join("c.cwasm");
        write(&path, &k, b"compiled code").expect("writes");
        assert_eq!(read(&path, &k).as_deref(), Some(&b"compiled code"[..]));
        // One byte of the code changed.
        let mut bytes = std::fs::read(&path).expect("reads");
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        std::fs::write(&path, &bytes).expect("tampers");
        assert_eq!(read(&path, &k), None);
        assert!(!path.exists(), "the tampered file is removed");
        // Signed under another machine's key.
        write(&path, &[7u8; 32], b"compiled code").expect("writes");
        assert_eq!(read(&path, &k), None);
        // Planted without a MAC at all, and torn.
        std::fs::write(&path, b"\x7fELF").expect("plants");
        assert_eq!(read(&path, &k), None);
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .expect("dir")
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty(), "no temporary files are left");
    }

    #[cfg(unix)]
    #[test]
    fn the_key_is_readable_by_its_owner_only() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().expect("tmp");
        key(dir.path()).expect("key");
        let mode = std::fs::metadata(dir.path().join(KEY_FILE)).expect("key file").permissions().mode();
        assert_eq!(mode & 0o077, 0, "mode {mode:o}");
    }
}
