//! Every wire format of selfplan, whatever carries it: the [`PlanHeader`] in front of a plan's
//! module ids and the checks every received plan passes (`plan`), the fixed-size iceoryx2
//! messages of one host (`messages`), and the envelopes between hosts (`envelope`). Pure types
//! and codecs; the transports that carry them are `crate::services` (iceoryx2, feature `ipc`)
//! and the coordinator's host links (Zenoh).

pub mod envelope;
pub mod messages;
pub mod plan;

pub use messages::{Control, ControlKind, EvalResult, Report, ReportKind, result_is_for};
pub use plan::{
    MessageKind, PROTOCOL_VERSION, PlanHeader, PlanRules, Refusal, check_plan, decode_stop,
    encode_stop, plan_hash, plan_hash_ids, wire_evaluation,
};
