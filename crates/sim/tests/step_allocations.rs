//! `Sim::step` on the exact bore allocates nothing once warmed up: the contact generator and
//! solver (`contact_solver.rs`) reuse their buffers, and rapier's pipeline is not run for it.
//! Counted with a global allocator in this test binary (one test, so nothing else allocates
//! concurrently).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Vector3;
use peghole_sim::{Sim, SimConfig};
use peghole_spatial::Twist;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn exact_bore_step_does_not_allocate_in_two_point_contact() {
    // The bench scene (benches/step.rs): tilted 1.5°, 30 µm off, passive wrist at the tip.
    let c = SimConfig::reference_insertion();
    let mut sim = Sim::new(&c, 1).expect("the bench scene is valid");
    let down = Twist::new(Vector3::new(0.0, 0.0, -0.005), Vector3::zeros());
    // Warm-up: down to ℓ ≈ 8 mm, two-point contact from ℓ ≈ 4 mm; the buffers grow to the
    // largest contact set.
    for _ in 0..2000 {
        sim.step(&down);
    }
    assert!(
        sim.diagnostics().contact_count >= 2,
        "in contact after warm-up"
    );
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut in_contact = 0;
    for _ in 0..1000 {
        sim.step(&down);
        // `diagnostics` is read each step by every controller loop: it must not allocate either.
        in_contact += usize::from(sim.diagnostics().contact_count >= 2);
    }
    let allocations = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert_eq!(in_contact, 1000, "two-point contact throughout");
    assert_eq!(allocations, 0, "allocations over 1000 steps in contact");
}
