//! Files a node read or wrote outside the cache, remembered by a stat fingerprint (size,
//! modification time, inode, as git's index and Bazel's digest cache do), so a later run can tell
//! "unchanged" without reading them. A fingerprint taken within [`RACY`] of the file's
//! modification is not trusted: a write in the same clock tick could leave size and time as
//! they were (git's "racily clean" case), so such a file is compared by content instead.

use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::Digest;

/// How close to its modification a fingerprint may be taken and still be trusted.
pub const RACY: Duration = Duration::from_secs(2);

/// A file as a node saw it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileStamp {
    pub path: String,
    pub size: u64,
    /// Modification time, nanoseconds since the Unix epoch.
    pub mtime_ns: i128,
    pub inode: u64,
    /// When the fingerprint was taken, nanoseconds since the Unix epoch.
    pub taken_ns: i128,
    /// The content digest, where the node had the bytes (files it wrote); a racy fingerprint of
    /// a file without one is never trusted.
    pub digest: Option<Digest>,
}

fn nanos(t: SystemTime) -> i128 {
    match t.duration_since(UNIX_EPOCH) {
        Ok(d) => d.as_nanos() as i128,
        Err(e) => -(e.duration().as_nanos() as i128),
    }
}

#[cfg(unix)]
fn inode(meta: &std::fs::Metadata) -> u64 {
    std::os::unix::fs::MetadataExt::ino(meta)
}

#[cfg(not(unix))]
fn inode(_meta: &std::fs::Metadata) -> u64 {
    0
}

/// The file's fingerprint now.
pub fn stamp(path: &Path, digest: Option<Digest>) -> std::io::Result<FileStamp> {
    let meta = std::fs::metadata(path)?;
    Ok(FileStamp {
        path: path.display().to_string(),
        size: meta.len(),
        mtime_ns: nanos(meta.modified()?),
        inode: inode(&meta),
        taken_ns: nanos(SystemTime::now()),
        digest,
    })
}

/// File digests remembered by fingerprint, so an unchanged file is not hashed again (the local
/// cache implements it).
pub trait DigestMemo: Send + Sync {
    fn recall(&self, fingerprint: &Digest) -> Option<Digest>;
    fn remember(&self, fingerprint: &Digest, digest: &Digest);
}

/// A file's content digest (BLAKE3, as [`Digest::of_large`]), from `memo` when the file's
/// fingerprint is trusted and known; otherwise hashed, and remembered if the file did not change
/// while it was read.
pub fn digest_file(path: &Path, memo: Option<&dyn DigestMemo>) -> std::io::Result<Digest> {
    let before = stamp(path, None)?;
    let trusted = !before.racy();
    if trusted && let Some(d) = memo.and_then(|m| m.recall(&before.fingerprint())) {
        return Ok(d);
    }
    let mut h = blake3::Hasher::new();
    h.update_mmap_rayon(path)?;
    let digest = Digest(*h.finalize().as_bytes());
    let after = stamp(path, None)?;
    if let Some(m) = memo
        && trusted
        && after.same_file_as(&before)
    {
        m.remember(&before.fingerprint(), &digest);
    }
    Ok(digest)
}

impl FileStamp {
    /// Path, size, modification time and inode, as one name.
    pub fn fingerprint(&self) -> Digest {
        Digest::of(format!("n2p-file 1\n{}\n{}\n{}\n{}", self.path, self.size, self.mtime_ns, self.inode).as_bytes())
    }

    fn same_file_as(&self, other: &FileStamp) -> bool {
        self.path == other.path && self.size == other.size && self.mtime_ns == other.mtime_ns && self.inode == other.inode
    }

    /// Whether the fingerprint was taken too soon after the file changed to be trusted.
    pub fn racy(&self) -> bool {
        self.taken_ns - self.mtime_ns < RACY.as_nanos() as i128
    }

    /// Whether the file is still as it was: the same fingerprint (and, for a racy one, the same
    /// content, which needs its digest).
    pub fn unchanged(&self) -> bool {
        let Ok(now) = stamp(Path::new(&self.path), None) else {
            return false;
        };
        if !now.same_file_as(self) {
            return false;
        }
        if !self.racy() {
            return true;
        }
        match self.digest {
            Some(d) => std::fs::read(&self.path).is_ok_and(|bytes| Digest::of_large(&bytes) == d),
            None => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_changed_in_place_is_seen_even_within_one_clock_tick() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("f");
        std::fs::write(&p, b"one").expect("write");
        let s = stamp(&p, Some(Digest::of_large(b"one"))).expect("stamp");
        assert!(s.racy(), "just written");
        assert!(s.unchanged(), "racy, but the content still matches");
        std::fs::write(&p, b"two").expect("write");
        assert!(!s.unchanged(), "same size, maybe the same mtime: the digest tells");
        let blind = stamp(&p, None).expect("stamp");
        assert!(!blind.unchanged(), "a racy fingerprint without a digest is never trusted");
    }

    #[derive(Default)]
    struct Memo(std::sync::Mutex<std::collections::BTreeMap<Digest, Digest>>);

    impl DigestMemo for Memo {
        fn recall(&self, f: &Digest) -> Option<Digest> {
            self.0.lock().expect("lock").get(f).copied()
        }
        fn remember(&self, f: &Digest, d: &Digest) {
            self.0.lock().expect("lock").insert(*f, *d);
        }
    }

    #[test]
    fn an_unchanged_file_is_not_hashed_again_and_a_changed_one_is() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("model.onnx");
        std::fs::write(&p, b"weights").expect("write");
        let old = SystemTime::now() - Duration::from_secs(60);
        std::fs::File::options().write(true).open(&p).expect("open").set_modified(old).expect("mtime");
        let memo = Memo::default();
        let d = digest_file(&p, Some(&memo)).expect("digest");
        assert_eq!(d, Digest::of_large(b"weights"));
        assert_eq!(memo.0.lock().expect("lock").len(), 1, "remembered");
        // Plant a different answer: a second call must come from the memo.
        let key = *memo.0.lock().expect("lock").keys().next().expect("key");
        memo.remember(&key, &Digest([7; 32]));
        assert_eq!(digest_file(&p, Some(&memo)).expect("digest"), Digest([7; 32]));
        // A change of content changes the fingerprint: hashed again.
        std::fs::write(&p, b"new weights").expect("write");
        assert_eq!(digest_file(&p, Some(&memo)).expect("digest"), Digest::of_large(b"new weights"));
        // A file modified just now is hashed, and not remembered.
        let before = memo.0.lock().expect("lock").len();
        digest_file(&p, Some(&memo)).expect("digest");
        assert_eq!(memo.0.lock().expect("lock").len(), before, "a racy fingerprint is not remembered");
    }

    #[test]
    fn an_old_file_is_judged_by_its_fingerprint() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("f");
        std::fs::write(&p, b"abc").expect("write");
        let old = SystemTime::now() - Duration::from_secs(60);
        std::fs::File::options().write(true).open(&p).expect("open").set_modified(old).expect("mtime");
        let s = stamp(&p, None).expect("stamp");
        assert!(!s.racy() && s.unchanged());
        std::fs::write(&p, b"abcd").expect("write");
        assert!(!s.unchanged());
        std::fs::remove_file(&p).expect("rm");
        assert!(!s.unchanged(), "a missing file is changed");
    }
}
