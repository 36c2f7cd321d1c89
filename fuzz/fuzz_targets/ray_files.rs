//! Arbitrary bytes through `volley::robustness::check_ray_files`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(v) = volley::robustness::check_ray_files(data) {
        panic!("{v}");
    }
});
