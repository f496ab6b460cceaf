//! A local directory in front of a shared backend.
//!
//! Reads go to the local directory first and fall through to the shared one on a miss; a blob
//! read from the shared backend is kept locally. Writes go to the shared backend first and then
//! to the local directory, so an entry found locally was also written to the shared backend
//! (unless something removed it there since). Per-key locks, run records, stats and GC stay
//! local: they are about what this machine does.

use super::{
    ActionRecord, GcReport, KeyLock, LocalStore, RunRecord, SharedStore, StampRecord, Store, StoreError, StoreStats, Tier, TransferStats,
};
use crate::Digest;

pub struct TieredStore {
    local: LocalStore,
    remote: Box<dyn SharedStore>,
}

impl TieredStore {
    pub fn new(local: LocalStore, remote: Box<dyn SharedStore>) -> Self {
        Self { local, remote }
    }

    pub fn local(&self) -> &LocalStore {
        &self.local
    }

    /// A blob from the local copy, else from the shared backend (bounded by `size` when the
    /// record gives one), kept locally.
    fn read_through(&self, digest: &Digest, size: Option<u64>) -> Result<Option<Vec<u8>>, StoreError> {
        if let Some(bytes) = self.local.get_blob(digest)? {
            return Ok(Some(bytes));
        }
        let remote = match size {
            Some(size) => self.remote.get_blob_sized(digest, size)?,
            None => self.remote.get_blob(digest)?,
        };
        let Some(bytes) = remote else {
            return Ok(None);
        };
        self.local.put_blob(&bytes)?;
        Ok(Some(bytes))
    }
}

impl SharedStore for TieredStore {
    fn location(&self) -> String {
        format!("{} (local copy in {})", self.remote.location(), self.local.location())
    }

    fn get_blob(&self, digest: &Digest) -> Result<Option<Vec<u8>>, StoreError> {
        self.read_through(digest, None)
    }

    fn get_blob_sized(&self, digest: &Digest, size: u64) -> Result<Option<Vec<u8>>, StoreError> {
        self.read_through(digest, Some(size))
    }

    fn has_blob(&self, digest: &Digest) -> Result<bool, StoreError> {
        Ok(self.local.has_blob(digest)? || self.remote.has_blob(digest)?)
    }

    fn put_blob(&self, bytes: &[u8]) -> Result<Digest, StoreError> {
        let digest = self.remote.put_blob(bytes)?;
        self.local.put_blob(bytes)?;
        Ok(digest)
    }

    fn get_action(&self, key: &Digest) -> Result<Option<ActionRecord>, StoreError> {
        Ok(self.lookup_action(key)?.map(|(r, _)| r))
    }

    fn put_action(&self, record: &ActionRecord, replace: bool) -> Result<ActionRecord, StoreError> {
        let standing = self.remote.put_action(record, replace)?;
        self.local.put_action(&standing, true)?;
        Ok(standing)
    }

    fn transfer(&self) -> Option<TransferStats> {
        self.remote.transfer()
    }
}

impl crate::files::DigestMemo for TieredStore {
    fn recall(&self, fingerprint: &Digest) -> Option<Digest> {
        self.local.recall(fingerprint)
    }

    fn remember(&self, fingerprint: &Digest, digest: &Digest) {
        self.local.remember(fingerprint, digest)
    }
}

impl crate::facts::FactMemo for TieredStore {
    fn recall_fact(&self, topic: &str, key: &str) -> Option<String> {
        self.local.recall_fact(topic, key)
    }

    fn remember_fact(&self, topic: &str, key: &str, value: &str) {
        self.local.remember_fact(topic, key, value)
    }
}

impl Store for TieredStore {
    fn lookup_action(&self, key: &Digest) -> Result<Option<(ActionRecord, Tier)>, StoreError> {
        if let Some(rec) = self.local.get_action(key)? {
            return Ok(Some((rec, Tier::Local)));
        }
        let Some(rec) = self.remote.get_action(key)? else {
            return Ok(None);
        };
        // Kept locally once its outputs are here too: a local record promises local blobs.
        let mut local_outputs = true;
        for o in rec.outputs.values() {
            local_outputs &= self.local.has_blob(&o.digest)?;
        }
        if local_outputs {
            self.local.put_action(&rec, true)?;
        }
        Ok(Some((rec, Tier::Remote)))
    }

    fn get_run(&self, graph: &str) -> Result<Option<RunRecord>, StoreError> {
        self.local.get_run(graph)
    }

    fn put_run(&self, record: &RunRecord) -> Result<(), StoreError> {
        self.local.put_run(record)
    }

    fn get_stamps(&self, key: &Digest) -> Result<Option<StampRecord>, StoreError> {
        self.local.get_stamps(key)
    }

    fn put_stamps(&self, record: &StampRecord) -> Result<(), StoreError> {
        self.local.put_stamps(record)
    }

    fn lock_key(&self, key: &Digest) -> Result<KeyLock, StoreError> {
        self.local.lock_key(key)
    }

