//! Steady-state inference allocates nothing: a counting global allocator watches repeated calls.

use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use diverlink::recognisers::runtime::{Isa, LstmRunner, MlpRunner, SttrRunner};
use diverlink::recognisers::weights::Weights;
use diverlink::recognisers::{
    FrameClassifier, LstmConfig, MlpConfig, SequenceClassifier, SttrPreset, seeded_init,
};
use rand::SeedableRng;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: AllocLayout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: AllocLayout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: AllocLayout, new: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn weights(params: &[(String, Vec<usize>)]) -> Weights {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let map = seeded_init(params, &mut rng, &candle_core::Device::Cpu).unwrap();
    Weights::from_candle(std::path::Path::new("mem"), map.iter()).unwrap()
}

fn allocations(mut f: impl FnMut()) -> usize {
    f(); // warm-up: one-time initialisation (CPU feature detection) may allocate
    let before = ALLOCS.load(Ordering::SeqCst);
    for _ in 0..20 {
        f();
    }
    ALLOCS.load(Ordering::SeqCst) - before
}

#[test]
fn no_allocation_per_call() {
    // One test function: the counter is global, so parallel tests would see each other's allocations.
    // Every instruction-set path this CPU runs.
    for isa in Isa::available() {
        for preset in SttrPreset::ALL {
            let cfg = preset.config(225, 60, 12);
            let mut m = SttrRunner::new(&cfg, &weights(&cfg.params()))
                .unwrap()
                .with_isa(isa);
            let (x, mut out) = (vec![0.1f32; 60 * 225], vec![0f32; 12]);
            assert_eq!(
                allocations(|| m.logits_into(&x, &mut out).unwrap()),
                0,
                "{} on {}",
                preset.name(),
                isa.name()
            );
        }
        let cfg = MlpConfig::standard(225, 12);
        let mut m = MlpRunner::new(&cfg, &weights(&cfg.params()))
            .unwrap()
            .with_isa(isa);
        let (x, mut out) = (vec![0.1f32; 225], vec![0f32; 12]);
        assert_eq!(allocations(|| m.logits_into(&x, &mut out).unwrap()), 0, "MLP");
        let cfg = LstmConfig::standard(225, 60, 12);
        let mut m = LstmRunner::new(&cfg, &weights(&cfg.params()))
            .unwrap()
            .with_isa(isa);
        let (x, mut out) = (vec![0.1f32; 60 * 225], vec![0f32; 12]);
        assert_eq!(allocations(|| m.logits_into(&x, &mut out).unwrap()), 0, "LSTM");
    }
}
