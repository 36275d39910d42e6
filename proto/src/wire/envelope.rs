//! What crosses the network between the hosts of a run, and the ordering that makes it exactly
//! once across a lost and regained link. Pure: the Zenoh session lives in the binary.
//!
//! Between two hosts there is one stream each way. Every message is an [`Envelope`]: protocol
//! version, run id, sending and receiving host, a sequence number and a [`Body`], encoded with
//! postcard. Zenoh delivers reliably and in order while a link is up but drops what is put while
//! no link exists, so each sender keeps what the receiver has not acknowledged ([`Outbound`])
//! and puts it again when the receiver comes back; the receiver ([`Inbound`]) hands each sequence
//! number on once, in order, and drops repeats. (zenoh-ext's advanced publisher and subscriber do
//! this too, but only behind Zenoh's `unstable` feature.)
//!
//! Decoding checks the version before anything else (it is the first varint, so a message of
//! another version is named as such rather than as garbage), then the run, the destination and
//! the sender; the body's own header is checked again by whoever uses it
//! ([`crate::check_plan`] for plans).

use crate::wire::messages::{Control, Report};
use crate::wire::plan::{PROTOCOL_VERSION, PlanHeader};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};

/// A message's content.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Body {
    /// A migrant for an island of the receiving host.
    Migrant { header: PlanHeader, genes: Vec<u16> },
    /// An island's improved best plan, for the coordinator.
    Best { header: PlanHeader, genes: Vec<u16> },
    /// An island's progress (or a worker's readiness), for the coordinator.
    Report(Report),
    /// The coordinator's order, for every process of the receiving host.
    Control(Control),
    /// An island process of the sending host ended (`clean`: after it finished).
    Exited {
        island: u32,
        clean: bool,
        how: String,
    },
    /// The sending host's sim-workers: restarts so far, slots down, and what happened.
    Health {
        workers_restarted: u32,
        workers_down: u32,
        note: String,
    },
    /// The sender of this message has received the receiver's stream up to, not including,
    /// `next`. Not sequenced (its `seq` is ignored): a newer ack supersedes an older one.
    Ack { next: u64 },
    /// An island's state after `generation` (its encoding, as saved for a checkpoint), for
    /// the coordinator, which composes the checkpoint; the island's `Saved` report follows.
    State {
        island: u32,
        generation: u64,
        bytes: Vec<u8>,
    },
}

impl Body {
    /// A short name, for logs and counters.
    pub fn name(&self) -> &'static str {
        match self {
            Body::Migrant { .. } => "migrant",
            Body::Best { .. } => "best",
            Body::Report(_) => "report",
            Body::Control(_) => "control",
            Body::Exited { .. } => "exited",
            Body::Health { .. } => "health",
            Body::Ack { .. } => "ack",
            Body::State { .. } => "state",
        }
    }
}

/// One message between two hosts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    pub version: u16,
    pub run: u64,
    /// Sending and receiving host (their positions in the run file).
    pub from: u32,
    pub to: u32,
    /// Position in the `from` → `to` stream, from 0.
    pub seq: u64,
    pub body: Body,
}

/// Why a message from the network was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NetRefusal {
    #[error("not a selfplan message ({detail})")]
    Malformed { detail: String },
    #[error("protocol version {got}, this build speaks {want}")]
    Version { got: u16, want: u16 },
    #[error("run id {got:#x}, this run is {want:#x}")]
    Run { got: u64, want: u64 },
    #[error("addressed to host {to}, this is host {me}")]
    NotForUs { to: u32, me: u32 },
    #[error("from host {from}, the run has hosts 0..{hosts}")]
    UnknownHost { from: u32, hosts: u32 },
    #[error("{what} carries protocol version {got} or run {run:#x} inside")]
    Inner {
        what: &'static str,
        got: u16,
        run: u64,
    },
    #[error("a plan declares {declared} module ids and carries {actual}")]
    DeclaredLength { declared: u32, actual: usize },
}

