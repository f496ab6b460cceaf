//! The local-directory backend.
//!
//! ```text
//! <dir>/VERSION                 format marker
//! <dir>/lock                    shared by every process using the cache, exclusive for GC
//! <dir>/blobs/ab/<digest>       artifact bytes, named by their BLAKE3 digest
//! <dir>/actions/ab/<key>.json   action records
//! <dir>/runs/<graph>.json       latest run record per graph (named by the digest of its name)
//! <dir>/stamps/ab/<key>.json    files volatile nodes and sinks read or wrote (their fingerprints)
//! <dir>/stamps/files/ab/<fp>    the digest of a file by its fingerprint (path, size, mtime, inode)
//! <dir>/locks/<key>.lock        per-key execution locks
//! <dir>/tmp/                    files being written; renamed into place when complete
//! ```
//!
//! Every write goes to `tmp/` and is renamed into place, so a reader sees a whole file or none,
//! and a process killed at any point leaves at worst a stray temp file. Blob contents are
//! verified on every read. Last use is the file's mtime, refreshed on each hit (for LRU GC).

use std::collections::{BTreeMap, HashSet};
use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use tracing::warn;

use super::{
    ActionRecord, GcReport, KeyLock, RecordError, RunRecord, SharedStore, StampRecord, Store, StoreError, StoreStats, VerifyReport,
};
use crate::Digest;
use crate::schema::Determinism;

const FORMAT: &str = "n2p-cache 1";
/// Temp files older than this are leftovers of killed processes.
const STALE_TEMP: Duration = Duration::from_secs(3600);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LockMode {
    /// Runs: many processes at once.
    Shared,
    /// GC: waits until no other process uses the cache.
    Exclusive,
}

pub struct LocalStore {
    root: PathBuf,
    mode: LockMode,
    _lock: File,
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> StoreError + '_ {
    move |source| StoreError::Io { path: path.display().to_string(), source }
}

impl LocalStore {
    /// The record stored under `key`, or why it is unusable: damage is removed (the next run
    /// recomputes it), a record another n2p version wrote is left for that version.
    fn read_action(&self, key: &Digest) -> Result<Option<Result<ActionRecord, RecordError>>, StoreError> {
        let path = self.action_path(key);
        let Some(bytes) = read_if_exists(&path)? else {
            return Ok(None);
        };
        let read = ActionRecord::open(&bytes, key, None);
        match &read {
            Ok(_) => touch(&path),
            Err(e @ RecordError::Damaged(_)) => {
                warn!("corrupt action record {}: {e}; discarding it", key.short());
                let _ = fs::remove_file(&path);
            }
            Err(e) => warn!("action record {} skipped: {e}", key.short()),
        }
        Ok(Some(read))
    }

