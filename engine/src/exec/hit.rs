//! Whether a ready node's result can be reused without running it: an action record for its key
//! (pure and recorded kinds), or, for volatile readers and sinks, the files it touched last time
//! on this machine, all unchanged.

use std::collections::BTreeMap;

use crate::Digest;
use crate::files::FileStamp;
use crate::key;
use crate::reuse::complete_and_present;
use crate::schema::{Determinism, NodeSchema};
use crate::store::{OutputRecord, Store, StoreError, Tier};
use crate::value::Value;

/// A reusable result.
pub(super) struct Hit {
    pub outputs: BTreeMap<String, OutputRecord>,
    pub notes: Vec<String>,
    pub tier: Tier,
    pub reason: String,
}

/// What the scheduler knows about a ready node when it asks.
pub(super) struct Ask<'a> {
    pub schema: &'a NodeSchema,
    pub params: &'a BTreeMap<String, Value>,
    pub key: Digest,
    /// `--refresh`, or its output was lost: run it.
    pub forced: bool,
    /// Looked up already this run (it waited for a slot) and missed.
    pub looked_up: bool,
    /// `--rehash`: do not trust file fingerprints.
    pub rehash: bool,
}

pub(super) fn reusable(store: &dyn Store, ask: &Ask<'_>) -> Result<Option<Hit>, StoreError> {
    if ask.forced || ask.looked_up {
        return Ok(None);
    }
    match ask.schema.determinism {
        Determinism::Pure | Determinism::Recorded => {
            let Some((rec, tier)) = store.lookup_action(&ask.key)? else {
                return Ok(None);
            };
            if !complete_and_present(store, ask.schema, &rec.outputs)? {
                return Ok(None);
            }
            let reason = if tier == Tier::Remote { "key unchanged; cached (remote)" } else { "key unchanged" };
            Ok(Some(Hit { outputs: rec.outputs, notes: rec.notes, tier, reason: reason.into() }))
        }
        Determinism::Volatile | Determinism::Sink => {
            if ask.rehash {
                return Ok(None);
            }
            let Some(rec) = store.get_stamps(&key::stamp_key(&ask.key, ask.schema, ask.params))? else {
                return Ok(None);
            };
            if !rec.files.iter().all(FileStamp::unchanged) || !complete_and_present(store, ask.schema, &rec.outputs)? {
                return Ok(None);
            }
            let n = rec.files.len();
            let files = if n == 1 { "file".to_string() } else { format!("{n} files") };
            let reason = if ask.schema.determinism == Determinism::Sink {
                format!("key unchanged and the {files} it wrote are as it left them")
            } else {
                format!("the {files} it read are unchanged (size, modification time, inode)")
            };
            Ok(Some(Hit { outputs: rec.outputs, notes: rec.notes, tier: Tier::Local, reason }))
        }
    }
}
