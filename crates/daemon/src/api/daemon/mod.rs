//! # The daemon's core, free of gRPC
//!
//! The runs it knows (from the journal at start-up and new ones), starting, steering and
//! resuming them, results and exports. The gRPC service ([`crate::api::service`]) is a thin
//! layer over this, and so is the console's gRPC-Web; both see the same [`Daemon`].
//!
//! | file | job |
//! |---|---|
//! | `registry.rs` | the [`Daemon`]: its runs (loaded from the journal, adopted, live), the bench, shutdown |
//! | `plans.rs` | plans as clients write them, and temperature sweeps |
//! | `start.rs` | StartRun: the request checked, the run created and its engine spawned |
//! | `steer.rs` | answering prompts, pause, abort, resume |
//! | `listing.rs` | ListRuns, GetUnitHistory, GetRun |
//! | `results.rs` | results, approvals, re-solves, exports |
//! | `lab.rs` | the lab's page of benches: this bench reported to the lab database, every bench read back |

mod lab;
mod listing;
mod plans;
mod registry;
mod results;
mod start;
mod steer;

pub use lab::{report_to_lab_periodically, LAB_REPORT_EVERY};
pub use listing::{DEFAULT_PAGE_SIZE, MAX_CHECKS, MAX_HISTORY, MAX_PAGE_SIZE};
pub use plans::{check_plan, parse_plan};
pub use registry::{Daemon, PlanDefaults};
