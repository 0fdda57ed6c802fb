//! The library side of the `hips` command: the parts that take outside input and are worth
//! testing (and fuzzing) on their own. The command itself is `main.rs`.

pub mod record;
pub mod rig;
