//! The inter-process transport: [`crate::wire`] messages over zenoh, behind the
//! same [`Channel`] interface the simulator's in-process link implements.
//!
//! A [`Node`] is one zenoh session in peer mode with the endpoints it listens on and
//! connects to (`tcp/127.0.0.1:7447`, …), multicast scouting off unless asked for. It
//! publishes messages under `{prefix}/v2/…` ([`crate::wire::Topic`]), numbering them per
//! topic, and opens [`Inbox`]es that decode what arrives, drop and count what is
//! malformed or from a sender id it was not told to accept. [`ZenohChannel`] is an agent's
//! goal link: it publishes the agent's own goals and receives the other agent's.
//!
//! Every [`Inbox`] also judges each stream's sequence numbers ([`crate::seq`]: a window
//! per sender session, so one forged number cannot lock a receiver out) and logs each
//! message it drops when it drops it, at most one line per second per cause
//! ([`tracing::warn!`], with the count of lines suppressed). A node refuses to listen on an
//! endpoint other than loopback, or to scout by multicast, without TLS or authentication
//! unless its configuration says `insecure` ([`NetError::Insecure`]).
//!
//! The whole module is behind the `zenoh` feature of `dmpc`.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::time::{Duration, Instant};

use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::channel::{AgentKind, Channel, ChannelStats, GoalMessage};
use crate::seq::SeqWindow;
use crate::wire::{Message, Payload, Topic};

/// A transport failure.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// The configuration was refused (names the key).
    #[error("zenoh configuration `{key}`: {reason}")]
    Config {
        /// The configuration key.
        key: &'static str,
        /// Why.
        reason: String,
    },
    /// zenoh failed to open the session, declare an entity or send.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// The key prefix is not a valid key name ([`crate::wire::key_name`]).
    #[error(transparent)]
    Key(#[from] crate::wire::KeyNameError),
    /// Exposed to the network without TLS or authentication, and not told `insecure`.
    #[error(
        "refusing {what} without TLS or authentication: anyone who can reach it can read \
         and forge every message. Use `tls/` endpoints with mutual TLS, or user-password \
         authentication, or accept the risk explicitly (`insecure`, the CLI's `--insecure`); \
         loopback endpoints need none of these"
    )]
    Insecure {
        /// What was refused (the endpoint, or multicast scouting).
        what: String,
    },
}

fn zerr(e: impl std::fmt::Display) -> NetError {
    NetError::Zenoh(e.to_string())
}

/// Where a node listens and whom it accepts.
#[derive(Debug, Clone, PartialEq)]
pub struct NetConfig {
    /// Key prefix shared by the nodes of one system, e.g. `dmpc/lab1`.
    pub prefix: String,
    /// This node's sender id (written in every message it sends).
    pub node_id: u32,
    /// Sender ids whose messages are accepted; empty accepts any.
    pub accept_from: Vec<u32>,
    /// zenoh endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// zenoh endpoints to connect to.
    pub connect: Vec<String>,
    /// Discover peers by UDP multicast (off: only the configured endpoints).
    pub multicast_scouting: bool,
    /// A full transmission queue blocks a publication instead of dropping it (zenoh's
    /// default for data): what a lockstep run needs, where every message counts; real time
    /// prefers the next, fresher message.
    pub block_on_congestion: bool,
    /// Mutual TLS on `tls/...` endpoints (when set).
    pub tls: Option<TlsConfig>,
    /// User-password authentication of every session (when set).
    pub auth: Option<AuthConfig>,
    /// Listen on endpoints other than loopback, or scout by multicast, without TLS or
    /// authentication (refused otherwise: [`NetError::Insecure`]).
    pub insecure: bool,
}

/// Mutual TLS: this node's certificate and key, and the certificate authority its peers'
/// certificates must be signed by. A peer without such a certificate cannot open a
/// session; every byte between nodes is encrypted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsConfig {
    /// The certificate authority (PEM).
    pub root_ca: std::path::PathBuf,
    /// This node's certificate (PEM), signed by the authority.
    pub certificate: std::path::PathBuf,
    /// This node's private key (PEM).
    pub private_key: std::path::PathBuf,
    /// Check that a listener's certificate names the host connected to.
    pub verify_name: bool,
}

/// User-password authentication: the credentials this node presents, and the file of
/// `user:password` lines it accepts from others (the configured peers).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AuthConfig {
    /// This node's user name.
    pub user: String,
    /// Its password.
    pub password: String,
    /// The accepted `user:password` lines.
    pub dictionary_file: std::path::PathBuf,
}

