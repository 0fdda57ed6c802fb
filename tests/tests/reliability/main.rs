//! Reliability tests across the crates (issue #8, `docs/reliability.md`), in one test binary:
//! * `soak`: many On-Line HIPS moves in a row on the mock rig with seeded random faults;
//! * `docs`: every test that `docs/reliability.md` names exists in the source tree;
//! * `fuzz_corpus`: the cargo-fuzz targets' bodies over the committed corpus, on stable.

mod docs;
mod fuzz_corpus;
mod soak;
