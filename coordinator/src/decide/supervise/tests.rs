//! Unit tests of the supervision state machines: event sequences replayed, orders checked.

use super::*;
use crate::formats::runfile::HostMap;
use crate::run::outcome::Faults;
use selfplan_island::{StopReason, StopRules};
use selfplan_proto::PROTOCOL_VERSION;
use selfplan_proto::wire::PlanHeader;
use selfplan_proto::wire::envelope::Body;
use selfplan_proto::wire::{Report, ReportKind};
use selfplan_proto::{Evaluation, ModuleId};
use selfplan_proto::{MessageKind, PlanRules};

const RUN: u64 = 7;
const KILLED: ExitHow = ExitHow {
    code: None,
    signal: Some(9),
};
const CLEAN: ExitHow = ExitHow {
    code: Some(0),
    signal: None,
};

fn rules() -> StopRules {
    StopRules {
        max_generations: Some(100),
        max_evaluations: None,
        stop_on_goal: true,
        stall_generations: None,
        max_wall_seconds: None,
    }
}

fn report(kind: ReportKind, from: u32, generation: u64, reached: bool) -> RunEvent {
    RunEvent::Report(
        kind,
        Report {
            version: PROTOCOL_VERSION,
            kind: kind as u16,
            from,
            run: RUN,
            generation,
            evaluations: 10 * generation,
            best_fitness: generation as f64,
            reached: u8::from(reached),
            ..Report::default()
        },
    )
}

fn summary(sup: &mut RunSupervisor) -> RunFigures {
    sup.figures()
}

fn faults(sup: &mut RunSupervisor) -> Faults {
    summary(sup).faults
}

fn tick(sup: &mut RunSupervisor, elapsed: f64) -> Vec<Order> {
    sup.on(RunEvent::Tick {
        elapsed,
        interrupted: false,
    })
}

fn two_hosts() -> Hosts {
    Hosts {
        names: vec!["a".into(), "b".into()],
        islands: vec![vec![0], vec![1]],
        coordinator: 0,
        grace_s: 10.0,
    }
}

#[test]
fn a_stop_rule_holding_on_one_island_first_stops_everyone_at_that_generation() {
    let mut sup = RunSupervisor::new(2, true, 2, rules(), true, None, Deadlines::default());
    for g in 1..=3 {
        sup.on(report(ReportKind::Progress, 0, g, g == 3));
    }
    // Island 1 is behind: the stop waits until its state at generation 3 is known.
    sup.on(report(ReportKind::Progress, 1, 1, false));
    assert!(!tick(&mut sup, 1.0).contains(&Order::StopAt(3)));
    sup.on(report(ReportKind::Progress, 1, 2, false));
    sup.on(report(ReportKind::Progress, 1, 3, false));
    let orders = tick(&mut sup, 2.0);
    assert!(orders.contains(&Order::StopAt(3)), "{orders:?}");
    // Given once.
    assert!(!tick(&mut sup, 3.0).contains(&Order::StopAt(3)));
    sup.on(report(ReportKind::Finished, 0, 3, true));
    sup.on(report(ReportKind::Finished, 1, 3, false));
    let orders = tick(&mut sup, 4.0);
    assert!(
        matches!(orders.last(), Some(Order::ShutDown(_))),
        "{orders:?}"
    );
    let s = summary(&mut sup);
    assert_eq!((s.generations, s.reason), (3, StopReason::Goal));
    assert_eq!(s.evaluations, 60);
}

#[test]
fn a_worker_dying_three_times_is_restarted_each_time_then_stays_down_past_the_limit() {
    let mut w = WorkerWatch::new(1, 3, 10.0);
    for k in 1..=3 {
        // Far apart: no back-off.
        let t = 100.0 * f64::from(k);
        let (orders, msg) = w.exited(0, KILLED, t);
        assert_eq!(
            orders,
            vec![Order::WorkerLost(0, false), Order::RestartWorker(0)]
        );
        assert!(msg.contains("restarting"), "{msg}");
        assert_eq!(w.restarts(), k);
        assert_eq!(w.down(), 1);
        assert!(w.ready(0, t + 1.0), "a restarted worker comes back");
        assert!(!w.ready(0, t + 1.0), "only once");
    }
    let (orders, msg) = w.exited(0, KILLED, 1000.0);
    assert_eq!(orders, vec![Order::WorkerLost(0, false)]);
    assert!(msg.contains("stays down"), "{msg}");
    assert!(w.exhausted());
}

