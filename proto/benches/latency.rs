//! Migration latency between two processes: a migrant (the island system's header and a plan of
//! `BENCH_GENES` module ids, default 200) sent over iceoryx2 the way islands send it (publish,
//! notify; the receiver blocks on a WaitSet), against the same bytes over loopback TCP (blocking
//! reads, `TCP_NODELAY`). The bench runs itself a second time as the echo process; publish to
//! received is half of the measured round trip.
//!
//! Run: `cargo bench -p selfplan-proto --bench latency`. Prints Markdown for BENCHMARKS.md.

use iceoryx2::prelude::*;
use selfplan_proto::services::{self as ipc, Ipc};
use selfplan_proto::{Layout, Wake, run_id};
use selfplan_proto::{MessageKind, PlanHeader};
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const ROLE: &str = "SELFPLAN_LATENCY_ROLE";
const WARMUP: usize = 500;

fn rounds() -> usize {
    std::env::var("BENCH_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5000)
}

fn genes() -> Vec<u16> {
    let n: usize = std::env::var("BENCH_GENES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    (0..n).map(|i| [1u16, 101, 201, 301][i % 4]).collect()
}

/// Two "islands" of a bench run: 0 pings, 1 echoes, each on the other's inbox.
fn layout(run: &str) -> Layout {
    Layout {
        run: run.to_string(),
        run_id: run_id(run),
        islands: 2,
        workers: 1,
        batch: 40,
        max_len: 800,
        migrants: 2,
    }
}

fn fail(what: &str, e: impl std::fmt::Debug) -> ! {
    eprintln!("latency bench: {what}: {e:?}");
    std::process::exit(3);
}

/// One side of the iceoryx2 exchange: sends on `to`'s inbox, receives on `me`'s.
struct IoxSide {
    _node: Node<Ipc>,
    out: ipc::PlanPublisher,
    wake_out: ipc::WakeNotifier,
    inbox: ipc::PlanSubscriber,
    listener: ipc::WakeListener,
    waitset: WaitSet<Ipc>,
}

fn iox_side(run: &str, me: u32, to: u32) -> IoxSide {
    let l = layout(run);
    let node = ipc::create_node(&format!("latency-{me}")).unwrap_or_else(|e| fail("node", e));
    let out = l
        .inbox(&node, to)
        .and_then(|p| p.publisher())
        .unwrap_or_else(|e| fail("publisher", e));
    let wake_out = l
        .wake(&node, Wake::Island(to))
        .and_then(|p| p.notifier())
        .unwrap_or_else(|e| fail("notifier", e));
    let inbox = l
        .inbox(&node, me)
        .and_then(|p| p.subscriber())
        .unwrap_or_else(|e| fail("subscriber", e));
    let listener = l
        .wake(&node, Wake::Island(me))
        .and_then(|p| p.listener())
        .unwrap_or_else(|e| fail("listener", e));
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .unwrap_or_else(|e| fail("waitset", e));
    IoxSide {
        _node: node,
        out,
        wake_out,
        inbox,
        listener,
        waitset,
    }
}

impl IoxSide {
    /// Blocks until one migrant arrives; returns its header and genes. The caller holds the
    /// WaitSet's attachment of the listener (see [`IoxSide::attach`]).
    fn receive(&self) -> (PlanHeader, Vec<u16>) {
        loop {
            if let Some(s) = self.inbox.receive().unwrap_or_else(|e| fail("receive", e)) {
                return (*s.user_header(), s.payload().to_vec());
            }
            self.waitset
                .wait_and_process_once_with_timeout(
                    |_| CallbackProgression::Continue,
                    Duration::from_secs(10),
                )
                .unwrap_or_else(|e| fail("wait", e));
            let _ = self.listener.try_wait(|_| {});
        }
    }

    fn attach(&self) -> WaitSetGuard<'_, '_, Ipc> {
        self.waitset
            .attach_notification(&self.listener)
            .unwrap_or_else(|e| fail("attach", e))
    }

    fn send(&self, h: PlanHeader, genes: &[u16]) {
        ipc::send_plan(&self.out, h, genes).unwrap_or_else(|e| fail("send", e));
        self.wake_out.notify().unwrap_or_else(|e| fail("notify", e));
    }
}

fn frame(h: &PlanHeader, genes: &[u16]) -> Vec<u8> {
    // The same payload as the iceoryx2 sample: header fields and ids, length-prefixed.
    let mut b = Vec::with_capacity(8 + 64 + 2 * genes.len());
    let body = 64 + 2 * genes.len();
    b.extend_from_slice(&(body as u32).to_le_bytes());
    b.extend_from_slice(&h.run.to_le_bytes());
    b.extend_from_slice(&h.generation.to_le_bytes());
    b.extend_from_slice(&h.fitness.to_le_bytes());
    b.extend_from_slice(&h.plan_hash.to_le_bytes());
    b.extend_from_slice(&[0u8; 32]);
    for g in genes {
        b.extend_from_slice(&g.to_le_bytes());
    }
    b
}

fn read_frame(s: &mut TcpStream, buf: &mut Vec<u8>) {
    let mut len = [0u8; 4];
    s.read_exact(&mut len)
        .unwrap_or_else(|e| fail("tcp read", e));
    buf.resize(u32::from_le_bytes(len) as usize, 0);
    s.read_exact(buf).unwrap_or_else(|e| fail("tcp read", e));
}

fn echo(kind: &str, arg: &str) {
    match kind {
        "iox" => {
            let side = iox_side(arg, 1, 0);
            let _guard = side.attach();
            for _ in 0..WARMUP + rounds() {
                let (h, g) = side.receive();
                side.send(h, &g);
            }
        }
        "tcp" => {
            let mut s = TcpStream::connect(arg).unwrap_or_else(|e| fail("connect", e));
            s.set_nodelay(true).unwrap_or_else(|e| fail("nodelay", e));
            let mut buf = Vec::new();
            for _ in 0..WARMUP + rounds() {
                read_frame(&mut s, &mut buf);
                let mut out = (buf.len() as u32).to_le_bytes().to_vec();
                out.extend_from_slice(&buf);
                s.write_all(&out).unwrap_or_else(|e| fail("tcp write", e));
            }
        }
        _ => fail("role", kind),
    }
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[i.min(v.len() - 1)]
}

fn main() {
    if let Ok(role) = std::env::var(ROLE) {
        let (kind, arg) = role.split_once(':').unwrap_or((&role, ""));
        echo(kind, arg);
        return;
    }
    let me = std::env::current_exe().unwrap_or_else(|e| fail("current_exe", e));
    let genes = genes();
    let n = rounds();
    let run = format!("latency-{}", std::process::id());
    let h = PlanHeader::new(MessageKind::Migrant, run_id(&run), 0, 20, 12.5, 3, &genes);

    // iceoryx2
    let side = iox_side(&run, 0, 1);
    let guard = side.attach();
    let mut child = Command::new(&me)
        .env(ROLE, format!("iox:{run}"))
        .stdout(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| fail("spawn", e));
    let mut iox = Vec::with_capacity(n);
    for i in 0..WARMUP + n {
        let t = Instant::now();
        // Publishing into a subscriber that does not exist yet delivers nothing: retry.
        loop {
            side.send(h, &genes);
            if i > 0 {
                break;
            }
            let until = Instant::now() + Duration::from_millis(200);
            let mut got = false;
            while Instant::now() < until {
                if side.inbox.has_samples().unwrap_or(false) {
                    got = true;
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            if got {
                break;
            }
        }
        let (_, back) = side.receive();
        assert_eq!(back.len(), genes.len());
        if i >= WARMUP {
            iox.push(t.elapsed().as_secs_f64() * 1e6 / 2.0);
        }
    }
    let _ = child.wait();
    drop(guard);
    drop(side);

    // TCP over loopback
    let listener = TcpListener::bind("127.0.0.1:0").unwrap_or_else(|e| fail("bind", e));
    let addr = listener.local_addr().unwrap_or_else(|e| fail("addr", e));
    let mut child = Command::new(&me)
        .env(ROLE, format!("tcp:{addr}"))
        .stdout(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| fail("spawn", e));
    let (mut s, _) = listener.accept().unwrap_or_else(|e| fail("accept", e));
    s.set_nodelay(true).unwrap_or_else(|e| fail("nodelay", e));
    let msg = frame(&h, &genes);
    let mut buf = Vec::new();
    let mut tcp = Vec::with_capacity(n);
    for i in 0..WARMUP + n {
        let t = Instant::now();
        s.write_all(&msg).unwrap_or_else(|e| fail("tcp write", e));
        read_frame(&mut s, &mut buf);
        if i >= WARMUP {
            tcp.push(t.elapsed().as_secs_f64() * 1e6 / 2.0);
        }
    }
    let _ = child.wait();

    let (i50, i99) = (percentile(&mut iox, 0.5), percentile(&mut iox, 0.99));
    let (t50, t99) = (percentile(&mut tcp, 0.5), percentile(&mut tcp, 0.99));
    println!(
        "migrant of {} module ids, {n} round trips after {WARMUP} warm-up; publish to received = half a round trip",
        genes.len()
    );
    println!();
    println!("| transport | p50 µs | p99 µs |");
    println!("|---|---:|---:|");
    println!("| iceoryx2 (publish + notify, WaitSet) | {i50:.1} | {i99:.1} |");
    println!("| TCP loopback (blocking, TCP_NODELAY) | {t50:.1} | {t99:.1} |");
    println!(
        "| ratio iceoryx2 / TCP | {:.2} | {:.2} |",
        i50 / t50,
        i99 / t99
    );
}