impl Default for NetConfig {
    fn default() -> Self {
        NetConfig {
            prefix: "dmpc".into(),
            node_id: 1,
            accept_from: Vec::new(),
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            block_on_congestion: false,
            tls: None,
            auth: None,
            insecure: false,
        }
    }
}

/// Whether a zenoh endpoint (`proto/address[?metadata][#config]`) is reachable from
/// this machine only: a Unix socket, or a TCP/UDP/TLS/QUIC address whose host is
/// `localhost` or a loopback IP (`127.0.0.0/8`, `::1`).
#[must_use]
pub fn is_loopback(endpoint: &str) -> bool {
    let Some((proto, rest)) = endpoint.split_once('/') else {
        return false;
    };
    if proto.starts_with("unixsock") {
        return true;
    }
    let address = rest.split(['?', '#']).next().unwrap_or("");
    let host = address.rsplit_once(':').map_or(address, |(h, _port)| h);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// Refuses a listening endpoint off loopback, or multicast scouting, that neither TLS
/// (a `tls/` or `quic/` endpoint with [`NetConfig::tls`] set) nor authentication
/// ([`NetConfig::auth`]) protects, unless [`NetConfig::insecure`].
///
/// # Errors
/// [`NetError::Insecure`] naming the endpoint (or multicast scouting).
pub fn check_exposure(config: &NetConfig) -> Result<(), NetError> {
    if config.insecure || config.auth.is_some() {
        return Ok(());
    }
    for ep in &config.listen {
        let encrypted = config.tls.is_some() && (ep.starts_with("tls/") || ep.starts_with("quic/"));
        if !encrypted && !is_loopback(ep) {
            return Err(NetError::Insecure {
                what: format!("to listen on `{ep}`"),
            });
        }
    }
    if config.multicast_scouting && config.tls.is_none() {
        return Err(NetError::Insecure {
            what: "multicast scouting".into(),
        });
    }
    Ok(())
}

/// A session number for one run of a node: random (the standard library's per-process
/// random hash keys, mixed with the time and process id), so that two runs of one node
/// never share one.
fn new_session() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    h.write_u128(nanos);
    h.write_u32(std::process::id());
    h.finish()
}

/// At most one log line per second per cause of a dropped message.
const LOG_INTERVAL: Duration = Duration::from_secs(1);

/// Logs dropped messages when they are dropped, rate-limited: the first of each cause at
/// once, then at most one line per [`LOG_INTERVAL`] with the count suppressed since.
#[derive(Debug, Default)]
pub(crate) struct RejectionLog {
    causes: HashMap<&'static str, (Option<Instant>, u64)>,
}

impl RejectionLog {
    /// Notes one dropped message of `cause`; `detail` is formatted only if logged.
    pub(crate) fn note(&mut self, cause: &'static str, detail: impl FnOnce() -> String) {
        let now = Instant::now();
        let (last, suppressed) = self.causes.entry(cause).or_insert((None, 0));
        if last.is_none_or(|t| now.duration_since(t) >= LOG_INTERVAL) {
            tracing::warn!(
                cause,
                suppressed = *suppressed,
                "dropped a message: {}",
                detail()
            );
            *last = Some(now);
            *suppressed = 0;
        } else {
            *suppressed += 1;
        }
    }
}

impl Drop for RejectionLog {
    /// The drops not logged one by one since each cause's last line.
    fn drop(&mut self) {
        for (cause, (_, suppressed)) in &self.causes {
            if *suppressed > 0 {
                tracing::warn!(
                    cause,
                    suppressed,
                    "{suppressed} more dropped messages ({cause}) were not logged one by one"
                );
            }
        }
    }
}

/// One zenoh session of the system.
pub struct Node {
    session: Session,
    run_session: u64,
    config: NetConfig,
    publishers: HashMap<String, Publisher<'static>>,
    seq: HashMap<String, u64>,
}