#[test]
fn the_run_stops_when_no_worker_is_left() {
    let mut sup = RunSupervisor::new(1, true, 1, rules(), true, None, Deadlines::default());
    sup.workers = WorkerWatch::new(1, 0, 10.0);
    let orders = sup.on(RunEvent::WorkerExited {
        worker: 0,
        how: KILLED,
    });
    assert_eq!(orders[0], Order::WorkerLost(0, false));
    assert!(tick(&mut sup, 1.0).contains(&Order::StopNow));
}

#[test]
fn a_restarted_worker_that_reports_ready_is_announced_once() {
    let mut sup = RunSupervisor::new(1, true, 2, rules(), true, None, Deadlines::default());
    let orders = sup.on(RunEvent::WorkerExited {
        worker: 1,
        how: ExitHow {
            code: Some(3),
            signal: None,
        },
    });
    assert!(orders.contains(&Order::RestartWorker(1)));
    assert_eq!(
        sup.on(report(ReportKind::WorkerReady, 1, 0, false)),
        vec![Order::WorkerUp(1)]
    );
    assert!(
        sup.on(report(ReportKind::WorkerReady, 1, 0, false))
            .is_empty()
    );
    assert_eq!(faults(&mut sup).workers_restarted, 1);
}

#[test]
fn a_host_lost_then_back_within_grace_keeps_its_islands() {
    let mut sup = RunSupervisor::new(
        2,
        true,
        1,
        rules(),
        true,
        Some(two_hosts()),
        Deadlines::default(),
    );
    tick(&mut sup, 1.0);
    let orders = sup.on(RunEvent::HostDown(1));
    assert!(matches!(&orders[..], [Order::Log(m)] if m.contains("unreachable")));
    tick(&mut sup, 5.0);
    let orders = sup.on(RunEvent::HostUp(1));
    assert!(matches!(&orders[..], [Order::Log(m)] if m.contains("reachable again")));
    let orders = tick(&mut sup, 30.0);
    assert!(!orders.iter().any(|o| matches!(o, Order::GiveUpHost(_))));
    assert!(faults(&mut sup).islands_lost.is_empty());
}

#[test]
fn a_host_lost_past_grace_is_given_up_with_its_islands() {
    let mut sup = RunSupervisor::new(
        2,
        true,
        1,
        rules(),
        true,
        Some(two_hosts()),
        Deadlines::default(),
    );
    tick(&mut sup, 1.0);
    sup.on(RunEvent::HostDown(1));
    assert!(
        !tick(&mut sup, 10.5)
            .iter()
            .any(|o| matches!(o, Order::GiveUpHost(_)))
    );
    let orders = tick(&mut sup, 11.0);
    assert!(orders.contains(&Order::GiveUpHost(1)), "{orders:?}");
    assert!(orders.contains(&Order::IslandLost(1)), "{orders:?}");
    let f = faults(&mut sup);
    assert_eq!(f.hosts_lost, vec!["b".to_string()]);
    assert_eq!(f.islands_lost, vec![1]);
    // The coordinator's own host and unknown hosts are never given up.
    assert!(sup.on(RunEvent::HostDown(0)).is_empty());
    assert!(sup.on(RunEvent::HostDown(9)).is_empty());
}

#[test]
fn an_island_that_exits_after_finishing_is_not_lost_and_one_that_dies_is() {
    let mut sup = RunSupervisor::new(2, true, 1, rules(), true, None, Deadlines::default());
    sup.on(report(ReportKind::Progress, 0, 1, false));
    sup.on(report(ReportKind::Finished, 0, 1, false));
    let orders = sup.on(RunEvent::IslandExited {
        island: 0,
        how: CLEAN,
    });
    assert!(orders.is_empty(), "{orders:?}");
    let orders = sup.on(RunEvent::IslandExited {
        island: 1,
        how: KILLED,
    });
    assert!(orders.contains(&Order::IslandLost(1)), "{orders:?}");
    // A second exit of the same island is ignored.
    assert!(
        sup.on(RunEvent::IslandExited {
            island: 1,
            how: KILLED,
        })
        .is_empty()
    );
}

