//! Restricting the zenoh sessions to the configured peers (feature `zenoh`): mutual TLS
//! (certificates signed by the system's authority; `dmpc/fixtures/make_tls_certs.sh`) and
//! user-password authentication. A node with the right credentials exchanges goals; one
//! with another authority's certificate, or a wrong password, gets nothing through.

#![cfg(feature = "zenoh")]
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::time::{Duration, Instant};

use dmpc::channel::{AgentKind, Channel, GoalMessage};
use dmpc::net::{AuthConfig, NetConfig, NetError, Node, TlsConfig, ZenohChannel};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/tls")
        .join(name)
}

fn goal(seq: u64) -> GoalMessage {
    GoalMessage {
        sender: AgentKind::Platform,
        seq,
        stamp_secs: 0.0,
        goal: [0.5, -0.25, 1.0],
        landing_possible: true,
    }
}

/// Sends platform goals from `from` for up to `secs`; the number `to` received.
fn goals_through(from: &mut ZenohChannel, to: &mut ZenohChannel, secs: f64) -> usize {
    let start = Instant::now();
    let mut got = Vec::new();
    let mut seq = 0;
    while start.elapsed().as_secs_f64() < secs && got.is_empty() {
        seq += 1;
        from.send(0.0, goal(seq));
        std::thread::sleep(Duration::from_millis(20));
        to.receive(0.0, &mut got);
    }
    got.len()
}

fn channel(config: &NetConfig, me: AgentKind) -> ZenohChannel {
    ZenohChannel::new(Node::open(config).unwrap(), me).unwrap()
}

#[test]
fn mutual_tls_admits_the_authoritys_nodes_only() {
    let port = free_port();
    let prefix = format!("dmpc/tls{port}");
    let tls = |cert: &str, ca: &str| {
        Some(TlsConfig {
            root_ca: fixture(ca),
            certificate: fixture(&format!("{cert}.pem")),
            private_key: fixture(&format!("{cert}.key")),
            verify_name: true,
        })
    };
    let listener = NetConfig {
        prefix: prefix.clone(),
        node_id: 1,
        listen: vec![format!("tls/127.0.0.1:{port}")],
        tls: tls("node", "ca.pem"),
        ..NetConfig::default()
    };
    let mut multirotor = channel(&listener, AgentKind::Multirotor);
    // The intruder: trusts the system's (public) authority, but its own certificate is
    // signed by another one, so the listener's mutual-TLS check refuses it.
    let mut intruder = channel(
        &NetConfig {
            prefix: prefix.clone(),
            node_id: 2,
            connect: vec![format!("tls/localhost:{port}")],
            tls: tls("intruder", "ca.pem"),
            ..NetConfig::default()
        },
        AgentKind::Platform,
    );
    assert_eq!(goals_through(&mut intruder, &mut multirotor, 1.5), 0);
    // The platform, with the authority's certificate.
    let mut platform = channel(
        &NetConfig {
            prefix,
            node_id: 2,
            connect: vec![format!("tls/localhost:{port}")],
            tls: tls("node", "ca.pem"),
            ..NetConfig::default()
        },
        AgentKind::Platform,
    );
    assert!(goals_through(&mut platform, &mut multirotor, 10.0) > 0);
    // Still nothing from the intruder once the link is up.
    let mut got = Vec::new();
    multirotor.receive(0.0, &mut got);
    assert_eq!(goals_through(&mut intruder, &mut multirotor, 0.5), 0);
}

#[test]
fn user_password_authentication_admits_the_configured_peers_only() {
    let port = free_port();
    let prefix = format!("dmpc/auth{port}");
    let dir = std::env::temp_dir().join(format!("dmpc-auth-{port}"));
    std::fs::create_dir_all(&dir).unwrap();
    let dictionary = dir.join("peers.txt");
    std::fs::write(&dictionary, "multirotor:m-secret\nplatform:p-secret\n").unwrap();
    let auth = |user: &str, password: &str| {
        Some(AuthConfig {
            user: user.into(),
            password: password.into(),
            dictionary_file: dictionary.clone(),
        })
    };
    let mut multirotor = channel(
        &NetConfig {
            prefix: prefix.clone(),
            node_id: 1,
            listen: vec![format!("tcp/127.0.0.1:{port}")],
            auth: auth("multirotor", "m-secret"),
            ..NetConfig::default()
        },
        AgentKind::Multirotor,
    );
    let connect = |user: &str, password: &str| NetConfig {
        prefix: prefix.clone(),
        node_id: 2,
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        auth: auth(user, password),
        ..NetConfig::default()
    };
    let mut wrong = channel(&connect("platform", "guess"), AgentKind::Platform);
    assert_eq!(goals_through(&mut wrong, &mut multirotor, 1.5), 0);
    let mut platform = channel(&connect("platform", "p-secret"), AgentKind::Platform);
    assert!(goals_through(&mut platform, &mut multirotor, 10.0) > 0);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn missing_security_files_are_errors_that_name_them() {
    let err = Node::open(&NetConfig {
        tls: Some(TlsConfig {
            root_ca: fixture("no-such-ca.pem"),
            certificate: fixture("node.pem"),
            private_key: fixture("node.key"),
            verify_name: true,
        }),
        ..NetConfig::default()
    })
    .unwrap_err();
    assert!(
        matches!(&err, NetError::Config { key: "tls.root_ca", reason } if reason.contains("no-such-ca.pem")),
        "{err}"
    );
    let err = Node::open(&NetConfig {
        auth: Some(AuthConfig {
            user: "a".into(),
            password: "b".into(),
            dictionary_file: fixture("missing.txt"),
        }),
        ..NetConfig::default()
    })
    .unwrap_err();
    assert!(
        matches!(
            &err,
            NetError::Config {
                key: "auth.dictionary_file",
                ..
            }
        ),
        "{err}"
    );
}
