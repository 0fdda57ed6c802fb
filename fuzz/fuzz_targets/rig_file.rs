#![no_main]
//! cargo fuzz target: see `hips_fuzz::rig_file`.

libfuzzer_sys::fuzz_target!(|data: &[u8]| hips_fuzz::rig_file(data));
