//! The device context: an adapter is found (no adapter is a failure) and described.

use psac::gpu::{dispatch_size, AdapterChoice, WORKGROUP_SIZE};

#[test]
fn an_adapter_is_found_and_described() {
    let c = kernels_tests::ctx();
    assert!(!c.summary.name.is_empty());
    assert!(
        ["Vulkan", "Metal", "Dx12", "Gl"].contains(&c.summary.backend.as_str()),
        "{}",
        c.summary.backend
    );
    // lavapipe's binding limit is 128 MiB; a real GPU's is at least that.
    assert!(c.max_binding() >= 128 << 20, "{}", c.max_binding());
}

#[test]
fn adapter_choice_parses() {
    assert_eq!(AdapterChoice::parse("auto"), AdapterChoice::Auto);
    assert_eq!(AdapterChoice::parse("GPU"), AdapterChoice::Gpu);
    assert_eq!(AdapterChoice::parse("software"), AdapterChoice::Software);
    assert_eq!(
        AdapterChoice::parse("llvmpipe"),
        AdapterChoice::Named("llvmpipe".into())
    );
}

#[test]
fn a_name_that_matches_nothing_is_a_clear_error() {
    let e = psac::gpu::GpuContext::new(&AdapterChoice::Named("no-such-adapter-xyz".into()))
        .err()
        .unwrap();
    let m = e.to_string();
    assert!(
        m.contains("no-such-adapter-xyz") && m.contains("available"),
        "{m}"
    );
}

#[test]
fn dispatch_covers_every_item() {
    for n in [
        1u32,
        63,
        64,
        65,
        100_003,
        65_535 * 64,
        65_535 * 64 + 1,
        50_000_000,
    ] {
        let (x, y) = dispatch_size(n);
        assert!(x <= 65_535 && y <= 65_535);
        assert!(
            x as u64 * y as u64 * WORKGROUP_SIZE as u64 >= n as u64,
            "n = {n}"
        );
    }
}
