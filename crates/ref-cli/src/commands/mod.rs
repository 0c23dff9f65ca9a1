//! One module per subcommand.
pub mod scene;
