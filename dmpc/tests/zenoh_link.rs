//! The goal link over zenoh on loopback (feature `zenoh`): goals arrive intact in both
//! directions; messages from an unknown sender id and malformed payloads are dropped and
//! counted, never delivered.

#![cfg(feature = "zenoh")]
#![allow(clippy::unwrap_used, clippy::float_cmp)]

use std::time::{Duration, Instant};

use dmpc::channel::{AgentKind, Channel, GoalMessage};
use dmpc::net::{NetConfig, Node, ZenohChannel};
use dmpc::wire::Topic;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

fn goal(sender: AgentKind, seq: u64) -> GoalMessage {
    GoalMessage {
        sender,
        seq,
        stamp_secs: 0.02 * seq as f64,
        goal: [0.5, -0.25, 0.3],
        landing_possible: sender == AgentKind::Platform,
    }
}

/// Sends with `send` until `recv` returns something or 10 s pass (zenoh needs a moment
/// to propagate a new subscription).
fn until<T>(mut send: impl FnMut(u64), mut recv: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    let mut seq = 0;
    while start.elapsed() < Duration::from_secs(10) {
        seq += 1;
        send(seq);
        std::thread::sleep(Duration::from_millis(20));
        if let Some(v) = recv() {
            return v;
        }
    }
    panic!("nothing arrived in 10 s");
}

#[test]
fn goals_cross_the_link_and_strangers_and_garbage_are_dropped() {
    let (pa, pb) = (free_port(), free_port());
    let prefix = format!("dmpc/test{pa}");
    let platform = NetConfig {
        prefix: prefix.clone(),
        node_id: 2,
        accept_from: vec![1],
        listen: vec![endpoint(pa)],
        ..NetConfig::default()
    };
    let multirotor = NetConfig {
        prefix: prefix.clone(),
        node_id: 1,
        accept_from: vec![2],
        listen: vec![endpoint(pb)],
        connect: vec![endpoint(pa)],
        ..NetConfig::default()
    };
    let mut to_mr = ZenohChannel::new(Node::open(&platform).unwrap(), AgentKind::Platform).unwrap();
    let mut to_pf =
        ZenohChannel::new(Node::open(&multirotor).unwrap(), AgentKind::Multirotor).unwrap();

    // Platform → multirotor, and back.
    let mut got = Vec::new();
    let first = until(
        |seq| to_mr.send(0.0, goal(AgentKind::Platform, seq)),
        || {
            to_pf.receive(0.0, &mut got);
            got.first().copied()
        },
    );
    // Intact, but stamped with its arrival on the receiver's clock (here `now` = 0).
    let sent = goal(AgentKind::Platform, first.seq);
    assert_eq!(
        first,
        GoalMessage {
            stamp_secs: 0.0,
            ..sent
        },
        "intact"
    );
    let mut got = Vec::new();
    let back = until(
        |seq| to_pf.send(0.0, goal(AgentKind::Multirotor, seq)),
        || {
            to_mr.receive(0.0, &mut got);
            got.first().copied()
        },
    );
    assert_eq!(
        back,
        GoalMessage {
            stamp_secs: 0.0,
            ..goal(AgentKind::Multirotor, back.seq)
        }
    );
    assert!(to_pf.stats().delivered >= 1 && to_mr.stats().sent >= 1);

    // A stranger (id 99) publishing platform goals, and garbage on the same key.
    let stranger = Node::open(&NetConfig {
        prefix: prefix.clone(),
        node_id: 99,
        connect: vec![endpoint(pa), endpoint(pb)],
        ..NetConfig::default()
    })
    .unwrap();
    let mut stranger = ZenohChannel::new(stranger, AgentKind::Platform).unwrap();
    let junk = Node::open(&NetConfig {
        prefix,
        node_id: 3,
        connect: vec![endpoint(pb)],
        ..NetConfig::default()
    })
    .unwrap();
    let mut delivered = Vec::new();
    let stats = until(
        |seq| {
            stranger.send(0.0, goal(AgentKind::Platform, seq));
            junk.put_raw(Topic::Goal(AgentKind::Platform), vec![0xAA; 30])
                .unwrap();
        },
        || {
            to_pf.receive(0.0, &mut delivered);
            let s = to_pf.inbox_stats();
            (s.unknown_sender > 0 && s.malformed > 0).then_some(s)
        },
    );
    assert!(
        delivered.is_empty(),
        "nothing from the stranger or the junk: {delivered:?}"
    );
    assert!(
        stats.unknown_sender >= 1 && stats.malformed >= 1,
        "{stats:?}"
    );
}
