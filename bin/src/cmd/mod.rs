//! One module per subcommand.
pub mod model;
pub mod detect;
pub mod sim_study;
