//! One module per sub-command.

pub mod check;
pub mod log;
/// The figures (the launch library's, which writes them into run folders).
pub use etcosim_launch::plots;
pub mod replay;
pub mod report;
pub mod reproduce;
pub mod role;
pub mod run;
pub mod scenarios;
pub mod sim;
pub mod soak;
pub mod sweep;
/// `etcosim top` (its own crate, so ratatui is a dependency of the live view only).
pub use etcosim_top as top;
