//! What one plugin call may hold and how long it may wait.
//!
//! wasmtime's `StoreLimits` caps each linear memory on its own, and a component may hold several
//! (multi-memory is on) and tables whose elements cost the host a pointer each: per-memory caps
//! let a guest commit tens of GiB. [`CallLimits`] keeps one budget for the whole store instead:
//! every byte of every memory and every table element counts against it.
//!
//! Blocking WASI calls run in the host, where neither fuel nor epochs are checked: a guest that
//! subscribes to the monotonic clock and blocks would hang its node however little fuel it had.
//! [`link_capped_clock`] replaces the clock's two subscriptions: under the frozen clock of a pure
//! plugin a sleep ends at once (no time passes), and a provider may sleep only within its
//! deadline (asking for more stops the call there, as the deadline would).

use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use wasmtime::component::Linker;
use wasmtime::{ResourceLimiter, StoreContextMut};
use wasmtime_wasi::WasiView;
use wasmtime_wasi::clocks::WasiClocksView;
use wasmtime_wasi::p2::bindings::clocks::monotonic_clock::Host as MonotonicClock;

/// What a table element costs against the budget, in bytes (wasmtime stores a pointer or two).
const TABLE_ELEMENT_BYTES: usize = 16;

/// The WASI interface whose subscriptions are replaced (the version wasmtime-wasi links; the
/// linker matches guests' older 0.2 imports to it by semver).
const MONOTONIC_CLOCK: &str = "wasi:clocks/monotonic-clock@0.2.12";

/// A guest asked for more memory than its call's budget: the call stops with
/// [`crate::Stop::Memory`].
#[derive(Debug, thiserror::Error)]
#[error("the plugin asked for {asked} bytes in all, over its budget of {budget}")]
pub(crate) struct OverBudget {
    pub asked: usize,
    pub budget: usize,
}

/// A provider asked to sleep past its deadline: the call stops with [`crate::Stop::Deadline`].
#[derive(Debug, thiserror::Error)]
#[error("the plugin asked to sleep past its deadline")]
pub(crate) struct PastDeadline;

/// One budget for every memory and table of a store, and counts of each.
#[derive(Debug)]
pub(crate) struct CallLimits {
    budget: usize,
    used: usize,
}

impl CallLimits {
    pub(crate) fn new(budget: usize) -> Self {
        Self { budget, used: 0 }
    }

    fn take(&mut self, bytes: usize) -> wasmtime::Result<bool> {
        match self.used.checked_add(bytes) {
            Some(total) if total <= self.budget => {
                self.used = total;
                Ok(true)
            }
            _ => Err(wasmtime::Error::new(OverBudget { asked: self.used.saturating_add(bytes), budget: self.budget })),
        }
    }
}

impl ResourceLimiter for CallLimits {
    fn memory_growing(&mut self, current: usize, desired: usize, maximum: Option<usize>) -> wasmtime::Result<bool> {
        // Past the memory's own maximum the guest sees memory.grow fail, as the spec says.
        if maximum.is_some_and(|m| desired > m) {
            return Ok(false);
        }
        self.take(desired.saturating_sub(current))
    }

    fn memory_grow_failed(&mut self, error: wasmtime::Error) -> wasmtime::Result<()> {
        Err(error.context("forcing trap when growing memory failed in the host"))
    }

    fn table_growing(&mut self, current: usize, desired: usize, maximum: Option<usize>) -> wasmtime::Result<bool> {
        if maximum.is_some_and(|m| desired > m) {
            return Ok(false);
        }
        self.take(desired.saturating_sub(current).saturating_mul(TABLE_ELEMENT_BYTES))
    }

    fn instances(&self) -> usize {
        16
    }

    fn tables(&self) -> usize {
        16
    }

    fn memories(&self) -> usize {
        4
    }
}

/// Plugin calls that may hold a store at once in one process: with [`crate::DEFAULT_MEMORY`]
/// each, what all plugins together can hold is bounded too (a wide `--jobs` or many scenes
/// waits for a free slot rather than multiplying the budget).
pub const MAX_RUNNING: usize = 8;

/// A counting semaphore over running calls.
#[derive(Debug, Default)]
pub(crate) struct Running {
    count: Mutex<usize>,
    freed: Condvar,
}

/// One running call's slot, given back when the call's store is dropped.
pub(crate) struct Slot<'a>(&'a Running);

impl Running {
    /// Waits for a free slot (a poisoned lock still counts: a panicking caller freed its slot).
    pub(crate) fn acquire(&self) -> Slot<'_> {
        let mut n = self.count.lock().unwrap_or_else(|p| p.into_inner());
        while *n >= MAX_RUNNING {
            n = self.freed.wait(n).unwrap_or_else(|p| p.into_inner());
        }
        *n += 1;
        Slot(self)
    }
}

impl Drop for Slot<'_> {
    fn drop(&mut self) {
        let mut n = self.0.count.lock().unwrap_or_else(|p| p.into_inner());
        *n -= 1;
        self.0.freed.notify_one();
    }
}