impl NetRefusal {
    /// A stable name, for logs and counters.
    pub fn name(&self) -> &'static str {
        match self {
            NetRefusal::Malformed { .. } => "malformed",
            NetRefusal::Version { .. } => "version",
            NetRefusal::Run { .. } => "run",
            NetRefusal::NotForUs { .. } => "not_for_us",
            NetRefusal::UnknownHost { .. } => "unknown_host",
            NetRefusal::Inner { .. } => "inner",
            NetRefusal::DeclaredLength { .. } => "declared_length",
        }
    }
}

/// Encodes `e` (postcard).
pub fn encode(e: &Envelope) -> Vec<u8> {
    // Serialising plain data into a Vec cannot fail.
    postcard::to_stdvec(e).unwrap_or_default()
}

/// Decodes and checks a message received by host `me` of a run of `hosts` hosts.
pub fn decode(bytes: &[u8], run: u64, me: u32, hosts: u32) -> Result<Envelope, NetRefusal> {
    let malformed = |e: postcard::Error| NetRefusal::Malformed {
        detail: e.to_string(),
    };
    let (version, _) = postcard::take_from_bytes::<u16>(bytes).map_err(malformed)?;
    if version != PROTOCOL_VERSION {
        return Err(NetRefusal::Version {
            got: version,
            want: PROTOCOL_VERSION,
        });
    }
    let (e, rest) = postcard::take_from_bytes::<Envelope>(bytes).map_err(malformed)?;
    if !rest.is_empty() {
        return Err(NetRefusal::Malformed {
            detail: format!("{} bytes after the message", rest.len()),
        });
    }
    if e.run != run {
        return Err(NetRefusal::Run {
            got: e.run,
            want: run,
        });
    }
    if e.to != me {
        return Err(NetRefusal::NotForUs { to: e.to, me });
    }
    if e.from >= hosts || e.from == me {
        return Err(NetRefusal::UnknownHost {
            from: e.from,
            hosts,
        });
    }
    let inner = |what, version: u16, r: u64| {
        if version != PROTOCOL_VERSION || r != run {
            Err(NetRefusal::Inner {
                what,
                got: version,
                run: r,
            })
        } else {
            Ok(())
        }
    };
    match &e.body {
        Body::Migrant { header, genes } | Body::Best { header, genes } => {
            inner(e.body.name(), header.version, header.run)?;
            if header.len as usize != genes.len() {
                return Err(NetRefusal::DeclaredLength {
                    declared: header.len,
                    actual: genes.len(),
                });
            }
        }
        Body::Report(r) => inner("report", r.version, r.run)?,
        Body::Control(c) => inner("control", c.version, c.run)?,
        Body::Exited { .. } | Body::Health { .. } | Body::Ack { .. } | Body::State { .. } => {}
    }
    Ok(e)
}

/// The sending half of one stream: numbers messages and keeps them until acknowledged.
#[derive(Debug, Clone)]
pub struct Outbound {
    run: u64,
    from: u32,
    to: u32,
    next: u64,
    unacked: VecDeque<(u64, Vec<u8>)>,
    limit: usize,
    dropped: u64,
}

impl Outbound {
    /// The stream from host `from` to host `to`, keeping at most `limit` unacknowledged messages.
    pub fn new(run: u64, from: u32, to: u32, limit: usize) -> Outbound {
        Outbound {
            run,
            from,
            to,
            next: 0,
            unacked: VecDeque::new(),
            limit: limit.max(1),
            dropped: 0,
        }
    }

    /// Numbers `body`, keeps it, and returns the bytes to put.
    pub fn send(&mut self, body: Body) -> Vec<u8> {
        let sequenced = !matches!(body, Body::Ack { .. });
        let e = Envelope {
            version: PROTOCOL_VERSION,
            run: self.run,
            from: self.from,
            to: self.to,
            seq: if sequenced { self.next } else { 0 },
            body,
        };
        let bytes = encode(&e);
        if sequenced {
            if self.unacked.len() == self.limit {
                self.unacked.pop_front();
                self.dropped += 1;
            }
            self.unacked.push_back((self.next, bytes.clone()));
            self.next += 1;
        }
        bytes
    }

