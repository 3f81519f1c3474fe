//! The tick's own work allocates nothing in steady state: a counting allocator over
//! 1,000 ticks of a crowd (500 two-robot clusters, ground truth, the avoidance law),
//! counting only while the plugin's systems run: from the tick's first phase to the
//! forces going into Rapier's bodies, and from the guard to the end of the record. What
//! Rapier's step and bevy_rapier's sync allocate (Rapier's change list, handed to each
//! step and grown again from empty; its solver's islands) is Rapier's, as in a raw
//! rapier2d loop, and is not counted. The controller's updates (2 Hz here) still allocate;
//! the ticks between them must not.
#![cfg(feature = "sim")]

#[path = "../benches/support/crowd.rs"]
mod crowd;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use bevy::prelude::*;
use bevy_rapier2d::prelude::PhysicsSet;
use clusterspace::chassis::ChassisSystems;
use clusterspace::control::ControllerClock;
use clusterspace::metrics::RunSeries;
use clusterspace::scene::SensingSpec;
use clusterspace::sim::TickSystems;

/// The system allocator, counting the allocations made while [`COUNTING`] is set.
struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

impl Counting {
    fn count() {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
    }
}

// SAFETY: every call goes to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        Self::count();
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        Self::count();
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        Self::count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn resume() {
    COUNTING.store(true, Ordering::Relaxed);
}

fn pause() {
    COUNTING.store(false, Ordering::Relaxed);
}

/// Every cluster's controller updates so far.
fn controller_updates(world: &mut World) -> u64 {
    let mut clocks = world.query::<&ControllerClock>();
    clocks.iter(world).map(|clock| clock.updates).sum()
}

#[test]
fn a_crowds_ticks_between_controller_updates_allocate_nothing_in_the_plugins_systems() {
    let mut sim = crowd::crowd(500, &SensingSpec::default());
    // A series being recorded grows by design; a run that keeps none stays flat.
    sim.world_mut().resource_mut::<RunSeries>().recording = false;
    sim.app_mut().add_systems(
        FixedUpdate,
        (
            resume.before(TickSystems::Faults),
            pause
                .after(ChassisSystems::GroundForces)
                .before(ChassisSystems::IntoBodies),
            resume
                .after(PhysicsSet::Writeback)
                .before(TickSystems::Guard),
            pause.after(TickSystems::Record),
        ),
    );
    // Into steady state: every buffer at its working size.
    sim.step(240);
    let mut quiet_ticks = 0;
    let mut allocating = Vec::new();
    for tick in 0..1000 {
        let updates = controller_updates(sim.world_mut());
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        sim.step(1);
        let allocations = ALLOCATIONS.load(Ordering::Relaxed) - before;
        if controller_updates(sim.world_mut()) == updates {
            quiet_ticks += 1;
            if allocations > 0 {
                allocating.push((tick, allocations));
            }
        }
    }
    assert!(quiet_ticks > 900, "{quiet_ticks} ticks without an update");
    assert!(
        allocating.is_empty(),
        "ticks without a controller update that allocated (tick, allocations): {allocating:?}"
    );
}
