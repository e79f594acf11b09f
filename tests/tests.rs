//! Integration tests that launch the real `etcosim` binary and its three
//! processes. Every test uses its own run id and temporary folder, cleans up
//! after itself even when it fails (see [`util::Run`]), and can run in
//! parallel with the others.

mod util;

mod breakdown;
mod cli;
mod defaults;
mod faults;
mod fleet;
mod impair;
mod leftovers;
mod lockstep;
mod netns;
mod predictive;
mod realtime;
mod record;
mod report_keys;
mod soak;
mod top;
mod zenoh;