    /// The receiver has everything before `next`.
    pub fn ack(&mut self, next: u64) {
        while self.unacked.front().is_some_and(|(s, _)| *s < next) {
            self.unacked.pop_front();
        }
    }

    /// What to put again when the receiver returns, oldest first.
    pub fn unacked(&self) -> impl Iterator<Item = &[u8]> {
        self.unacked.iter().map(|(_, b)| b.as_slice())
    }

    pub fn pending(&self) -> usize {
        self.unacked.len()
    }

    /// Messages given up because more than `limit` were unacknowledged (a receiver away too
    /// long): the receiver will wait for them in vain, so this is reported as an error.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// The receiving half of one stream: hands on each sequence number once, in order.
#[derive(Debug, Clone, Default)]
pub struct Inbound {
    next: u64,
    held: BTreeMap<u64, Body>,
    duplicates: u64,
}

impl Inbound {
    pub fn new() -> Inbound {
        Inbound::default()
    }

    /// Takes message `seq`; returns the bodies now deliverable, in stream order (none for a
    /// repeat, or while an earlier message is missing).
    pub fn accept(&mut self, seq: u64, body: Body) -> Vec<Body> {
        if seq < self.next || self.held.contains_key(&seq) {
            self.duplicates += 1;
            return Vec::new();
        }
        self.held.insert(seq, body);
        let mut out = Vec::new();
        while let Some(b) = self.held.remove(&self.next) {
            out.push(b);
            self.next += 1;
        }
        out
    }

    /// The first sequence number not yet handed on (what an ack says).
    pub fn next(&self) -> u64 {
        self.next
    }

    /// Messages held back because an earlier one is missing.
    pub fn held(&self) -> usize {
        self.held.len()
    }

