//! # sinew-hardware
//!
//! Tendon hardware for a live run (`sinew run`):
//!
//! - [`config`]: the `[hardware]` TOML section (bus, one motor per tendon,
//!   safety settings) with `file:line:column` errors;
//! - [`driver`]: the [`TendonDriver`](driver::TendonDriver) port, bus errors,
//!   the X-series control table;
//! - [`dxl`]: the Dynamixel Protocol 2.0 adapter (crate `dynamixel2`);
//! - [`virtual_chain`]: virtual Protocol 2.0 servos on a pseudo-terminal,
//!   with a motor model and injectable faults (`--hardware sim`);
//! - [`sink`]: the closed loop's `CommandSink` on a driver (configuration ↔
//!   tendon lengths ↔ motor angles);
//! - [`safety`]: the supervisor that keeps every command inside the limits.
//!
//! Units: m, rad, s; motor angles are shaft angles (4096 ticks per turn,
//! tick 0 = 0 rad). Depends on `sinew-core`, `sinew-models`, `sinew-io`;
//! nothing here runs the closed loop (`sinew-sim`).
#![warn(missing_docs)]
// `!(x > 0.0)` is how validation rejects NaN together with the bad range.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod config;
pub mod driver;
pub mod dxl;
pub mod safety;
pub mod sink;
pub mod virtual_chain;

pub use config::HardwareConfig;
pub use driver::{BusError, BusFault, TendonDriver};