    /// The local copy only (every object read from the bucket is verified as it is read).
    fn verify(&self) -> Result<super::VerifyReport, StoreError> {
        self.local.verify()
    }

    fn stats(&self) -> Result<StoreStats, StoreError> {
        Ok(StoreStats { remote: Some(self.remote.location()), ..self.local.stats()? })
    }

    /// Trims the local copy only; the shared backend is the bucket owner's to expire (for
    /// example with a lifecycle rule), since other machines may still need its entries.
    fn gc(&self, max_bytes: u64) -> Result<GcReport, StoreError> {
        self.local.gc(max_bytes)
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::sync::Mutex;

    use super::*;
    use crate::key::KeyComponents;
    use crate::schema::{ArtifactType, Determinism, NodeSchema};
    use crate::store::{LockMode, OutputRecord};

    /// A shared backend in memory, first writer wins for recorded actions.
    #[derive(Default)]
    struct Memory {
        blobs: Mutex<BTreeMap<Digest, Vec<u8>>>,
        actions: Mutex<BTreeMap<Digest, ActionRecord>>,
    }

    impl SharedStore for std::sync::Arc<Memory> {
        fn location(&self) -> String {
            "memory".into()
        }
        fn get_blob(&self, d: &Digest) -> Result<Option<Vec<u8>>, StoreError> {
            Ok(self.blobs.lock().expect("lock").get(d).cloned())
        }
        fn has_blob(&self, d: &Digest) -> Result<bool, StoreError> {
            Ok(self.blobs.lock().expect("lock").contains_key(d))
        }
        fn put_blob(&self, bytes: &[u8]) -> Result<Digest, StoreError> {
            let d = Digest::of_large(bytes);
            self.blobs.lock().expect("lock").insert(d, bytes.to_vec());
            Ok(d)
        }
        fn get_action(&self, key: &Digest) -> Result<Option<ActionRecord>, StoreError> {
            Ok(self.actions.lock().expect("lock").get(key).cloned())
        }
        fn put_action(&self, r: &ActionRecord, replace: bool) -> Result<ActionRecord, StoreError> {
            let mut actions = self.actions.lock().expect("lock");
            if replace {
                actions.insert(r.key, r.clone());
            }
            Ok(actions.entry(r.key).or_insert_with(|| r.clone()).clone())
        }
    }

    fn record(kind: &str, digest: Digest) -> ActionRecord {
        let comps = KeyComponents::new(&NodeSchema::new(kind, 1, ""), &BTreeMap::new(), BTreeMap::new());
        ActionRecord {
            key: comps.key(),
            components: comps,
            determinism: Determinism::Recorded,
            outputs: BTreeMap::from([("out".into(), OutputRecord { digest, ty: ArtifactType::known("text"), size: 1 })]),
            duration_ms: 0,
            notes: Vec::new(),
        }
    }

    fn tiered(remote: &std::sync::Arc<Memory>) -> (tempfile::TempDir, TieredStore) {
        let dir = tempfile::tempdir().expect("tempdir");
        let local = LocalStore::open(dir.path(), LockMode::Shared).expect("open");
        (dir, TieredStore::new(local, Box::new(remote.clone())))
    }

    #[test]
    fn a_second_machine_reads_through_and_keeps_a_local_copy() {
        let remote = std::sync::Arc::new(Memory::default());
        let (_a_dir, a) = tiered(&remote);
        let d = a.put_blob(b"field").expect("put");
        let rec = record("k", d);
        a.put_action(&rec, false).expect("put action");

        let (_b_dir, b) = tiered(&remote);
        let (found, tier) = b.lookup_action(&rec.key).expect("lookup").expect("hit");
        assert_eq!((found, tier), (rec.clone(), Tier::Remote));
        assert!(!b.local().has_blob(&d).expect("has"), "nothing is fetched before it is read");
        assert_eq!(b.get_blob(&d).expect("get").as_deref(), Some(&b"field"[..]));
        assert!(b.local().has_blob(&d).expect("has"), "a blob read from the remote is kept");
        assert_eq!(b.lookup_action(&rec.key).expect("lookup").map(|(_, t)| t), Some(Tier::Remote));
        assert_eq!(b.lookup_action(&rec.key).expect("lookup").map(|(_, t)| t), Some(Tier::Local), "kept once its blobs are local");
    }

    #[test]
    fn the_first_recorded_reply_stands_for_every_writer() {
        let remote = std::sync::Arc::new(Memory::default());
        let (_a_dir, a) = tiered(&remote);
        let (_b_dir, b) = tiered(&remote);
        let first = record("llm", a.put_blob(b"reply one").expect("put"));
        let mut second = first.clone();
        second.outputs.get_mut("out").expect("out").digest = b.put_blob(b"reply two").expect("put");
        assert_eq!(a.put_action(&first, false).expect("put"), first);
        assert_eq!(b.put_action(&second, false).expect("put"), first, "the later writer adopts the first reply");
        assert_eq!(b.local().get_action(&first.key).expect("get"), Some(first));
    }
}