/// Replaces the monotonic clock's `subscribe-duration` and `subscribe-instant` (after
/// `add_to_linker_sync`): `deadline` picks, from the store, when the call must end (`None`:
/// a pure plugin, whose clock is frozen).
pub(crate) fn link_capped_clock<T: WasiView + 'static>(
    linker: &mut Linker<T>,
    deadline: fn(&T) -> Option<Instant>,
) -> wasmtime::Result<()> {
    linker.allow_shadowing(true);
    let mut clock = linker.instance(MONOTONIC_CLOCK)?;
    clock.func_wrap("subscribe-duration", move |mut cx: StoreContextMut<'_, T>, (nanos,): (u64,)| {
        let allowed = allowed_sleep(deadline(cx.data()), Duration::from_nanos(nanos))?;
        Ok((cx.data_mut().clocks().subscribe_duration(allowed.as_nanos() as u64)?,))
    })?;
    clock.func_wrap("subscribe-instant", move |mut cx: StoreContextMut<'_, T>, (when,): (u64,)| {
        let now = cx.data_mut().clocks().now()?;
        let allowed = allowed_sleep(deadline(cx.data()), Duration::from_nanos(when.saturating_sub(now)))?;
        Ok((cx.data_mut().clocks().subscribe_duration(allowed.as_nanos() as u64)?,))
    })?;
    linker.allow_shadowing(false);
    Ok(())
}

/// How long a subscription may really wait.
fn allowed_sleep(deadline: Option<Instant>, asked: Duration) -> Result<Duration, PastDeadline> {
    match deadline {
        None => Ok(Duration::ZERO),
        Some(end) if asked <= end.saturating_duration_since(Instant::now()) => Ok(asked),
        Some(_) => Err(PastDeadline),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasmtime::{Config, Engine, Module, Store};

    fn instantiate(wat: &str) -> wasmtime::Result<()> {
        let engine = Engine::new(&Config::new())?;
        let module = Module::new(&engine, wat::parse_str(wat)?)?;
        let mut store = Store::new(&engine, CallLimits::new(64 << 20));
        store.limiter(|l| l);
        wasmtime::Instance::new(&mut store, &module, &[])?;
        Ok(())
    }

    fn over_budget(r: wasmtime::Result<()>) -> bool {
        matches!(r, Err(e) if e.downcast_ref::<OverBudget>().is_some())
    }

    #[test]
    fn memories_count_against_one_budget() {
        // 600 pages are 37.5 MiB: one fits in 64 MiB, two do not, though each would pass a
        // per-memory cap.
        assert!(instantiate("(module (memory 600))").is_ok());
        assert!(over_budget(instantiate("(module (memory 600) (memory 600))")));
    }

    #[test]
    fn table_elements_count_too() {
        assert!(instantiate("(module (table 1000 funcref))").is_ok());
        assert!(over_budget(instantiate("(module (table 5000000 funcref))")));
        assert!(over_budget(instantiate("(module (memory 600) (table 2000000 funcref))")));
    }

    #[test]
    fn growing_past_the_budget_traps_and_past_a_maximum_fails_softly() {
        let engine = Engine::new(&Config::new()).expect("engine");
        let wat = r#"(module (memory 1 2000)
            (func (export "grow") (param i32) (result i32) (memory.grow (local.get 0))))"#;
        let module = Module::new(&engine, wat::parse_str(wat).expect("wat")).expect("module");
        let mut store = Store::new(&engine, CallLimits::new(64 << 20));
        store.limiter(|l| l);
        let instance = wasmtime::Instance::new(&mut store, &module, &[]).expect("instance");
        let grow = instance.get_typed_func::<i32, i32>(&mut store, "grow").expect("grow");
        assert_eq!(grow.call(&mut store, 500).expect("within budget"), 1);
        // Past the memory's own maximum (2000 pages): -1, as the spec says; nothing counted.
        assert_eq!(grow.call(&mut store, 1600).expect("soft failure"), -1);
        let e = grow.call(&mut store, 700).expect_err("over 1024 pages in all");
        assert!(e.downcast_ref::<OverBudget>().is_some(), "{e:#}");
    }

    #[test]
    fn no_more_than_max_running_calls_hold_a_store_at_once() {
        static RUNNING: std::sync::OnceLock<Running> = std::sync::OnceLock::new();
        let running = RUNNING.get_or_init(Running::default);
        let held: Vec<Slot<'_>> = (0..MAX_RUNNING).map(|_| running.acquire()).collect();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _slot = running.acquire();
            tx.send(()).expect("sends");
        });
        assert!(rx.recv_timeout(Duration::from_millis(200)).is_err(), "a call past the bound waits");
        drop(held);
        rx.recv_timeout(Duration::from_secs(10)).expect("it runs once a slot is free");
    }

    #[test]
    fn a_pure_plugin_never_waits_and_a_provider_waits_only_within_its_deadline() {
        assert_eq!(allowed_sleep(None, Duration::from_secs(3600)).ok(), Some(Duration::ZERO));
        let end = Instant::now() + Duration::from_secs(30);
        assert_eq!(allowed_sleep(Some(end), Duration::from_millis(5)).ok(), Some(Duration::from_millis(5)));
        assert!(allowed_sleep(Some(end), Duration::from_secs(3600)).is_err());
    }
}