impl std::fmt::Debug for Node {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Node")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl Node {
    /// Opens a peer session with `config`'s endpoints.
    ///
    /// # Errors
    /// [`NetError::Insecure`] for an exposed endpoint ([`check_exposure`]),
    /// [`NetError::Config`] for an endpoint zenoh refuses, [`NetError::Zenoh`] when the
    /// session cannot open (for example a listening port in use).
    pub fn open(config: &NetConfig) -> Result<Self, NetError> {
        check_exposure(config)?;
        let config = &NetConfig {
            prefix: crate::wire::key_name("prefix", &config.prefix)?,
            ..config.clone()
        };
        let mut z = zenoh::Config::default();
        let set = |z: &mut zenoh::Config, key: &'static str, value: String| {
            z.insert_json5(key, &value).map_err(|e| NetError::Config {
                key,
                reason: e.to_string(),
            })
        };
        let list = |v: &[String]| {
            let quoted: Vec<String> = v.iter().map(|s| format!("{s:?}")).collect();
            format!("[{}]", quoted.join(","))
        };
        set(&mut z, "mode", "\"peer\"".into())?;
        set(&mut z, "listen/endpoints", list(&config.listen))?;
        set(&mut z, "connect/endpoints", list(&config.connect))?;
        set(
            &mut z,
            "scouting/multicast/enabled",
            config.multicast_scouting.to_string(),
        )?;
        let readable = |key: &'static str, path: &std::path::Path| {
            if path.is_file() {
                Ok(format!("{:?}", path.display().to_string()))
            } else {
                Err(NetError::Config {
                    key,
                    reason: format!("{} is not a readable file", path.display()),
                })
            }
        };
        if let Some(tls) = &config.tls {
            let ca = readable("tls.root_ca", &tls.root_ca)?;
            let cert = readable("tls.certificate", &tls.certificate)?;
            let key = readable("tls.private_key", &tls.private_key)?;
            set(&mut z, "transport/link/tls/root_ca_certificate", ca)?;
            set(
                &mut z,
                "transport/link/tls/listen_certificate",
                cert.clone(),
            )?;
            set(&mut z, "transport/link/tls/listen_private_key", key.clone())?;
            set(&mut z, "transport/link/tls/connect_certificate", cert)?;
            set(&mut z, "transport/link/tls/connect_private_key", key)?;
            set(&mut z, "transport/link/tls/enable_mtls", "true".into())?;
            set(
                &mut z,
                "transport/link/tls/verify_name_on_connect",
                tls.verify_name.to_string(),
            )?;
        }
        if let Some(auth) = &config.auth {
            let dict = readable("auth.dictionary_file", &auth.dictionary_file)?;
            set(
                &mut z,
                "transport/auth/usrpwd/user",
                format!("{:?}", auth.user),
            )?;
            set(
                &mut z,
                "transport/auth/usrpwd/password",
                format!("{:?}", auth.password),
            )?;
            set(&mut z, "transport/auth/usrpwd/dictionary_file", dict)?;
        }
        let session = zenoh::open(z).wait().map_err(zerr)?;
        Ok(Node {
            session,
            run_session: new_session(),
            config: config.clone(),
            publishers: HashMap::new(),
            seq: HashMap::new(),
        })
    }

    /// Publishes `payload` stamped `stamp_secs` on its topic, with the next sequence
    /// number of that topic. Returns the message sent.
    ///
    /// # Errors
    /// [`NetError::Zenoh`] when the publisher cannot be declared or the put fails.
    pub fn publish(&mut self, stamp_secs: f64, payload: Payload) -> Result<Message, NetError> {
        let key = Topic::of(&payload).key(&self.config.prefix);
        let seq = self.seq.entry(key.clone()).or_insert(0);
        *seq += 1;
        let msg = Message {
            sender_id: self.config.node_id,
            session: self.run_session,
            seq: *seq,
            stamp_secs,
            payload,
        };
        self.send(&key, &msg)?;
        Ok(msg)
    }

    /// Publishes an agent's goal `g` with this node's id and session and the goal's own
    /// sequence number. Returns the message sent.
    ///
    /// # Errors
    /// As [`Node::publish`].
    pub fn publish_goal(&mut self, g: &GoalMessage) -> Result<Message, NetError> {
        let msg = Message::goal(self.config.node_id, self.run_session, g);
        self.publish_message(&msg)?;
        Ok(msg)
    }

    /// The zenoh session (for the ROS 2 streams on it, [`crate::ros2::node`]).
    #[must_use]
    pub fn zenoh_session(&self) -> &Session {
        &self.session
    }

    /// This run's session number (in the header of every message it publishes).
    #[must_use]
    pub fn session(&self) -> u64 {
        self.run_session
    }

    /// Publishes `msg` as it is (its own sender id, session and sequence number) on its
    /// topic.
    ///
    /// # Errors
    /// As [`Node::publish`].
    pub fn publish_message(&mut self, msg: &Message) -> Result<(), NetError> {
        let key = Topic::of(&msg.payload).key(&self.config.prefix);
        self.send(&key, msg)
    }

    /// Puts `bytes` on the key expression `key` as they are (a ROS 2 CDR message for a
    /// bridge, `dmpc::wire::ros2`), through a publisher kept for that key.
    ///
    /// # Errors
    /// [`NetError::Zenoh`] when the publisher cannot be declared or the put fails.
    pub fn put_bytes(&mut self, key: &str, bytes: Vec<u8>) -> Result<(), NetError> {
        self.publisher(key)?.put(bytes).wait().map_err(zerr)
    }

    /// Subscribes to the key expression `key` (any bytes, not decoded).
    ///
    /// # Errors
    /// [`NetError::Zenoh`] when the subscriber cannot be declared.
    pub fn subscribe_bytes(&self, key: &str) -> Result<RawInbox, NetError> {
        let sub = self
            .session
            .declare_subscriber(key.to_owned())
            .wait()
            .map_err(zerr)?;
        Ok(RawInbox { sub })
    }

    fn send(&mut self, key: &str, msg: &Message) -> Result<(), NetError> {
        self.publisher(key)?
            .put(msg.to_bytes())
            .wait()
            .map_err(zerr)
    }

    fn publisher(&mut self, key: &str) -> Result<&Publisher<'static>, NetError> {
        let p = match self.publishers.entry(key.to_owned()) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(e) => e.insert(
                self.session
                    .declare_publisher(key.to_owned())
                    .congestion_control(if self.config.block_on_congestion {
                        CongestionControl::Block
                    } else {
                        CongestionControl::Drop
                    })
                    .wait()
                    .map_err(zerr)?,
            ),
        };
        Ok(p)
    }

    /// Puts raw bytes on `topic` (for tests of what receivers do with garbage).
    ///
    /// # Errors
    /// [`NetError::Zenoh`] when the put fails.
    pub fn put_raw(&self, topic: Topic, bytes: Vec<u8>) -> Result<(), NetError> {
        self.session
            .put(topic.key(&self.config.prefix), bytes)
            .wait()
            .map_err(zerr)
    }

    /// Subscribes to `topic`.
    ///
    /// # Errors
    /// [`NetError::Zenoh`] when the subscriber cannot be declared.
    pub fn subscribe(&self, topic: Topic) -> Result<Inbox, NetError> {
        let sub = self
            .session
            .declare_subscriber(topic.key(&self.config.prefix))
            .wait()
            .map_err(zerr)?;
        Ok(Inbox::new(sub, &self.config, None))
    }

    /// Subscribes to every topic of this system (`{prefix}/v2/**`), in one inbox that
    /// keeps the arrival order across topics; this node's own messages are left out.
    ///
    /// # Errors
    /// [`NetError::Zenoh`] when the subscriber cannot be declared.
    pub fn subscribe_all(&self) -> Result<Inbox, NetError> {
        let key = format!("{}/v{}/**", self.config.prefix, crate::wire::WIRE_VERSION);
        let sub = self.session.declare_subscriber(key).wait().map_err(zerr)?;
        Ok(Inbox::new(sub, &self.config, Some(self.config.node_id)))
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &NetConfig {
        &self.config
    }
}

