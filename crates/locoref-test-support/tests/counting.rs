//! The counting allocator sees the allocations of the measured code, and only those.

use locoref_test_support::alloc::{allocations, counted, thread_allocations};

locoref_test_support::counting_allocator!();

#[test]
fn counts_allocations_reallocations_and_deallocations() {
    let (v, n) = counted(|| std::hint::black_box(vec![1u8; 16]));
    assert_eq!(n, 1, "one allocation");
    let (_, n) = counted(|| drop(v));
    assert_eq!(n, 1, "one deallocation");
    let mut v: Vec<u8> = Vec::with_capacity(1);
    let (before, all_before) = (thread_allocations(), allocations());
    v.extend_from_slice(&[0; 64]); // grows by realloc
    assert_eq!(thread_allocations() - before, 1);
    assert!(allocations() > all_before);
    let (_, n) = counted(|| std::hint::black_box(1.0f64).sqrt());
    assert_eq!(n, 0, "arithmetic does not allocate");
}