#[test]
fn interrupt_and_wall_time_stop_now_and_the_stop_times_out() {
    let mut sup = RunSupervisor::new(1, true, 1, rules(), true, None, Deadlines::default());
    let orders = sup.on(RunEvent::Tick {
        elapsed: 0.5,
        interrupted: true,
    });
    assert_eq!(orders, vec![Order::StopNow]);
    assert!(tick(&mut sup, 1.0).is_empty());
    let orders = tick(&mut sup, 1.0 + STOP_TIMEOUT_S + 0.5);
    assert!(
        matches!(orders.last(), Some(Order::ShutDown(_))),
        "{orders:?}"
    );
    assert!(sup.is_done());
    assert_eq!(summary(&mut sup).reason, StopReason::Interrupted);

    let mut wall = RunSupervisor::new(
        1,
        true,
        1,
        StopRules {
            max_wall_seconds: Some(2.0),
            ..rules()
        },
        false,
        None,
        Deadlines::default(),
    );
    assert!(tick(&mut wall, 1.9).is_empty());
    assert_eq!(tick(&mut wall, 2.0), vec![Order::StopNow]);
    assert_eq!(summary(&mut wall).reason, StopReason::WallTime);
}

#[test]
fn orders_become_the_control_messages_of_the_run() {
    let c = Order::StopAt(40).control(RUN).expect("a control");
    assert_eq!((c.kind_for(RUN), c.value), (Some(ControlKind::StopAt), 40));
    assert_eq!(Order::IslandLost(3).control(RUN).map(|c| c.target), Some(3));
    assert!(Order::RestartWorker(1).control(RUN).is_none());
    assert!(Order::Log("x".into()).control(RUN).is_none());
}

#[test]
fn an_agent_stops_after_its_coordinator_is_gone_past_grace_not_before() {
    let mut a = AgentSupervisor::new(RUN, 0, 5.0, 2, 1000.0);
    a.on(AgentEvent::Tick {
        elapsed: 1.0,
        interrupted: false,
    });
    assert_eq!(a.on(AgentEvent::HostDown(0)).len(), 1);
    assert!(a.on(AgentEvent::HostDown(1)).is_empty(), "another host");
    let t = |a: &mut AgentSupervisor, e| {
        a.on(AgentEvent::Tick {
            elapsed: e,
            interrupted: false,
        })
    };
    assert!(t(&mut a, 5.5).is_empty());
    a.on(AgentEvent::HostUp(0));
    assert!(t(&mut a, 7.0).is_empty(), "back within grace");
    a.on(AgentEvent::HostDown(0));
    assert!(t(&mut a, 11.0).is_empty());
    assert!(matches!(&t(&mut a, 12.0)[..], [Order::ShutDown(_)]));
    assert!(a.is_done());
}

#[test]
fn an_agent_reports_its_islands_and_workers_and_obeys_shutdown() {
    let mut a = AgentSupervisor::new(RUN, 0, 5.0, 1, 1000.0);
    let fin = |island| {
        AgentEvent::Report(
            ReportKind::Finished,
            Report {
                version: PROTOCOL_VERSION,
                kind: ReportKind::Finished as u16,
                from: island,
                run: RUN,
                ..Report::default()
            },
        )
    };
    a.on(fin(2));
    let o = a.on(AgentEvent::IslandExited {
        island: 2,
        how: CLEAN,
    });
    assert_eq!(
        o,
        vec![Order::Exited {
            island: 2,
            clean: true,
            how: "exit code 0".into()
        }]
    );
    let o = a.on(AgentEvent::IslandExited {
        island: 3,
        how: KILLED,
    });
    assert!(o.contains(&Order::Exited {
        island: 3,
        clean: false,
        how: KILLED.to_string()
    }));
    let o = a.on(AgentEvent::WorkerExited {
        worker: 0,
        how: ExitHow {
            code: None,
            signal: Some(6),
        },
    });
    assert!(o.contains(&Order::RestartWorker(0)));
    assert!(o.iter().any(|x| matches!(
        x,
        Order::Health {
            workers_down: 1,
            ..
        }
    )));
    let ready = AgentEvent::Report(
        ReportKind::WorkerReady,
        Report {
            version: PROTOCOL_VERSION,
            kind: ReportKind::WorkerReady as u16,
            from: 0,
            run: RUN,
            ..Report::default()
        },
    );
    let o = a.on(ready);
    assert_eq!(o[0], Order::WorkerUp(0));
    assert!(matches!(
        &o[1],
        Order::Health {
            workers_down: 0,
            workers_restarted: 1,
            ..
        }
    ));
    let other_run = Control::new(RUN + 1, ControlKind::Shutdown, 0, 0);
    assert!(a.on(AgentEvent::Control(other_run)).is_empty());
    let stop = Control::new(RUN, ControlKind::Shutdown, 0, 0);
    assert!(matches!(
        &a.on(AgentEvent::Control(stop))[..],
        [Order::ShutDown(_)]
    ));
}