    pub fn open(root: impl Into<PathBuf>, mode: LockMode) -> Result<Self, StoreError> {
        let root = root.into();
        for sub in ["blobs", "actions", "runs", "stamps", "locks", "tmp"] {
            let p = root.join(sub);
            fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        let version = root.join("VERSION");
        match fs::read_to_string(&version) {
            Ok(found) if found.trim() == FORMAT => {}
            Ok(found) => {
                return Err(StoreError::Incompatible { path: root.display().to_string(), found: found.trim().to_string() });
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => write_atomic(&root, &version, FORMAT.as_bytes())?,
            Err(e) => return Err(io_err(&version)(e)),
        }
        let lock_path = root.join("lock");
        let lock = OpenOptions::new().create(true).truncate(false).write(true).open(&lock_path).map_err(io_err(&lock_path))?;
        match mode {
            LockMode::Shared => lock.lock_shared().map_err(io_err(&lock_path))?,
            LockMode::Exclusive => {
                if lock.try_lock().is_err() {
                    warn!("waiting for other n2p processes to release the cache at {}", root.display());
                    lock.lock().map_err(io_err(&lock_path))?;
                }
            }
        }
        Ok(Self { root, mode, _lock: lock })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    fn blob_path(&self, d: &Digest) -> PathBuf {
        let hex = d.hex();
        self.root.join("blobs").join(&hex[..2]).join(hex)
    }

    fn action_path(&self, key: &Digest) -> PathBuf {
        let hex = key.hex();
        self.root.join("actions").join(&hex[..2]).join(format!("{hex}.json"))
    }

    fn stamp_path(&self, key: &Digest) -> PathBuf {
        let hex = key.hex();
        self.root.join("stamps").join(&hex[..2]).join(format!("{hex}.json"))
    }

    fn run_path(&self, graph: &str) -> PathBuf {
        self.root.join("runs").join(format!("{}.json", Digest::of(graph.as_bytes()).hex()))
    }

    fn write(&self, path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
        write_atomic(&self.root, path, bytes)
    }
}

/// Writes to a temp file in `<root>/tmp` and renames it over `path`.
fn write_atomic(root: &Path, path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    if let Some(parent) = path.parent() {
        fs::create_dir_all(parent).map_err(io_err(parent))?;
    }
    let tmp_dir = root.join("tmp");
    fs::create_dir_all(&tmp_dir).map_err(io_err(&tmp_dir))?;
    let mut tmp = tempfile::NamedTempFile::new_in(&tmp_dir).map_err(io_err(&tmp_dir))?;
    tmp.write_all(bytes).map_err(io_err(tmp.path()))?;
    tmp.as_file().sync_data().map_err(io_err(path))?;
    tmp.persist(path).map_err(|e| io_err(path)(e.error))?;
    Ok(())
}

fn touch(path: &Path) {
    // Best effort: a failed touch only makes LRU slightly less accurate.
    if let Ok(f) = OpenOptions::new().write(true).open(path) {
        let _ = f.set_modified(SystemTime::now());
    }
}

fn read_if_exists(path: &Path) -> Result<Option<Vec<u8>>, StoreError> {
    match File::open(path) {
        Ok(mut f) => {
            let mut buf = Vec::with_capacity(f.metadata().map(|m| m.len() as usize).unwrap_or(0));
            f.read_to_end(&mut buf).map_err(io_err(path))?;
            Ok(Some(buf))
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(io_err(path)(e)),
    }
}

struct Entry {
    path: PathBuf,
    size: u64,
    mtime: SystemTime,
}

fn walk(dir: &Path, out: &mut Vec<Entry>) -> Result<(), StoreError> {
    let rd = match fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io_err(dir)(e)),
    };
    for entry in rd {
        let entry = entry.map_err(io_err(dir))?;
        let path = entry.path();
        let Ok(meta) = entry.metadata() else { continue };
        if meta.is_dir() {
            walk(&path, out)?;
        } else {
            out.push(Entry { path, size: meta.len(), mtime: meta.modified().unwrap_or(SystemTime::UNIX_EPOCH) });
        }
    }
    Ok(())
}

fn digest_of_name(path: &Path) -> Option<Digest> {
    path.file_name()?.to_str()?.trim_end_matches(".json").parse().ok()
}

impl SharedStore for LocalStore {
    fn location(&self) -> String {
        self.root.display().to_string()
    }

    fn get_blob(&self, digest: &Digest) -> Result<Option<Vec<u8>>, StoreError> {
        let path = self.blob_path(digest);
        let Some(bytes) = read_if_exists(&path)? else {
            return Ok(None);
        };
        let actual = Digest::of_large(&bytes);
        if actual != *digest {
            warn!(
                "corrupt blob {} in the cache ({} bytes hash to {}); discarding it and recomputing",
                digest.short(),
                bytes.len(),
                actual.short()
            );
            let _ = fs::remove_file(&path);
            return Ok(None);
        }
        touch(&path);
        Ok(Some(bytes))
    }

    fn has_blob(&self, digest: &Digest) -> Result<bool, StoreError> {
        Ok(self.blob_path(digest).is_file())
    }

    fn put_blob(&self, bytes: &[u8]) -> Result<Digest, StoreError> {
        let digest = Digest::of_large(bytes);
        let path = self.blob_path(&digest);
        // Same name, same content: an existing blob need not be rewritten (reads verify it).
        if path.is_file() {
            touch(&path);
        } else {
            self.write(&path, bytes)?;
        }
        Ok(digest)
    }

    fn get_action(&self, key: &Digest) -> Result<Option<ActionRecord>, StoreError> {
        Ok(self.read_action(key)?.and_then(Result::ok))
    }

    fn put_action(&self, record: &ActionRecord, _replace: bool) -> Result<ActionRecord, StoreError> {
        // The scheduler holds the key's lock (`lock_key`) while it computes and writes, so two
        // processes on this machine never race here.
        let bytes = record.encode().map_err(|e| io_err(&self.root)(e.into()))?;
        self.write(&self.action_path(&record.key), &bytes)?;
        Ok(record.clone())
    }
}

impl crate::files::DigestMemo for LocalStore {
    fn recall(&self, fingerprint: &Digest) -> Option<Digest> {
        let hex = fingerprint.hex();
        let text = fs::read_to_string(self.root.join("stamps/files").join(&hex[..2]).join(hex)).ok()?;
        text.trim().parse().ok()
    }

    fn remember(&self, fingerprint: &Digest, digest: &Digest) {
        let hex = fingerprint.hex();
        // Best effort: a digest not remembered is only computed again.
        let _ = self.write(&self.root.join("stamps/files").join(&hex[..2]).join(hex), digest.hex().as_bytes());
    }
}

impl crate::facts::FactMemo for LocalStore {
    fn recall_fact(&self, topic: &str, key: &str) -> Option<String> {
        fs::read_to_string(self.root.join("facts").join(crate::facts::fact_file(topic, key))).ok()
    }

    fn remember_fact(&self, topic: &str, key: &str, value: &str) {
        let _ = self.write(&self.root.join("facts").join(crate::facts::fact_file(topic, key)), value.as_bytes());
    }
}

impl Store for LocalStore {
    fn get_run(&self, graph: &str) -> Result<Option<RunRecord>, StoreError> {
        let path = self.run_path(graph);
        let Some(bytes) = read_if_exists(&path)? else {
            return Ok(None);
        };
        match serde_json::from_slice(&bytes) {
            Ok(r) => Ok(Some(r)),
            Err(e) => {
                warn!("unreadable run record for graph `{graph}` ({e}); ignoring it");
                Ok(None)
            }
        }
    }

    fn put_run(&self, record: &RunRecord) -> Result<(), StoreError> {
        let bytes = serde_json::to_vec_pretty(record).map_err(|e| io_err(&self.root)(e.into()))?;
        self.write(&self.run_path(&record.graph), &bytes)
    }

    fn get_stamps(&self, key: &Digest) -> Result<Option<StampRecord>, StoreError> {
        let path = self.stamp_path(key);
        let Some(bytes) = read_if_exists(&path)? else {
            return Ok(None);
        };
        // A stamp record is only a shortcut: anything unreadable is a miss (the node runs).
        Ok(serde_json::from_slice::<StampRecord>(&bytes).ok().filter(|r| r.key == *key))
    }

    fn put_stamps(&self, record: &StampRecord) -> Result<(), StoreError> {
        let bytes = serde_json::to_vec(record).map_err(|e| io_err(&self.root)(e.into()))?;
        self.write(&self.stamp_path(&record.key), &bytes)
    }

    fn lock_key(&self, key: &Digest) -> Result<KeyLock, StoreError> {
        let path = self.root.join("locks").join(format!("{}.lock", key.hex()));
        let f = OpenOptions::new().create(true).truncate(false).write(true).open(&path).map_err(io_err(&path))?;
        f.lock().map_err(io_err(&path))?;
        Ok(Box::new(f))
    }

    fn stats(&self) -> Result<StoreStats, StoreError> {
        let mut s = StoreStats { location: self.location(), ..Default::default() };
        let mut blobs = Vec::new();
        walk(&self.root.join("blobs"), &mut blobs)?;
        s.blobs = blobs.len() as u64;
        s.blob_bytes = blobs.iter().map(|e| e.size).sum();
        let mut actions = Vec::new();
        walk(&self.root.join("actions"), &mut actions)?;
        s.actions = actions.len() as u64;
        for a in &actions {
            if let Some(rec) = read_if_exists(&a.path)?.and_then(|b| ActionRecord::peek(&b))
                && rec.determinism == Determinism::Recorded
            {
                s.recorded_actions += 1;
            }
        }
        let mut runs = Vec::new();
        walk(&self.root.join("runs"), &mut runs)?;
        s.runs = runs.len() as u64;
        let mut stamps = Vec::new();
        walk(&self.root.join("stamps"), &mut stamps)?;
        s.stamps = stamps.len() as u64;
        let mut tmp = Vec::new();
        walk(&self.root.join("tmp"), &mut tmp)?;
        s.temp_files = tmp.len() as u64;
        s.temp_bytes = tmp.iter().map(|e| e.size).sum();
        Ok(s)
    }

    fn verify(&self) -> Result<VerifyReport, StoreError> {
        let mut r = VerifyReport::default();
        let mut blobs = Vec::new();
        walk(&self.root.join("blobs"), &mut blobs)?;
        for b in &blobs {
            r.blobs += 1;
            if let Some(d) = digest_of_name(&b.path) {
                // get_blob hashes, warns and removes a corrupt one.
                if self.get_blob(&d)?.is_none() {
                    r.corrupt_blobs += 1;
                }
            }
        }
        let mut actions = Vec::new();
        walk(&self.root.join("actions"), &mut actions)?;
        for a in &actions {
            r.actions += 1;
            let Some(key) = digest_of_name(&a.path) else { continue };
            match self.read_action(&key)? {
                None => {}
                Some(Err(RecordError::Damaged(_))) => r.corrupt_actions += 1,
                Some(Err(_)) => r.foreign_actions += 1,
                Some(Ok(rec)) if !rec.outputs.values().all(|o| self.blob_path(&o.digest).is_file()) => {
                    warn!("action record {} names outputs that are gone; discarding it", key.short());
                    let _ = fs::remove_file(&a.path);
                    r.orphaned_actions += 1;
                }
                Some(Ok(_)) => {}
            }
        }
        Ok(r)
    }

    fn gc(&self, max_bytes: u64) -> Result<GcReport, StoreError> {
        if self.mode != LockMode::Exclusive {
            return Err(StoreError::NotExclusive { path: self.location() });
        }
        let mut report = GcReport::default();
        let now = SystemTime::now();

        let mut tmp = Vec::new();
        walk(&self.root.join("tmp"), &mut tmp)?;
        for t in tmp {
            if now.duration_since(t.mtime).unwrap_or_default() > STALE_TEMP {
                let _ = fs::remove_file(&t.path);
                report.temp_removed += 1;
            }
        }
        let mut locks = Vec::new();
        walk(&self.root.join("locks"), &mut locks)?;
        for l in locks {
            // Nobody else holds the cache (we are exclusive), so no key lock is in use.
            let _ = fs::remove_file(&l.path);
        }

        // What the latest run of each graph needs.
        let mut protected_keys = HashSet::new();
        let mut protected_blobs = HashSet::new();
        let mut runs = Vec::new();
        walk(&self.root.join("runs"), &mut runs)?;
        for r in &runs {
            let Some(bytes) = read_if_exists(&r.path)? else {
                continue;
            };
            let Ok(rec) = serde_json::from_slice::<RunRecord>(&bytes) else {
                continue;
            };
            for n in rec.nodes {
                if let Some(k) = n.key {
                    protected_keys.insert(k);
                }
                protected_blobs.extend(n.outputs.into_values());
            }
        }

        let mut blobs = Vec::new();
        walk(&self.root.join("blobs"), &mut blobs)?;
        let mut actions = Vec::new();
        walk(&self.root.join("actions"), &mut actions)?;
        let mut action_outputs: BTreeMap<PathBuf, (bool, Vec<Digest>)> = BTreeMap::new();
        for a in &actions {
            let rec = read_if_exists(&a.path)?.and_then(|b| ActionRecord::peek(&b));
            let (recorded, outs) = rec
                .map_or((false, Vec::new()), |r| (r.determinism == Determinism::Recorded, r.outputs.values().map(|o| o.digest).collect()));
            action_outputs.insert(a.path.clone(), (recorded, outs));
        }
        let total: u64 = blobs.iter().chain(&actions).map(|e| e.size).sum();
        report.bytes_before = total;

        // Candidates: unprotected entries, pure before recorded, oldest first.
        let mut candidates: Vec<(bool, SystemTime, &Entry, bool)> = Vec::new();
        for b in &blobs {
            let protected = digest_of_name(&b.path).is_some_and(|d| protected_blobs.contains(&d));
            if protected {
                report.protected_bytes += b.size;
            } else {
                candidates.push((false, b.mtime, b, false));
            }
        }
        for a in &actions {
            let protected = digest_of_name(&a.path).is_some_and(|d| protected_keys.contains(&d));
            let recorded = action_outputs.get(&a.path).is_some_and(|(r, _)| *r);
            if protected {
                report.protected_bytes += a.size;
            } else {
                candidates.push((recorded, a.mtime, a, true));
            }
        }
        candidates.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.cmp(&y.1)));

        let mut current = total;
        let mut removed_blobs = HashSet::new();
        for (_, _, e, is_action) in candidates {
            if current <= max_bytes {
                break;
            }
            if fs::remove_file(&e.path).is_ok() {
                current -= e.size;
                if is_action {
                    report.actions_removed += 1;
                } else {
                    report.blobs_removed += 1;
                    if let Some(d) = digest_of_name(&e.path) {
                        removed_blobs.insert(d);
                    }
                }
            }
        }
        // An action whose outputs are gone can never hit again: drop it too.
        for (path, (_, outs)) in &action_outputs {
            if outs.iter().any(|d| removed_blobs.contains(d)) && path.is_file() {
                let protected = digest_of_name(path).is_some_and(|d| protected_keys.contains(&d));
                if !protected
                    && let Ok(meta) = fs::metadata(path)
                    && fs::remove_file(path).is_ok()
                {
                    current -= meta.len();
                    report.actions_removed += 1;
                }
            }
        }
        // Fingerprints are a shortcut to outputs; one whose outputs are gone is dropped.
        let mut stamps = Vec::new();
        walk(&self.root.join("stamps"), &mut stamps)?;
        for st in stamps {
            let rec = read_if_exists(&st.path)?.and_then(|b| serde_json::from_slice::<StampRecord>(&b).ok());
            if rec.is_none_or(|r| r.outputs.values().any(|o| removed_blobs.contains(&o.digest))) {
                let _ = fs::remove_file(&st.path);
            }
        }
        report.bytes_after = current;
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::key::KeyComponents;
    use crate::schema::{ArtifactType, NodeSchema};
    use crate::store::OutputRecord;

    fn action(store: &LocalStore, payload: &[u8], kind: &str) -> ActionRecord {
        let d = store.put_blob(payload).expect("put");
        let comps = KeyComponents::new(&NodeSchema::new(kind, 1, ""), &BTreeMap::new(), BTreeMap::new());
        let rec = ActionRecord {
            key: comps.key(),
            components: comps,
            determinism: Determinism::Pure,
            outputs: BTreeMap::from([(
                "out".into(),
                OutputRecord { digest: d, ty: ArtifactType::known("text"), size: payload.len() as u64 },
            )]),
            duration_ms: 0,
            notes: Vec::new(),
        };
        store.put_action(&rec, false).expect("put action");
        rec
    }

    #[test]
    fn blobs_round_trip_and_corruption_is_a_miss() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = LocalStore::open(dir.path(), LockMode::Shared).expect("open");
        let d = store.put_blob(b"hello").expect("put");
        assert_eq!(store.get_blob(&d).expect("get").as_deref(), Some(&b"hello"[..]));
        fs::write(store.blob_path(&d), b"jello").expect("corrupt");
        assert_eq!(store.get_blob(&d).expect("get"), None);
        assert!(!store.has_blob(&d).expect("has"), "a corrupt blob is removed");
    }

