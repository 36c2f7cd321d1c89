//! Arbitrary bytes through `volley::robustness::check_build_and_trace`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(v) = volley::robustness::check_build_and_trace(data) {
        panic!("{v}");
    }
});