#[test]
fn a_worker_dying_at_once_again_and_again_is_restarted_with_growing_back_off() {
    let mut w = WorkerWatch::new(1, 100, 10.0);
    // First quick death: restarted at once.
    let (orders, _) = w.exited(0, KILLED, 1.0);
    assert!(orders.contains(&Order::RestartWorker(0)));
    let mut t = 1.0;
    let mut waits = Vec::new();
    for _ in 0..5 {
        t += 0.01;
        let (orders, msg) = w.exited(0, KILLED, t);
        assert_eq!(orders, vec![Order::WorkerLost(0, false)], "{msg}");
        // Nothing before the back-off is over.
        let start = t;
        assert!(w.tick(t).is_empty());
        loop {
            t += 0.05;
            if w.tick(t).contains(&Order::RestartWorker(0)) {
                break;
            }
            assert!(
                t - start < MAX_BACKOFF_S + 1.0,
                "restarted after its back-off"
            );
        }
        waits.push(t - start);
    }
    assert!(waits.windows(2).all(|p| p[1] > p[0]), "{waits:?}");
}

#[test]
fn a_worker_that_refuses_its_input_is_not_restarted() {
    let mut sup = RunSupervisor::new(1, true, 1, rules(), true, None, Deadlines::default());
    let orders = sup.on(RunEvent::WorkerExited {
        worker: 0,
        how: ExitHow {
            code: Some(2),
            signal: None,
        },
    });
    assert!(!orders.contains(&Order::RestartWorker(0)), "{orders:?}");
    assert!(
        orders.iter().any(
            |o| matches!(o, Order::Log(m) if m.contains("bad input") && m.contains("not restarted"))
        ),
        "{orders:?}"
    );
    // It was the only one: the run stops.
    assert!(tick(&mut sup, 1.0).contains(&Order::StopNow));
}

#[test]
fn a_silent_worker_is_killed_and_one_that_says_it_is_alive_is_not() {
    let deadlines = Deadlines {
        worker: 2.0,
        island: None,
    };
    let mut sup = RunSupervisor::new(1, true, 2, rules(), true, None, deadlines);
    let alive = |w| report(ReportKind::WorkerAlive, w, 0, false);
    for k in 1..=5 {
        let t = f64::from(k) * 0.5;
        tick(&mut sup, t);
        sup.on(alive(0));
        if k <= 2 {
            sup.on(alive(1));
        }
    }
    // Worker 1 last spoke after the tick of 1.0 s, dated by the tick of 1.5 s: at 3.6 s it
    // is hung, worker 0 is not.
    assert!(!tick(&mut sup, 3.4).contains(&Order::KillWorker(1)));
    let orders = tick(&mut sup, 3.6);
    assert!(orders.contains(&Order::KillWorker(1)), "{orders:?}");
    assert!(!orders.contains(&Order::KillWorker(0)), "{orders:?}");
    assert!(!tick(&mut sup, 3.7).contains(&Order::KillWorker(1)), "once");
    // Its death restarts it, and the plan it was on is blamed (it hung); a worker killed by
    // someone else is not, one that crashed is.
    let orders = sup.on(RunEvent::WorkerExited {
        worker: 1,
        how: KILLED,
    });
    assert!(orders.contains(&Order::RestartWorker(1)), "{orders:?}");
    assert!(orders.contains(&Order::WorkerLost(1, true)), "{orders:?}");
    let orders = sup.on(RunEvent::WorkerExited {
        worker: 0,
        how: KILLED,
    });
    assert!(orders.contains(&Order::WorkerLost(0, false)), "{orders:?}");
    let aborted = ExitHow {
        code: None,
        signal: Some(6),
    };
    let orders = sup.on(RunEvent::WorkerExited {
        worker: 0,
        how: aborted,
    });
    assert!(orders.contains(&Order::WorkerLost(0, true)), "{orders:?}");
}

