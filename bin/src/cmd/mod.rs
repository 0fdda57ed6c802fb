//! One module per subcommand.
pub mod demo;
pub mod detect;
pub mod model;
pub mod sim_study;
