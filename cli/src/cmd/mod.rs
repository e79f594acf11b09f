//! One module per sub-command.

pub mod check;
pub mod plots;
pub mod reproduce;
pub mod scenarios;
pub mod sim;