#[test]
fn a_slow_start_up_is_not_silence() {
    // The first tick comes 30 s into the run (64 islands starting on 2 cores): the workers
    // and islands heard of before it are not hung, nor are islands never heard of yet.
    let deadlines = Deadlines {
        worker: 10.0,
        island: Some(20.0),
    };
    let mut sup = RunSupervisor::new(2, true, 2, rules(), true, None, deadlines);
    sup.on(report(ReportKind::WorkerAlive, 0, 0, false));
    let orders = tick(&mut sup, 30.0);
    assert!(
        !orders.iter().any(|o| matches!(
            o,
            Order::KillWorker(_) | Order::KillIsland(_) | Order::Log(_)
        )),
        "{orders:?}"
    );
    sup.on(report(ReportKind::WorkerAlive, 0, 0, false));
    sup.on(report(ReportKind::WorkerAlive, 1, 0, false));
    sup.on(report(ReportKind::IslandAlive, 0, 0, false));
    let orders = tick(&mut sup, 45.0);
    assert!(
        !orders
            .iter()
            .any(|o| matches!(o, Order::KillWorker(_) | Order::KillIsland(_))),
        "{orders:?}"
    );
    // Island 1, never heard of, gets the start-up time before it counts as silent.
    let mut lost_at = None;
    for t in 46..=100 {
        for w in 0..2 {
            sup.on(report(ReportKind::WorkerAlive, w, 0, false));
        }
        sup.on(report(ReportKind::IslandAlive, 0, 0, false));
        let orders = tick(&mut sup, f64::from(t));
        assert!(
            !orders
                .iter()
                .any(|o| matches!(o, Order::KillWorker(_) | Order::KillIsland(0))),
            "{orders:?}"
        );
        if orders.contains(&Order::KillIsland(1)) {
            lost_at.get_or_insert(t);
        }
    }
    assert_eq!(lost_at, Some(91), "30 s (first tick) + the start-up time");
}

#[test]
fn a_silent_island_is_waited_for_and_said_so_or_given_up_past_its_deadline() {
    let patient = Deadlines {
        worker: 1000.0,
        island: None,
    };
    let mut waits = RunSupervisor::new(2, true, 1, rules(), true, None, patient);
    waits.on(report(ReportKind::Progress, 0, 20, false));
    waits.on(report(ReportKind::Progress, 1, 20, false));
    let mut notes = 0;
    for k in 1..=60 {
        let t = f64::from(k);
        // Island 0 keeps saying it is alive (waiting at its barrier); island 1 is silent.
        waits.on(report(ReportKind::IslandAlive, 0, 20, false));
        for o in tick(&mut waits, t) {
            assert!(
                !matches!(o, Order::IslandLost(_) | Order::KillIsland(_)),
                "{o:?}"
            );
            if let Order::Log(m) = o {
                assert!(m.starts_with("island 1 silent"), "{m}");
                assert!(m.contains("waits"), "{m}");
                notes += 1;
            }
        }
    }
    assert!((4..=6).contains(&notes), "a note every 10 s: {notes}");

    let deadlines = Deadlines {
        worker: 1000.0,
        island: Some(5.0),
    };
    let mut gives_up = RunSupervisor::new(2, true, 1, rules(), true, None, deadlines);
    gives_up.on(report(ReportKind::Progress, 1, 3, false));
    let mut lost_at = None;
    for k in 1..=20 {
        let t = f64::from(k);
        gives_up.on(report(ReportKind::IslandAlive, 0, 3, false));
        let orders = tick(&mut gives_up, t);
        if orders.contains(&Order::IslandLost(1)) {
            assert!(orders.contains(&Order::KillIsland(1)), "{orders:?}");
            lost_at.get_or_insert(t);
        }
        assert!(!orders.contains(&Order::IslandLost(0)), "{orders:?}");
    }
    // Heard of before the first tick (1 s), which dates it: silent past 5 s at 7 s.
    assert_eq!(lost_at, Some(7.0));
    assert_eq!(faults(&mut gives_up).islands_lost, vec![1]);
}

