//! Dispatch under resource classes: how many nodes of each class (cpu, gpu, network) may run at
//! once, and which class each running node was admitted under.

use std::collections::BTreeMap;

use crate::schema::Resource;

pub(super) struct Slots {
    limits: BTreeMap<Resource, usize>,
    running: BTreeMap<Resource, usize>,
    /// The class each running node holds (asked of its kind once, at admission).
    held: Vec<Option<Resource>>,
}

impl Slots {
    /// Every class gets at least one slot, so a graph of only gpu nodes still runs.
    pub(super) fn new(nodes: usize, cpu: usize, gpu: usize, network: usize) -> Self {
        let limits = BTreeMap::from([(Resource::Cpu, cpu.max(1)), (Resource::Gpu, gpu.max(1)), (Resource::Network, network.max(1))]);
        Self { limits, running: BTreeMap::new(), held: vec![None; nodes] }
    }

    /// The classes and their sizes, for spawning one worker per slot.
    pub(super) fn limits(&self) -> &BTreeMap<Resource, usize> {
        &self.limits
    }

    /// Takes a slot of `class` for `node`, if one is free.
    pub(super) fn admit(&mut self, node: usize, class: Resource) -> bool {
        let running = self.running.entry(class).or_default();
        if *running >= self.limits.get(&class).copied().unwrap_or(1) {
            return false;
        }
        *running += 1;
        self.held[node] = Some(class);
        true
    }

    /// Gives back `node`'s slot, if it holds one.
    pub(super) fn release(&mut self, node: usize) {
        if let Some(class) = self.held[node].take()
            && let Some(running) = self.running.get_mut(&class)
        {
            *running = running.saturating_sub(1);
        }
    }

    pub(super) fn idle(&self) -> bool {
        self.running.values().all(|&c| c == 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_class_admits_up_to_its_limit_and_classes_do_not_share() {
        let mut s = Slots::new(6, 2, 1, 0);
        assert!(s.admit(0, Resource::Cpu) && s.admit(1, Resource::Cpu));
        assert!(!s.admit(2, Resource::Cpu), "two cpu slots");
        assert!(s.admit(3, Resource::Gpu), "a gpu node runs beside full cpu slots");
        assert!(!s.admit(4, Resource::Gpu), "one gpu slot");
        assert!(s.admit(5, Resource::Network), "a limit of 0 still gives one slot");
        s.release(0);
        assert!(s.admit(2, Resource::Cpu), "a released slot is taken again");
        assert!(!s.idle());
        for n in [1, 2, 3, 5] {
            s.release(n);
        }
        assert!(s.idle());
        s.release(3);
        assert!(s.idle(), "releasing twice gives back nothing more");
        assert!(s.admit(3, Resource::Gpu) && !s.admit(4, Resource::Gpu), "and frees no phantom slot");
    }
}