/// Payloads arriving on a key expression, undecoded.
pub struct RawInbox {
    sub: Subscriber<FifoChannelHandler<Sample>>,
}

impl std::fmt::Debug for RawInbox {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawInbox").finish_non_exhaustive()
    }
}

impl RawInbox {
    /// Moves every `(key, payload)` that has arrived into `out`, in arrival order.
    pub fn drain(&mut self, out: &mut Vec<(String, Vec<u8>)>) {
        while let Ok(Some(sample)) = self.sub.try_recv() {
            out.push((
                sample.key_expr().as_str().to_owned(),
                sample.payload().to_bytes().into_owned(),
            ));
        }
    }
}

/// Counters of an inbox.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct InboxStats {
    /// Messages decoded and accepted.
    pub accepted: u64,
    /// Payloads that did not decode ([`Message::decode`] failed), or arrived on another
    /// topic's key.
    pub malformed: u64,
    /// Messages from a sender id not in `accept_from`.
    pub unknown_sender: u64,
    /// Messages whose sequence number its stream refused ([`crate::seq`]: duplicates,
    /// replays, beyond the window).
    #[serde(default)]
    pub rejected_seq: u64,
}

/// Messages arriving on one topic.
pub struct Inbox {
    sub: Subscriber<FifoChannelHandler<Sample>>,
    prefix: String,
    accept_from: Vec<u32>,
    own_id: Option<u32>,
    stats: InboxStats,
    windows: HashMap<(u32, Topic), SeqWindow>,
    log: RejectionLog,
}

