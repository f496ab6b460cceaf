//! The one rule for reusing a recorded result, which the planner (`graph plan`'s "cached"), the
//! executor's dispatch (`graph run`'s hit) and a worker's second look under the key's lock all
//! apply, so the plan never promises a hit the run misses and no node ever starts from a record
//! that fails it: the record names every output the kind declares, and every blob it names is in
//! the store. A record that fails it is replaced by the next run's, even for recorded kinds.

use std::collections::BTreeMap;

use crate::schema::NodeSchema;
use crate::store::{OutputRecord, Store, StoreError};

/// Whether a record's outputs can stand for a run of a node of `schema`.
pub fn complete_and_present(store: &dyn Store, schema: &NodeSchema, outputs: &BTreeMap<String, OutputRecord>) -> Result<bool, StoreError> {
    if !schema.outputs.iter().all(|o| outputs.contains_key(&o.name)) {
        return Ok(false);
    }
    for o in outputs.values() {
        if !store.has_blob(&o.digest)? {
            return Ok(false);
        }
    }
    Ok(true)
}