    /// Repeats dropped (messages put again after a reconnection that had arrived).
    pub fn duplicates(&self) -> u64 {
        self.duplicates
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MessageKind;
    use crate::wire::messages::ControlKind;
    use proptest::prelude::*;

    fn migrant(run: u64, genes: Vec<u16>) -> Body {
        let header = PlanHeader::new(MessageKind::Migrant, run, 3, 7, 1.5, 2, &genes);
        Body::Migrant { header, genes }
    }

    #[test]
    fn a_message_round_trips_and_is_checked() {
        let mut out = Outbound::new(9, 1, 0, 16);
        let bytes = out.send(migrant(9, vec![1, 101, 401]));
        let e = decode(&bytes, 9, 0, 2).expect("valid");
        assert_eq!((e.from, e.to, e.seq), (1, 0, 0));
        assert_eq!(e.body, migrant(9, vec![1, 101, 401]));
        assert!(matches!(
            decode(&bytes, 8, 0, 2),
            Err(NetRefusal::Run { .. })
        ));
        assert!(matches!(
            decode(&bytes, 9, 1, 2),
            Err(NetRefusal::NotForUs { .. })
        ));
        assert!(matches!(
            decode(&bytes, 9, 0, 1),
            Err(NetRefusal::UnknownHost { .. })
        ));
    }

    #[test]
    fn another_version_is_named_as_such() {
        let mut e = decode(
            &Outbound::new(9, 1, 0, 4).send(Body::Ack { next: 3 }),
            9,
            0,
            2,
        )
        .expect("valid");
        e.version = PROTOCOL_VERSION + 1;
        let err = decode(&encode(&e), 9, 0, 2).unwrap_err();
        assert_eq!(err.name(), "version");
    }

    #[test]
    fn inner_headers_and_lengths_are_checked() {
        let mut out = Outbound::new(9, 1, 0, 4);
        // A migrant of another run inside an envelope of this one.
        let bytes = out.send(migrant(8, vec![1, 2]));
        assert_eq!(decode(&bytes, 9, 0, 2).unwrap_err().name(), "inner");
        let Body::Migrant { mut header, genes } = migrant(9, vec![1, 2]) else {
            unreachable!()
        };
        header.len = 5;
        let bytes = out.send(Body::Migrant { header, genes });
        assert_eq!(
            decode(&bytes, 9, 0, 2).unwrap_err().name(),
            "declared_length"
        );
        let c = Control::new(8, ControlKind::StopNow, 0, 0);
        let bytes = out.send(Body::Control(c));
        assert_eq!(decode(&bytes, 9, 0, 2).unwrap_err().name(), "inner");
    }

    #[test]
    fn trailing_bytes_and_truncation_are_refused() {
        let mut bytes = Outbound::new(9, 1, 0, 4).send(migrant(9, vec![5; 40]));
        for cut in 0..bytes.len() {
            assert!(decode(&bytes[..cut], 9, 0, 2).is_err(), "cut at {cut}");
        }
        bytes.push(0);
        assert_eq!(decode(&bytes, 9, 0, 2).unwrap_err().name(), "malformed");
    }

    #[test]
    fn acks_release_what_was_kept_and_the_limit_is_counted() {
        let mut out = Outbound::new(1, 0, 1, 3);
        for _ in 0..5 {
            out.send(Body::Ack { next: 0 }); // acks are not kept
        }
        assert_eq!(out.pending(), 0);
        for k in 0..5 {
            out.send(Body::Exited {
                island: k,
                clean: true,
                how: String::new(),
            });
        }
        assert_eq!((out.pending(), out.dropped()), (3, 2));
        out.ack(4);
        assert_eq!(out.pending(), 1);
        let left = decode(out.unacked().next().expect("one"), 1, 1, 2).expect("valid");
        assert_eq!(left.seq, 4);
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            let _ = decode(&bytes, 1, 0, 4);
        }

        #[test]
        fn any_arrival_order_with_repeats_delivers_each_once_in_order(
            n in 1usize..40,
            extra in proptest::collection::vec(0usize..40, 0..40),
            seed in any::<u64>(),
        ) {
            // The messages, then repeats of some, shuffled (a reconnection puts everything
            // unacknowledged again, in any interleaving with what is still in flight).
            let mut arrivals: Vec<u64> = (0..n as u64).collect();
            arrivals.extend(extra.iter().map(|&k| (k % n) as u64));
            let mut state = seed | 1;
            for i in (1..arrivals.len()).rev() {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                arrivals.swap(i, (state % (i as u64 + 1)) as usize);
            }
            let mut inbound = Inbound::new();
            let mut got = Vec::new();
            for s in &arrivals {
                for b in inbound.accept(*s, Body::Ack { next: *s }) {
                    got.push(b);
                }
            }
            let want: Vec<Body> = (0..n as u64).map(|s| Body::Ack { next: s }).collect();
            prop_assert_eq!(got, want);
            prop_assert_eq!(inbound.next(), n as u64);
            prop_assert_eq!(inbound.held(), 0);
            prop_assert_eq!(inbound.duplicates(), extra.len() as u64);
        }

        #[test]
        fn plans_round_trip_bit_for_bit(
            genes in proptest::collection::vec(any::<u16>(), 0..600),
            fitness in any::<f64>(),
            seq_skip in 0usize..5,
        ) {
            let mut out = Outbound::new(77, 2, 1, 16);
            for _ in 0..seq_skip {
                out.send(Body::Ack { next: 0 });
            }
            let mut header = PlanHeader::new(MessageKind::Best, 77, 4, 9, fitness, 3, &genes);
            header.fitness = fitness;
            let body = Body::Best { header, genes: genes.clone() };
            let e = decode(&out.send(body), 77, 1, 3).expect("valid");
            let Body::Best { header: h, genes: g } = e.body else { panic!("kind") };
            prop_assert_eq!(h.fitness.to_bits(), fitness.to_bits());
            prop_assert_eq!(g, genes);
        }
    }
}