#[test]
fn a_child_killed_by_sigbus_is_reported_as_out_of_shared_memory() {
    let how = ExitHow {
        code: None,
        signal: Some(7),
    };
    assert!(how.to_string().contains("SIGBUS"), "{how}");
    assert!(how.to_string().contains("/dev/shm"), "{how}");
}

fn admission(me: u32, side: Side) -> Admission {
    Admission {
        map: HostMap {
            run: "r".into(),
            run_id: RUN,
            names: vec!["a".into(), "b".into()],
            owners: vec![0, 1, 1],
            coordinator: 0,
            lease_ms: 1000,
            grace_s: 5.0,
        },
        me,
        side,
        rules: PlanRules::new(RUN, 3, vec![ModuleId(1), ModuleId(2)], 1, 10),
    }
}

fn plan(kind: MessageKind, island: u32, to: u32) -> (PlanHeader, Vec<u16>) {
    let genes = vec![1u16, 2, 1];
    let mut h = PlanHeader::new(kind, RUN, island, 4, 1.5, 2, &genes);
    h.to = to;
    h.set_evaluation(&Evaluation {
        fitness: 1.5,
        executed: 2,
        reached: false,
        energy: 0.0,
        distance: 1.0,
        stop: None,
    });
    (h, genes)
}

fn reason(a: &Result<Body, Refused>) -> Option<&'static str> {
    a.as_ref().err().map(|r| r.reason)
}

#[test]
fn the_bridge_admits_what_each_host_may_send_and_names_every_refusal() {
    let coord = admission(0, Side::Coordinator);
    let agent = admission(1, Side::Agent);
    // A migrant from host 1's island 1 to island 0 (host 0): admitted at host 0 only.
    let (h, g) = plan(MessageKind::Migrant, 1, 0);
    let body = || Body::Migrant {
        header: h,
        genes: g.clone(),
    };
    assert!(matches!(coord.admit(1, body()), Ok(Body::Migrant { .. })));
    assert_eq!(reason(&agent.admit(0, body())), Some("not_theirs"));
    // Sent to a host that does not run island 0.
    let (h2, g2) = plan(MessageKind::Migrant, 0, 0);
    let wrong = Body::Migrant {
        header: h2,
        genes: g2,
    };
    assert_eq!(reason(&agent.admit(0, wrong)), Some("not_here"));
    // A plan failing check_plan is refused by its reason.
    let (mut h3, g3) = plan(MessageKind::Migrant, 1, 0);
    h3.run = RUN + 1;
    let foreign = Body::Migrant {
        header: h3,
        genes: g3,
    };
    assert_eq!(reason(&coord.admit(1, foreign)), Some("run"));
    // Bests and reports of islands the sender does not run.
    let (hb, gb) = plan(MessageKind::Best, 0, 0);
    let best = Body::Best {
        header: hb,
        genes: gb,
    };
    assert_eq!(reason(&coord.admit(1, best)), Some("not_theirs"));
    let (hb, gb) = plan(MessageKind::Best, 2, 0);
    let best = Body::Best {
        header: hb,
        genes: gb,
    };
    assert!(matches!(
        coord.admit(1, best.clone()),
        Ok(Body::Best { .. })
    ));
    assert_eq!(reason(&agent.admit(0, best)), Some("not_theirs"));
    let r = Report {
        from: 0,
        ..Report::default()
    };
    assert_eq!(reason(&coord.admit(1, Body::Report(r))), Some("not_theirs"));
    // Orders come from the coordinator's host, to agents.
    let c = Control::new(RUN, ControlKind::StopNow, 0, 0);
    assert_eq!(
        reason(&agent.admit(1, Body::Control(c))),
        Some("not_coordinator")
    );
    assert!(matches!(
        agent.admit(0, Body::Control(c)),
        Ok(Body::Control(_))
    ));
    assert_eq!(
        reason(&coord.admit(0, Body::Control(c))),
        Some("wrong_side")
    );
    let exited = Body::Exited {
        island: 0,
        clean: true,
        how: String::new(),
    };
    assert_eq!(reason(&coord.admit(1, exited)), Some("not_theirs"));
    assert_eq!(
        coord.admit(1, Body::Ack { next: 3 }),
        Ok(Body::Ack { next: 3 })
    );
}
