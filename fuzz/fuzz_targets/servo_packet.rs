#![no_main]
//! cargo fuzz target: see `hips_fuzz::servo_packet`.

libfuzzer_sys::fuzz_target!(|data: &[u8]| hips_fuzz::servo_packet(data));