impl std::fmt::Debug for Inbox {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Inbox")
            .field("accept_from", &self.accept_from)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl Inbox {
    fn new(
        sub: Subscriber<FifoChannelHandler<Sample>>,
        config: &NetConfig,
        own_id: Option<u32>,
    ) -> Self {
        Inbox {
            sub,
            prefix: config.prefix.clone(),
            accept_from: config.accept_from.clone(),
            own_id,
            stats: InboxStats::default(),
            windows: HashMap::new(),
            log: RejectionLog::default(),
        }
    }

    /// Moves every message that has arrived into `out` (in arrival order), dropping and
    /// counting malformed ones and those from unknown senders. Never blocks.
    pub fn drain(&mut self, out: &mut Vec<Message>) {
        while let Ok(Some(sample)) = self.sub.try_recv() {
            self.take(&sample, out);
        }
    }

    /// Waits up to `timeout` for a message, then drains like [`Inbox::drain`]. Returns
    /// whether anything arrived (accepted or not).
    pub fn wait(&mut self, timeout: std::time::Duration, out: &mut Vec<Message>) -> bool {
        match self.sub.recv_timeout(timeout) {
            Ok(Some(sample)) => {
                self.take(&sample, out);
                self.drain(out);
                true
            }
            _ => false,
        }
    }

    fn take(&mut self, sample: &Sample, out: &mut Vec<Message>) {
        let key = sample.key_expr().as_str();
        let m = match Message::decode(&sample.payload().to_bytes()) {
            Err(e) => {
                self.stats.malformed += 1;
                self.log.note("malformed", || format!("on {key}: {e}"));
                return;
            }
            Ok(m) => m,
        };
        let topic = Topic::of(&m.payload);
        if Some(m.sender_id) == self.own_id {
            return;
        }
        if topic.key(&self.prefix) != key {
            self.stats.malformed += 1;
            self.log.note("malformed", || {
                format!("a {} message on {key}", m.payload.kind().1)
            });
            return;
        }
        if !self.accept_from.is_empty() && !self.accept_from.contains(&m.sender_id) {
            self.stats.unknown_sender += 1;
            self.log.note("unknown sender", || {
                format!("sender id {} on {key}", m.sender_id)
            });
            return;
        }
        let window = self.windows.entry((m.sender_id, topic)).or_default();
        match window.offer(m.session, m.seq) {
            Ok(_) => {
                self.stats.accepted += 1;
                out.push(m);
            }
            Err(e) => {
                self.stats.rejected_seq += 1;
                self.log.note("sequence", || {
                    format!(
                        "sender {} session {:016x} on {key}: {e}",
                        m.sender_id, m.session
                    )
                });
            }
        }
    }

    /// The counters.
    #[must_use]
    pub fn stats(&self) -> InboxStats {
        self.stats
    }
}

/// An agent's goal link over zenoh: [`Channel::send`] publishes this agent's goals,
/// [`Channel::receive`] gives the other agent's. Send errors are counted as drops (the
/// agents treat a lost goal like a dropped one).
///
/// A received goal's `stamp_secs` is replaced by its arrival time on the receiver's clock
/// (the `now_secs` of [`Channel::receive`]): the sender's clock is another machine's, so
/// the agents' freshness checks ([`crate::channel::GoalInbox::fresh`]) use relative ages
/// only.
#[derive(Debug)]
pub struct ZenohChannel {
    node: Node,
    inbox: Inbox,
    stats: ChannelStats,
    scratch: Vec<Message>,
}

impl ZenohChannel {
    /// The link of agent `me` on `node`: it subscribes to the other agent's goals.
    ///
    /// # Errors
    /// [`NetError::Zenoh`] when the subscriber cannot be declared.
    pub fn new(node: Node, me: AgentKind) -> Result<Self, NetError> {
        let other = match me {
            AgentKind::Multirotor => AgentKind::Platform,
            AgentKind::Platform => AgentKind::Multirotor,
        };
        let inbox = node.subscribe(Topic::Goal(other))?;
        Ok(ZenohChannel {
            node,
            inbox,
            stats: ChannelStats::default(),
            scratch: Vec::new(),
        })
    }

    /// The inbox's counters (malformed messages, unknown senders).
    #[must_use]
    pub fn inbox_stats(&self) -> InboxStats {
        self.inbox.stats()
    }
}

impl Channel for ZenohChannel {
    fn send(&mut self, _now_secs: f64, msg: GoalMessage) {
        self.stats.sent += 1;
        if self.node.publish_goal(&msg).is_err() {
            self.stats.dropped += 1;
        }
    }

    fn receive(&mut self, now_secs: f64, out: &mut Vec<GoalMessage>) {
        self.scratch.clear();
        self.inbox.drain(&mut self.scratch);
        for m in &self.scratch {
            if let Some(mut g) = m.to_goal() {
                g.stamp_secs = now_secs;
                self.stats.delivered += 1;
                out.push(g);
            }
        }
    }

    fn stats(&self) -> ChannelStats {
        self.stats
    }
}