    #[test]
    fn actions_round_trip_and_garbage_is_a_miss() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = LocalStore::open(dir.path(), LockMode::Shared).expect("open");
        let rec = action(&store, b"x", "k");
        assert_eq!(store.get_action(&rec.key).expect("get"), Some(rec.clone()));
        fs::write(store.action_path(&rec.key), b"{ truncated").expect("corrupt");
        assert_eq!(store.get_action(&rec.key).expect("get"), None);
    }

    /// Issue 28, part 11: `cache verify` removes damage and keeps another version's record.
    #[test]
    fn verify_keeps_a_record_another_version_wrote() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = LocalStore::open(dir.path(), LockMode::Shared).expect("open");
        let rec = action(&store, b"x", "k");
        let body = serde_json::to_vec_pretty(&rec).expect("body");
        fs::write(store.action_path(&rec.key), crate::store::frame(crate::store::RECORD_FORMAT + 1, &body, None)).expect("write");
        let damaged = action(&store, b"y", "d");
        let mut bytes = fs::read(store.action_path(&damaged.key)).expect("read");
        let last = bytes.len() - 2;
        bytes[last] ^= 1;
        fs::write(store.action_path(&damaged.key), bytes).expect("write");
        let report = store.verify().expect("verify");
        assert_eq!((report.foreign_actions, report.corrupt_actions), (1, 1), "{report:?}");
        assert!(store.action_path(&rec.key).is_file(), "the other version's record stays");
        assert!(!store.action_path(&damaged.key).is_file(), "damage is removed");
    }

    /// Regression (the soak's damage phase, trial 98 of a 100-trial run): a flipped bit that
    /// still parsed to an equal record (a damaged `"check"` name, ignored as an unknown field)
    /// passed `cache verify`. Every single-bit flip of a record is now refused.
    #[test]
    fn every_single_bit_flip_of_an_action_record_is_refused() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = LocalStore::open(dir.path(), LockMode::Shared).expect("open");
        let mut rec = action(&store, b"x", "k");
        rec.duration_ms = 1234;
        rec.notes = vec!["caf\u{e9} 1e5".into()];
        let bytes = rec.encode().expect("encode");
        assert_eq!(ActionRecord::decode(&bytes, &rec.key), Ok(rec.clone()));
        let mut accepted = Vec::new();
        for i in 0..bytes.len() {
            for bit in 0..8 {
                let mut b = bytes.clone();
                b[i] ^= 1 << bit;
                if ActionRecord::decode(&b, &rec.key).is_ok() {
                    accepted.push(format!("byte {i} ({:?}) bit {bit}", bytes[i] as char));
                }
            }
        }
        assert!(accepted.is_empty(), "{} flips accepted, e.g. {:?}", accepted.len(), &accepted[..accepted.len().min(5)]);
        // A record from before checks existed (its plain encoding) still loads.
        let plain = serde_json::to_vec_pretty(&rec).expect("plain");
        assert_eq!(ActionRecord::decode(&plain, &rec.key), Ok(rec));
    }

    #[test]
    fn gc_evicts_oldest_first_and_keeps_what_the_latest_run_needs() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = LocalStore::open(dir.path(), LockMode::Exclusive).expect("open");
        let old = action(&store, &[1u8; 4000], "old");
        let kept = action(&store, &[2u8; 4000], "kept");
        let past = SystemTime::now() - Duration::from_secs(1000);
        for p in [store.action_path(&old.key), store.blob_path(&old.outputs["out"].digest)] {
            File::options().write(true).open(&p).expect("open").set_modified(past).expect("mtime");
        }
        let protected = action(&store, &[3u8; 4000], "protected");
        for p in [store.action_path(&protected.key), store.blob_path(&protected.outputs["out"].digest)] {
            File::options().write(true).open(&p).expect("open").set_modified(past - Duration::from_secs(1000)).expect("mtime");
        }
        store
            .put_run(&RunRecord {
                graph: "g".into(),
                nodes: vec![crate::store::NodeRunRecord {
                    id: "p".into(),
                    status: crate::store::NodeStatus::Ran,
                    key: Some(protected.key),
                    components: None,
                    outputs: BTreeMap::from([("out".into(), protected.outputs["out"].digest)]),
                    reason: String::new(),
                    changes: Vec::new(),
                    group: None,
                }],
                finished_unix: 0,
            })
            .expect("run");
        let report = store.gc(10_000).expect("gc");
        assert!(report.bytes_after <= 10_000, "{report:?}");
        assert_eq!(store.get_action(&old.key).expect("get"), None, "oldest evicted");
        assert!(store.get_action(&protected.key).expect("get").is_some(), "protected kept");
        assert!(store.get_action(&kept.key).expect("get").is_some(), "newer kept");
    }

    #[test]
    fn gc_needs_exclusive_mode() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = LocalStore::open(dir.path(), LockMode::Shared).expect("open");
        assert!(matches!(store.gc(0), Err(StoreError::NotExclusive { .. })));
    }
}
