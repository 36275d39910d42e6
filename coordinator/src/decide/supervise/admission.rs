//! [`Admission`]: the rules a bridge admits messages from other hosts by: who owns which
//! island, and every plan checked.

use crate::formats::runfile::HostMap;
use selfplan_proto::wire::envelope::Body;
use selfplan_proto::{MessageKind, PlanHeader, PlanRules, check_plan};

/// Which side of a run a host's bridge is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Coordinator,
    Agent,
}

/// Why a message from another host was refused: what it was, a short reason, the detail.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused {
    pub what: &'static str,
    pub reason: &'static str,
    pub detail: String,
}

/// The rules a bridge admits messages from other hosts by.
#[derive(Debug, Clone)]
pub struct Admission {
    pub map: HostMap,
    /// This host.
    pub me: u32,
    pub side: Side,
    /// What a plan from the network must satisfy.
    pub rules: PlanRules,
}

impl Admission {
    /// Island `island` must be run by host `host`: the one host-ownership check.
    fn owned(&self, island: u32, host: u32, what: &'static str) -> Result<(), Refused> {
        if self.map.owner(island) == Some(host) {
            return Ok(());
        }
        let (reason, detail) = if host == self.me {
            (
                "not_here",
                format!("for island {island}, which this host does not run"),
            )
        } else {
            (
                "not_theirs",
                format!("of island {island}, which host {host} does not run"),
            )
        };
        Err(Refused {
            what,
            reason,
            detail,
        })
    }

    fn plan(
        &self,
        header: &PlanHeader,
        genes: &[u16],
        kind: MessageKind,
        what: &'static str,
    ) -> Result<(), Refused> {
        check_plan(header, genes, kind, &self.rules).map_err(|why| Refused {
            what,
            reason: why.name(),
            detail: why.to_string(),
        })
    }

    /// Whether `body`, which host `from` sent (the envelope's own checks passed), may be
    /// handed on: the body unchanged, or why it is refused. The caller knows `from`.
    pub fn admit(&self, from: u32, body: Body) -> Result<Body, Refused> {
        match &body {
            Body::Migrant { header, genes } => {
                self.plan(header, genes, MessageKind::Migrant, "migrant")?;
                self.owned(header.island, from, "migrant")?;
                self.owned(header.to, self.me, "migrant")?;
            }
            Body::Best { header, genes } => {
                self.plan(header, genes, MessageKind::Best, "best plan")?;
                self.owned(header.island, from, "best plan")?;
            }
            Body::Report(r) => self.owned(r.from, from, "report")?,
            Body::Control(_) if from != self.map.coordinator => {
                return Err(Refused {
                    what: "control",
                    reason: "not_coordinator",
                    detail: "orders come from the coordinator's host only".to_string(),
                });
            }
            Body::Exited { island, .. } => self.owned(*island, from, "exit report")?,
            Body::State { island, .. } => self.owned(*island, from, "island state")?,
            Body::Control(_) | Body::Health { .. } | Body::Ack { .. } => {}
        }
        // What each side takes: a coordinator takes no orders, an agent no bests or reports.
        let for_coordinator = matches!(
            body,
            Body::Best { .. }
                | Body::Report(_)
                | Body::Exited { .. }
                | Body::Health { .. }
                | Body::State { .. }
        );
        let wrong_side = match self.side {
            Side::Coordinator => matches!(body, Body::Control(_)),
            Side::Agent => for_coordinator,
        };
        if wrong_side {
            return Err(Refused {
                what: "message",
                reason: "wrong_side",
                detail: format!("not for the {:?} side of the run", self.side).to_lowercase(),
            });
        }
        Ok(body)
    }
}
