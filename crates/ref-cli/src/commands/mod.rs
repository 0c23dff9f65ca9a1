//! One module per subcommand.
pub mod bench;
pub mod conditions;
pub mod eval;
pub mod extract;
pub mod methods;
pub mod publish;
pub mod render;
pub mod scene;
pub mod shell;
#[cfg(feature = "train")]
pub mod train;
// Compiled in every build, so its test also runs where training is built in.
#[cfg_attr(feature = "train", allow(dead_code))]
pub mod train_missing;
#[cfg(not(feature = "train"))]
pub use train_missing as train;
pub mod traj;
