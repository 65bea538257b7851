//! What clients see of a run ([`RunView`]): its journalled metadata, progress, the open prompt
//! and this session's pace.

use std::time::Instant;

use trical_journal::RunMeta;
use trical_proto::v1 as pb;
use trical_solver::Stop;

/// What clients see of a run.
#[derive(Debug, Clone)]
pub struct RunView {
    /// The journalled metadata (state, unit, plan, ...).
    pub meta: RunMeta,
    /// Stops recorded.
    pub stops_done: usize,
    /// The stop being taken, when any.
    pub current: Option<Stop>,
    /// The open prompt, when awaiting the operator.
    pub prompt: Option<pb::Prompt>,
    /// When this engine session started and how many stops were recorded then.
    pub session: Option<(Instant, usize)>,
    /// What this session has measured of its pace (for the ETA, see [`crate::run::eta`]).
    pub pace: crate::run::eta::Pace,
}
