//! Sharding a batch: which nodes one worker of `--shard I/N` computes. Pure, like resolution.

use crate::Digest;
use crate::graph::ResolvedGraph;

/// Which nodes one shard of a `--shard I/N` run computes.
///
/// Foreach items are assigned by a hash of their name (the first 8 bytes of BLAKE3 of the group
/// id, modulo N), so an item's shard never changes when other items are added or removed, and
/// every worker agrees without talking to the others. A shard runs its items' nodes and every
/// node they need; nodes outside the foreach that read foreach items (metrics, summaries) are
/// gathered: they run only without `--shard`.
#[derive(Debug, Clone, PartialEq)]
pub struct ShardSelection {
    pub index: usize,
    pub count: usize,
    /// Per node: whether this shard runs it.
    pub runs: Vec<bool>,
    /// Nodes left for the gather run, in graph order.
    pub gathered: Vec<usize>,
    /// Foreach items this shard owns.
    pub items: Vec<String>,
}

/// The shard (0-based) that owns a foreach item.
pub fn shard_of(group: &str, count: usize) -> usize {
    let d = Digest::of(group.as_bytes());
    let mut first = [0u8; 8];
    first.copy_from_slice(&d.0[..8]);
    (u64::from_le_bytes(first) % count.max(1) as u64) as usize
}

impl ResolvedGraph {
    /// The nodes shard `index` of `count` runs; `None` when the graph has no foreach items.
    pub fn shard(&self, index: usize, count: usize) -> Option<ShardSelection> {
        let n = self.nodes.len();
        let mut items: Vec<String> = Vec::new();
        for g in self.nodes.iter().filter_map(|n| n.group.as_ref()) {
            if !items.contains(g) {
                items.push(g.clone());
            }
        }
        if items.is_empty() {
            return None;
        }
        // Nodes that (transitively) read some foreach item's output.
        let mut reads_items = vec![false; n];
        for &i in &self.order {
            let node = &self.nodes[i];
            reads_items[i] = node.group.is_some() || node.inputs.values().flatten().any(|r| reads_items[r.node]);
        }
        let mut runs = vec![false; n];
        let mut stack: Vec<usize> = (0..n).filter(|&i| self.nodes[i].group.as_ref().is_some_and(|g| shard_of(g, count) == index)).collect();
        while let Some(i) = stack.pop() {
            if !runs[i] {
                runs[i] = true;
                stack.extend(self.nodes[i].inputs.values().flatten().map(|r| r.node));
            }
        }
        // Shared nodes no item needs (a model shown by itself, say) run in shard 0 only.
        for i in 0..n {
            if !reads_items[i] && index == 0 {
                runs[i] = true;
            }
        }
        let gathered = self.order.iter().copied().filter(|&i| self.nodes[i].group.is_none() && reads_items[i] && !runs[i]).collect();
        items.retain(|g| shard_of(g, count) == index);
        Some(ShardSelection { index, count, runs, gathered, items })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifty_items_fill_every_one_of_four_shards() {
        // Stability when items are added needs no test: `shard_of` reads only the item's id and N.
        let shards: Vec<usize> = (0..50).map(|i| shard_of(&format!("scenes/obj{i}"), 4)).collect();
        for s in 0..4 {
            assert!(shards.contains(&s), "50 items fill every one of 4 shards: {shards:?}");
        }
    }
}
