//! One module per sub-command.

pub mod check;
pub mod plots;
pub mod report;
pub mod reproduce;
pub mod role;
pub mod run;
pub mod scenarios;
pub mod sim;
pub mod soak;
