//! Arbitrary bytes through `volley::robustness::check_obj`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(v) = volley::robustness::check_obj(data) {
        panic!("{v}");
    }
});
