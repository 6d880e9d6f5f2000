//! An agent's process ([`run_agent`]): what its loop hears from the wire
//! ([`LoopState`]: poses, the peer's goals through the modelled link, the world's clock,
//! the pad's samples), when it steps (lockstep or real time), its periods, and the
//! multirotor's lost-peer policy ([`lost_peer_input`]).

use std::collections::VecDeque;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::agent::{LandingPhase, MultirotorAgent, PlatformAgent, safe_hold_input};
use crate::channel::{AgentKind, Channel, ChannelStats, GoalMessage, SimChannel};
use crate::config::{LostPeerPolicy, TrialConfig};
use crate::liveness::PeerStatus;
use crate::models::multirotor::NX as MR_NX;
use crate::net::{InboxStats, NetConfig};
use crate::sim::{
    Agents, MapChoice, Schedule, SolveTimeSummary, TrialSeeds, build_agents, carrier_state_of,
    multirotor_state_of,
};
use crate::tilt::GpMap;
use crate::wire::{Clock, Command, Message, NodeState, Payload, Pose, Role, TiltSample, Vehicle};

use super::link::{Link, Watch, wait_for};
use super::ros2_glue::{Ros2Config, Ros2Streams, ros_time_secs};
use super::types::{
    DistributedError, PeerEvent, Timing, WORLD_NODE_ID, node_id, other, participating, refuse_sea,
    role_of,
};

/// Real time: the longest an agent waits for the pose of a period due, as a fraction of
/// its period (a quarter: 5 ms of the multirotor's 20 ms).
pub const POSE_WAIT_FRACTION: f64 = 0.25;

/// An agent's online map and the pad's samples not yet applied to it.
struct OnlineLearner {
    map: std::rc::Rc<GpMap>,
    samples: VecDeque<(u64, TiltSample)>,
    applied_through: Option<u64>,
    newest_stamp: f64,
}

impl OnlineLearner {
    /// A learner on `map`, no sample taken yet.
    fn new(map: std::rc::Rc<GpMap>) -> Self {
        Self {
            map,
            samples: VecDeque::new(),
            applied_through: None,
            newest_stamp: f64::NEG_INFINITY,
        }
    }

    /// Replays the simulator's learning of the steps before `step`: each step's sample
    /// (if it arrived), then the reconditioning, in step order.
    fn apply_before(&mut self, step: u64, schedule: &Schedule) {
        let first = self.applied_through.map_or(0, |k| k + 1);
        for k in first..step {
            while let Some(&(s, sample)) = self.samples.front() {
                if s > k {
                    break;
                }
                self.samples.pop_front();
                if s == k && schedule.samples_tilt(k) {
                    self.map
                        .observe(sample.position_m, sample.t_wave_secs, sample.tilt_sq_rad2);
                }
            }
            if schedule.reconditions(k) {
                // A rejected measurement only leaves the map as it was.
                let _ = self.map.recondition();
            }
        }
        if step > first {
            self.applied_through = Some(step - 1);
        }
    }
}

/// What an agent node saw of a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentReport {
    /// Which agent.
    pub agent: AgentKind,
    /// Its solve times.
    pub solves: SolveTimeSummary,
    /// Descents abandoned (multirotor).
    pub aborts: u64,
    /// Why the multirotor gave up landing (it then held until the world ended the trial).
    #[serde(default)]
    pub gave_up: Option<crate::agent::GiveUp>,
    /// Periods in which the peer's goal was stale (multirotor).
    #[serde(default)]
    pub stale_goal_periods: u64,
    /// Trial time landing was first allowed, s (multirotor; NaN if never).
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub landing_allowed_secs: f64,
    /// Trial times at which a descent started (multirotor).
    pub descents_started_secs: Vec<f64>,
    /// `(λ_w, λ_v)` (platform; NaN for the multirotor).
    #[serde(with = "crate::serde_nan::array_nan")]
    pub lambdas: [f64; 2],
    /// The modelled link into this agent (the `[channel]` model).
    pub link: ChannelStats,
    /// Goals the landing logic's inbox rejected.
    pub rejected: u64,
    /// The transport inbox's counters (malformed, unknown senders).
    pub inbox: InboxStats,
    /// The peer and the world lost and back.
    pub events: Vec<PeerEvent>,
    /// Periods stepped.
    pub steps: u64,
    /// Periods commanded by the lost-peer policy (multirotor: land or return) or stopped
    /// (platform) because the peer was lost.
    pub peer_lost_steps: u64,
    /// Lockstep waits for a pose or a goal that ended at the timeout.
    pub waits_timed_out: u64,
    /// Real time: periods that stepped on an older pose, the pose of the period not
    /// arrived within [`POSE_WAIT_FRACTION`] of the period.
    #[serde(default)]
    pub pose_waits_timed_out: u64,
    /// Times the peer's loop was heard under a new session (it restarted), from its
    /// heartbeats and goals only.
    #[serde(default)]
    pub peer_restarts: u64,
}

enum Me {
    Multirotor(Box<MultirotorAgent>),
    Platform(Box<PlatformAgent>),
}

fn forget_peer_goal(me: &mut Me) {
    match me {
        Me::Multirotor(a) => a.forget_peer_goal(),
        Me::Platform(a) => a.forget_peer_goal(),
    }
}

/// Hands the goals delivered by the modelled link to the agent's landing logic; each one
/// its inbox rejects (outside the arena, out of order) is logged.
fn receive_goals(me: &mut Me, goals: &mut Vec<GoalMessage>, log: &mut crate::net::RejectionLog) {
    for g in goals.drain(..) {
        let refused = match me {
            Me::Multirotor(a) => a.receive(&g).err().map(|why| ("platform", why)),
            Me::Platform(a) => a.receive(&g).err().map(|why| ("multirotor", why)),
        };
        if let Some((peer, why)) = refused {
            log.note("goal", || format!("{peer} goal {g:?}: {why:?}"));
        }
    }
}

/// An agent's session (blocking on congestion in lockstep: every message goes out) and
/// its ROS 2 streams, once the world and the peer are heard; it then beats `running`.
fn open_agent_link(
    kind: AgentKind,
    config: &TrialConfig,
    net: &NetConfig,
    lockstep: bool,
    ros2: &Ros2Config,
) -> Result<(Link, Option<Ros2Streams>), DistributedError> {
    let net = &NetConfig {
        block_on_congestion: lockstep,
        ..net.clone()
    };
    let mut link = Link::open(net, role_of(kind), config)?;
    let ros = match kind {
        AgentKind::Platform => Ros2Streams::open(&link.node, "dmpc_platform", ros2, false)?,
        AgentKind::Multirotor => None,
    };
    let peer_role = role_of(other(kind));
    let timeout_secs = config.distributed.startup_timeout_secs;
    wait_for(&mut link, &[Role::World, peer_role], false, timeout_secs)?;
    link.set_state(NodeState::Running);
    Ok((link, ros))
}

/// Runs one agent as its own node until the world finishes; `on_running` is called once
/// the world and the other agent are heard and the agent enters its loop.
///
/// # Errors
/// An invalid configuration, a trial that cannot be set up, a transport failure, the
/// others not heard at start, or the world silent for longer than the start-up timeout.
pub fn run_agent(
    kind: AgentKind,
    config: &TrialConfig,
    map_choice: &MapChoice,
    net: &NetConfig,
    timing: Timing,
    ros2: &Ros2Config,
    on_running: &mut dyn FnMut(),
) -> Result<AgentReport, DistributedError> {
    config.validate()?;
    refuse_sea(config)?;
    let d = &config.distributed;
    let Agents {
        multirotor,
        platform,
        gp_map,
        live_deck: _,
    } = build_agents(config, map_choice)?;
    // Online learning: this agent's copy of the map takes the pad's samples in step order.
    let mut learner = gp_map.filter(|_| config.gp.online).map(OnlineLearner::new);
    let mut me = match kind {
        AgentKind::Multirotor => Me::Multirotor(Box::new(multirotor)),
        AgentKind::Platform => Me::Platform(Box::new(platform)),
    };
    let peer_role = role_of(other(kind));
    let seeds = TrialSeeds::of(config);
    let mut link_in: SimChannel = seeds.channel_to(config, kind);
    let schedule = Schedule::of(config);
    let lockstep = matches!(timing, Timing::Lockstep { .. });
    let (mut link, mut ros) = open_agent_link(kind, config, net, lockstep, ros2)?;
    on_running();

    let mut report = AgentReport::new(kind);
    let mut heard = LoopState::new(kind, lockstep);
    let mut last_t = 0.0;
    let mut lost = LostPeer::default();
    let mut peer_watch = Watch::new(peer_role);
    let mut world_watch = Watch::new(Role::World);
    let mut inbox_buf: Vec<GoalMessage> = Vec::new();
    let mut goal_log = crate::net::RejectionLog::default();

    loop {
        heard.take(
            &mut link,
            &mut link_in,
            learner.as_mut(),
            &schedule,
            &mut report,
        );
        if heard.finished_wall.is_some() {
            // A peer that left may still have goals on the way.
            let peer_in = match link.status(peer_role) {
                PeerStatus::Heard {
                    state: Some(NodeState::Finished),
                    ..
                } => true,
                s => participating(s),
            };
            if heard.leaves(
                &schedule,
                peer_in,
                link.wall(),
                d.peer_timeout_secs,
                &mut report,
            ) {
                break;
            }
            link.beat(last_t)?;
            continue;
        }
        let peer_was_up = peer_watch.up;
        let peer_up = peer_watch.update(&link, last_t, &mut report.events);
        if heard.peer_restarting && participating(link.status(peer_role)) {
            heard.peer_restarting = false;
            heard.wait_goals_from = Some(heard.newest_clock_step + 1);
        }
        if peer_was_up && !peer_up {
            // Lost: nothing it said is acted on any more (no descent on stale goals).
            forget_peer_goal(&mut me);
        }
        if !world_watch.update(&link, last_t, &mut report.events)
            && let PeerStatus::Lost { age_secs } = link.status(Role::World)
            && age_secs > d.startup_timeout_secs
        {
            return Err(DistributedError::WorldLost { secs: age_secs });
        }

        // Which step to take now, if any.
        let step_at = if lockstep {
            heard.lockstep_step(
                &schedule,
                &link,
                peer_up,
                learner.as_ref(),
                d.peer_timeout_secs,
                &mut report,
            )
        } else {
            heard.real_time_step(&schedule, &link, &mut report)
        };

        if let (Some(t), Some((p, _))) = (step_at, heard.pose) {
            last_t = t;
            report.steps += 1;
            if let Some(l) = &mut learner {
                l.apply_before((t / schedule.dt_secs).round() as u64, &schedule);
            }
            link_in.receive(t, &mut inbox_buf);
            let peer_lost = !participating(link.status(peer_role));
            link.set_state(if peer_lost {
                NodeState::Holding
            } else {
                NodeState::Running
            });
            let period = Period {
                t_secs: t,
                pose: &p,
                peer_lost,
            };
            receive_goals(&mut me, &mut inbox_buf, &mut goal_log);
            match &mut me {
                Me::Multirotor(a) => {
                    let wave_offset_secs = seeds.wave_offset_secs;
                    multirotor_period(
                        a,
                        config,
                        wave_offset_secs,
                        &period,
                        &mut lost,
                        &mut link,
                        &mut report,
                    )?;
                }
                Me::Platform(a) => {
                    platform_period(a, &period, &mut link, ros.as_mut(), &mut report)?;
                }
            }
        }
        link.beat(last_t)?;
    }
    // The world beats `finished` until it hears this (or this agent's silence).
    link.set_state(NodeState::Finished);
    link.beat(last_t)?;

    report.finish(&me, &link_in, &link);
    Ok(report)
}

impl AgentReport {
    /// An empty report of `agent` (NaN where nothing happened yet).
    fn new(agent: AgentKind) -> Self {
        Self {
            agent,
            solves: SolveTimeSummary::default(),
            aborts: 0,
            gave_up: None,
            stale_goal_periods: 0,
            landing_allowed_secs: f64::NAN,
            descents_started_secs: Vec::new(),
            lambdas: [f64::NAN; 2],
            link: ChannelStats::default(),
            rejected: 0,
            inbox: InboxStats::default(),
            events: Vec::new(),
            steps: 0,
            peer_lost_steps: 0,
            peer_restarts: 0,
            waits_timed_out: 0,
            pose_waits_timed_out: 0,
        }
    }

    /// The agent's own counters, once its loop ended.
    fn finish(&mut self, me: &Me, link_in: &SimChannel, link: &Link) {
        match me {
            Me::Multirotor(a) => {
                self.solves = SolveTimeSummary::from_stats(a.stats());
                self.aborts = a.aborts();
                (self.gave_up, self.stale_goal_periods) = (a.gave_up(), a.stale_periods());
                self.rejected = a.inbox().rejected_out_of_order + a.inbox().rejected_outside;
            }
            Me::Platform(a) => {
                self.solves = SolveTimeSummary::from_stats(a.stats());
                let (w, v) = a.lambdas();
                self.lambdas = [w, v];
                self.rejected = a.inbox().rejected_out_of_order + a.inbox().rejected_outside;
            }
        }
        self.link = link_in.stats();
        self.inbox = link.inbox.stats();
    }
}

/// What an agent's loop has heard from the wire: its vehicle's newest pose, the peer's
/// goals and session, the world's clock (lockstep: the clock steps still to take; real
/// time: the offset of the world's clock) and when the world finished.
struct LoopState {
    kind: AgentKind,
    lockstep: bool,
    pose: Option<(Pose, f64)>,
    peer_goal_stamp: f64,
    clocks: VecDeque<(Clock, f64)>,
    /// Real time: the world's clock is `local wall − offset`.
    clock_offset: f64,
    next_due: u64,
    /// Real time: the step of the period due and the wall time it was found due, while
    /// its pose is awaited.
    real_time_due: Option<(u64, f64)>,
    /// Goals taken from the wire, numbered in arrival order for the landing logic's inbox.
    goals_taken: u64,
    /// Lockstep: the peer's goals of steps before this one are not waited for: the first
    /// clock step heard (earlier goals were sent before this agent listened: a restarted
    /// agent's first step), then the step after the newest clock heard when a restarted
    /// peer is back in its loop (it did not run the steps it missed).
    wait_goals_from: Option<u64>,
    newest_clock_step: u64,
    /// The peer restarted (its session changed) and has not been heard in its loop
    /// since: not waited for.
    peer_restarting: bool,
    peer_session: Option<u64>,
    /// The wall time the world's `finished` was first heard.
    finished_wall: Option<f64>,
}

impl LoopState {
    fn new(kind: AgentKind, lockstep: bool) -> Self {
        Self {
            kind,
            lockstep,
            pose: None,
            peer_goal_stamp: f64::NEG_INFINITY,
            clocks: VecDeque::new(),
            clock_offset: f64::INFINITY,
            next_due: 0,
            real_time_due: None,
            goals_taken: 0,
            wait_goals_from: None,
            newest_clock_step: 0,
            peer_restarting: false,
            peer_session: None,
            finished_wall: None,
        }
    }

    /// Takes the messages that arrive within 0.5 ms ([`LoopState::take_one`]).
    fn take(
        &mut self,
        link: &mut Link,
        link_in: &mut SimChannel,
        mut learner: Option<&mut OnlineLearner>,
        schedule: &Schedule,
        report: &mut AgentReport,
    ) {
        for (m, _) in link.poll(Duration::from_micros(500)) {
            let wall = link.wall();
            self.take_one(&m, wall, link_in, learner.as_deref_mut(), schedule, report);
        }
    }

    /// Takes one message, received at `wall` (s): a pose, the peer's goal (into
    /// `link_in`, the modelled link), the pad's tilt sample (into `learner`), the clock,
    /// or the world's "finished".
    fn take_one(
        &mut self,
        m: &Message,
        wall: f64,
        link_in: &mut SimChannel,
        learner: Option<&mut OnlineLearner>,
        schedule: &Schedule,
        report: &mut AgentReport,
    ) {
        let peer = other(self.kind);
        let peer_role = role_of(peer);
        let peer_id = node_id(peer_role);
        let my_vehicle = match self.kind {
            AgentKind::Multirotor => Vehicle::Multirotor,
            AgentKind::Platform => Vehicle::Carrier,
        };
        // A restart (a new session; not a peer back after a silence, which ran all
        // along) needs no reset of the goal inbox: goals are renumbered on arrival
        // (below), and the wire's numbers are judged per session by the transport.
        // Only what the peer's loop itself sends (its heartbeats and goals) tells its
        // session: a message this agent ignores (a command under the peer's id, seen
        // through the world's links) changes nothing, or it would stop the lockstep
        // waits for the peer's goals.
        let from_peer_loop = match m.payload {
            Payload::Heartbeat { role, .. } => role == peer_role,
            Payload::Goal { agent, .. } => agent == peer,
            _ => false,
        };
        if m.sender_id == peer_id && from_peer_loop {
            if self.peer_session.is_some_and(|s| s != m.session) {
                self.peer_restarting = true;
                report.peer_restarts += 1;
            }
            self.peer_session = Some(m.session);
        }
        match m.payload {
            Payload::Pose(p) if p.vehicle == my_vehicle && m.sender_id == WORLD_NODE_ID => {
                self.pose = Some((p, m.stamp_secs));
            }
            Payload::Goal { agent, .. } if agent == peer && m.sender_id == peer_id => {
                if let Some(mut g) = m.to_goal() {
                    self.peer_goal_stamp = self.peer_goal_stamp.max(m.stamp_secs);
                    if !self.lockstep {
                        g.stamp_secs = wall - self.clock_offset;
                    }
                    self.goals_taken += 1;
                    g.seq = self.goals_taken;
                    link_in.send(g.stamp_secs, g);
                }
            }
            Payload::TiltSample(sample) if m.sender_id == WORLD_NODE_ID => {
                if let Some(l) = learner {
                    let step = (m.stamp_secs / schedule.dt_secs).round() as u64;
                    l.samples.push_back((step, sample));
                    l.newest_stamp = l.newest_stamp.max(m.stamp_secs);
                }
            }
            Payload::Clock(c) if m.sender_id == WORLD_NODE_ID => {
                if self.lockstep {
                    self.wait_goals_from.get_or_insert(c.step);
                    self.newest_clock_step = self.newest_clock_step.max(c.step);
                    self.clocks.push_back((c, wall));
                } else {
                    self.clock_offset = self.clock_offset.min(wall - c.t_secs);
                }
            }
            Payload::Heartbeat {
                role: Role::World,
                state: NodeState::Finished,
            } if m.sender_id == WORLD_NODE_ID => {
                self.finished_wall.get_or_insert(wall);
            }
            _ => {}
        }
    }

    /// Lockstep: whether the peer's goal of its step `j` has been taken (or is not
    /// awaited: sent before this agent listened, or before a restarted peer was back).
    /// Zenoh delivers one publisher's messages in order, so every earlier goal has been
    /// taken too.
    fn has_peer_goal_of(&self, j: u64, schedule: &Schedule) -> bool {
        self.wait_goals_from.is_some_and(|f| j < f) || self.peer_goal_stamp >= schedule.time_secs(j)
    }

    /// Once the world finished, whether the agent may leave its loop (at wall time
    /// `wall`, s). In lockstep, not before it has taken the peer's goals of every step of
    /// the trial: those of the peer's last due step at or before the newest clock step
    /// heard, whose commands the world waited for before it finished. A goal the peer
    /// sent after this agent's last step reaches it by a path of its own (peer to
    /// peer), which may be slower than the world's "finished"; the in-process trial
    /// counts every goal sent, so the modelled link's `sent` and `dropped` are final only
    /// then. The wait ends early when the peer is not participating (`peer_in`) or is
    /// restarting, and after `timeout_secs` of wall time since "finished" (counted in
    /// `waits_timed_out`). In real time it leaves at once.
    fn leaves(
        &self,
        schedule: &Schedule,
        peer_in: bool,
        wall: f64,
        timeout_secs: f64,
        report: &mut AgentReport,
    ) -> bool {
        let Some(since) = self.finished_wall else {
            return false;
        };
        if !self.lockstep || !peer_in || self.peer_restarting || self.wait_goals_from.is_none() {
            return true;
        }
        let last = schedule.last_due(other(self.kind), self.newest_clock_step);
        if last.is_none_or(|j| self.has_peer_goal_of(j, schedule)) {
            return true;
        }
        if wall - since > timeout_secs {
            report.waits_timed_out += 1;
            return true;
        }
        false
    }

    /// Lockstep: the trial time of the next clock step due to this agent once it is ready
    /// (its pose of that step, the peer's goal it needs unless the peer is down or
    /// restarting, and the pad's samples of the steps before), or once
    /// `peer_timeout_secs` of wall time passed since the clock arrived (counted).
    fn lockstep_step(
        &mut self,
        schedule: &Schedule,
        link: &Link,
        peer_up: bool,
        learner: Option<&OnlineLearner>,
        peer_timeout_secs: f64,
        report: &mut AgentReport,
    ) -> Option<f64> {
        let kind = self.kind;
        while let Some(&(c, arrived)) = self.clocks.front() {
            if !schedule.is_due(kind, c.step) {
                self.clocks.pop_front();
                continue;
            }
            let pose_stamp = schedule.time_secs(schedule.last_sense(c.step));
            let pose_ok = self.pose.is_some_and(|(_, s)| s >= pose_stamp);
            let needed = match kind {
                AgentKind::Multirotor => schedule.last_due(AgentKind::Platform, c.step),
                AgentKind::Platform => c
                    .step
                    .checked_sub(1)
                    .and_then(|j| schedule.last_due(AgentKind::Multirotor, j)),
            };
            let goal_ok = !peer_up
                || self.peer_restarting
                || needed.is_none_or(|j| self.has_peer_goal_of(j, schedule));
            // The pad's samples of the steps before this one (taken after their steps).
            let samples_ok = learner.is_none_or(|l| {
                c.step.checked_sub(1).is_none_or(|j| {
                    l.newest_stamp >= schedule.time_secs(schedule.last_tilt_sample(j))
                })
            });
            let ready = pose_ok && goal_ok && samples_ok;
            let timed_out = link.wall() - arrived > peer_timeout_secs;
            if ready || timed_out {
                if !ready {
                    report.waits_timed_out += 1;
                }
                self.clocks.pop_front();
                return Some(c.t_secs);
            }
            return None;
        }
        None
    }

    /// Real time: the world's time now once a period of this agent is due by it (once the
    /// clock's offset is known) and the pose of that period is here: the pose measured on
    /// the last sensing step at or before the period's step, as in lockstep. The world
    /// sends it at that step, so it arrives a moment after the period is due, and an
    /// agent that stepped at once would often plan from the pose one sensing period older
    /// (seen on the hardware dry run, whose poses come at the multirotor's period: every
    /// other descent step planned from a state 20 ms old, and touchdowns reached
    /// 0.55 m/s against 0.37 m/s in lockstep). It waits for that pose at most
    /// [`POSE_WAIT_FRACTION`] of its period, then steps on the newest pose it has
    /// (counted in `pose_waits_timed_out`).
    fn real_time_step(
        &mut self,
        schedule: &Schedule,
        link: &Link,
        report: &mut AgentReport,
    ) -> Option<f64> {
        if !self.clock_offset.is_finite() {
            return None;
        }
        let wall = link.wall();
        let now = wall - self.clock_offset;
        let i_now = (now / schedule.dt_secs).floor().max(0.0) as u64;
        if self.next_due > i_now {
            return None;
        }
        let (i_due, due_wall) = *self.real_time_due.get_or_insert((i_now, wall));
        let sensed_secs = schedule.time_secs(schedule.last_sense(i_due));
        let pose_ok = self.pose.is_some_and(|(_, s)| s >= sensed_secs);
        let waited_out = wall - due_wall > POSE_WAIT_FRACTION * schedule.period_secs(self.kind);
        if !(pose_ok || waited_out) {
            return None;
        }
        if !pose_ok {
            report.pose_waits_timed_out += 1;
        }
        self.real_time_due = None;
        self.next_due = schedule.next_due(self.kind, i_now + 1);
        Some(now)
    }
}

/// One period of an agent's loop: its trial time, its vehicle's pose, and whether the
/// peer is lost.
struct Period<'a> {
    t_secs: f64,
    pose: &'a Pose,
    peer_lost: bool,
}

/// Since when the peer has been lost, and where the multirotor was then.
#[derive(Default)]
struct LostPeer {
    since: Option<f64>,
    point: Option<[f64; 3]>,
}

/// The multirotor's period: its solve, the lost-peer policy, its goal and its command.
fn multirotor_period(
    a: &mut MultirotorAgent,
    config: &TrialConfig,
    wave_offset_secs: f64,
    period: &Period<'_>,
    lost: &mut LostPeer,
    link: &mut Link,
    report: &mut AgentReport,
) -> Result<(), DistributedError> {
    let d = &config.distributed;
    let t = period.t_secs;
    let x = multirotor_state_of(period.pose);
    let before = a.phase();
    let dec = a.step(t, t + wave_offset_secs, &x);
    if dec.phase == LandingPhase::Descent && before == LandingPhase::Approach {
        report.descents_started_secs.push(t);
        if report.landing_allowed_secs.is_nan() {
            report.landing_allowed_secs = t;
        }
    }
    let mut input = dec.input;
    if period.peer_lost {
        let since = *lost.since.get_or_insert(t);
        let point = *lost.point.get_or_insert([x[0], x[1], x[2]]);
        if d.lost_peer != LostPeerPolicy::Hold && t - since >= d.lost_peer_hold_secs {
            input = lost_peer_input(config, &x, point, t - since, a.hold_above_deck_m());
            report.peer_lost_steps += 1;
        }
    } else {
        *lost = LostPeer::default();
    }
    link.node.publish_goal(&dec.message)?;
    link.publish(
        t,
        Payload::Command(Command::Multirotor {
            roll_rad: input[0],
            pitch_rad: input[1],
            yaw_rate_rad_s: 0.0,
            thrust_mps2: input[2],
        }),
    )
}

/// The platform's period: its solve (stopped while the peer is lost), its goal and its
/// command (with its ROS 2 copy).
fn platform_period(
    a: &mut PlatformAgent,
    period: &Period<'_>,
    link: &mut Link,
    ros2: Option<&mut Ros2Streams>,
    report: &mut AgentReport,
) -> Result<(), DistributedError> {
    let t = period.t_secs;
    let dec = a.step(t, &carrier_state_of(period.pose));
    let input = if period.peer_lost {
        report.peer_lost_steps += 1;
        [0.0; 2]
    } else {
        dec.input
    };
    link.node.publish_goal(&dec.message)?;
    let command = Command::Carrier {
        v_mps: input[0],
        omega_rad_s: input[1],
    };
    link.publish(t, Payload::Command(command))?;
    if let Some(r) = ros2 {
        r.command(&command, ros_time_secs())?;
    }
    Ok(())
}

/// The multirotor's command under the lost-peer policy once it has held for
/// `lost_peer_hold_secs` (`held_secs` after the platform was lost at `point`), about the
/// holding altitude `z_h = z_d + hold_above_deck_m`: `land` descends in place at
/// `v_l = land_speed_m_s` (the altitude reference `max(z_h − v_l (held − hold_secs), −1)`,
/// vertical speed `−v_l`); `return` flies over the start position at `z_h`; `hold` (not
/// called: the MPC holds) keeps the point at `z_h`. All through [`safe_hold_input`].
///
/// `hold_above_deck_m` is the agent's own holding altitude of this period
/// ([`MultirotorAgent::hold_above_deck_m`], [`crate::landing::holding_altitude_m`]):
/// `max(h_d + 0.02, l_f + ½ s sin φ̄ + c_d)` with `φ̄` the largest tilt its map predicts at
/// the landing location over the horizon. The agent keeps stepping while the peer is lost,
/// so this is recomputed every period, and it is the altitude its MPC and its safe action
/// held until the policy took over: over a deck steeper than 11.5° the feet stay `c_d`
/// above the pad's raised edge, not `h_d + 0.02 − l_f` above its centre.
fn lost_peer_input(
    config: &TrialConfig,
    x: &[f64; MR_NX],
    point: [f64; 3],
    held_secs: f64,
    hold_above_deck_m: f64,
) -> [f64; 3] {
    let d = &config.distributed;
    let mc = &config.multirotor;
    let z_hold = config.platform.deck_height_m + hold_above_deck_m;
    match d.lost_peer {
        LostPeerPolicy::Hold => {
            safe_hold_input(&mc.model, x, Some([point[0], point[1]]), [z_hold, 0.0, 0.0])
        }
        LostPeerPolicy::Return => safe_hold_input(
            &mc.model,
            x,
            Some([mc.start_m[0], mc.start_m[1]]),
            [z_hold, 0.0, 0.0],
        ),
        LostPeerPolicy::Land => {
            let descended = d.land_speed_m_s * (held_secs - d.lost_peer_hold_secs).max(0.0);
            let z_ref = (z_hold - descended).max(-1.0);
            safe_hold_input(
                &mc.model,
                x,
                Some([point[0], point[1]]),
                [z_ref, -d.land_speed_m_s, 0.0],
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::types::{MULTIROTOR_NODE_ID, test_message as msg};
    use super::*;

    fn multirotor_goal(seq: u64, t: f64) -> Message {
        let payload = Payload::Goal {
            agent: AgentKind::Multirotor,
            goal_m: [0.1, 0.2, 0.3],
            landing_possible: false,
        };
        msg(MULTIROTOR_NODE_ID, seq, t, payload)
    }

    fn finished(t: f64) -> Message {
        let payload = Payload::Heartbeat {
            role: Role::World,
            state: NodeState::Finished,
        };
        msg(WORLD_NODE_ID, 1, t, payload)
    }

    /// The platform's loop state fed, as in lockstep, the world's clocks of steps
    /// `0..=last` and the multirotor's goal of each of its due steps, except the goals of
    /// the steps after `goals_through`. Returns the state, its modelled link and the goals
    /// fed.
    fn platform_heard(
        schedule: &Schedule,
        last: u64,
        goals_through: u64,
    ) -> (LoopState, SimChannel, u64) {
        let config = TrialConfig::default();
        let mut link_in = TrialSeeds::of(&config).channel_to(&config, AgentKind::Platform);
        let mut heard = LoopState::new(AgentKind::Platform, true);
        let mut report = AgentReport::new(AgentKind::Platform);
        let mut goals = 0;
        for i in 0..=last {
            let t = schedule.time_secs(i);
            let due = [AgentKind::Multirotor, AgentKind::Platform].map(|a| schedule.is_due(a, i));
            if due.contains(&true) {
                let clock = Payload::Clock(Clock {
                    step: i,
                    t_secs: t,
                    dt_secs: schedule.dt_secs,
                });
                let m = msg(WORLD_NODE_ID, i + 1, t, clock);
                heard.take_one(&m, 0.0, &mut link_in, None, schedule, &mut report);
            }
            if due[0] && i <= goals_through {
                goals += 1;
                let m = multirotor_goal(goals, t);
                heard.take_one(&m, 0.0, &mut link_in, None, schedule, &mut report);
            }
        }
        (heard, link_in, goals)
    }

    /// The last step, at or before `i`, on which only the multirotor is due.
    fn multirotor_only_step(schedule: &Schedule, i: u64) -> u64 {
        (1..=i)
            .rev()
            .find(|&k| {
                schedule.is_due(AgentKind::Multirotor, k)
                    && !schedule.is_due(AgentKind::Platform, k)
            })
            .unwrap()
    }

    #[test]
    fn an_agent_leaves_only_with_every_goal_the_peer_sent_in_the_trial() {
        let schedule = Schedule::of(&TrialConfig::default());
        // The trial ends on a step where only the multirotor ran: its goal of that step
        // was never awaited by the platform, and here it arrives after the world's
        // "finished" (the multirotor's direct link slower than the world's).
        let last = multirotor_only_step(&schedule, 300);
        let before = schedule.last_due(AgentKind::Multirotor, last - 1).unwrap();
        let (mut heard, mut link_in, goals) = platform_heard(&schedule, last, before);
        let mut report = AgentReport::new(AgentKind::Platform);
        let t_end = schedule.time_secs(last + 1);
        heard.take_one(
            &finished(t_end),
            10.0,
            &mut link_in,
            None,
            &schedule,
            &mut report,
        );
        assert_eq!(link_in.stats().sent, goals);
        assert!(!heard.leaves(&schedule, true, 10.0, 0.5, &mut report));
        assert!(!heard.leaves(&schedule, true, 10.4, 0.5, &mut report));
        // The last goal arrives: now every goal the multirotor sent is counted.
        let m = multirotor_goal(goals + 1, schedule.time_secs(last));
        heard.take_one(&m, 10.4, &mut link_in, None, &schedule, &mut report);
        assert!(heard.leaves(&schedule, true, 10.4, 0.5, &mut report));
        let expected = (0..=last)
            .filter(|&i| schedule.is_due(AgentKind::Multirotor, i))
            .count() as u64;
        assert_eq!(link_in.stats().sent, expected);
        assert_eq!(expected, goals + 1);
        assert_eq!(report.waits_timed_out, 0);
    }

    #[test]
    fn an_agent_waits_for_the_peers_last_goal_at_most_the_peer_timeout() {
        let schedule = Schedule::of(&TrialConfig::default());
        let last = multirotor_only_step(&schedule, 300);
        let before = schedule.last_due(AgentKind::Multirotor, last - 1).unwrap();
        let (mut heard, mut link_in, _) = platform_heard(&schedule, last, before);
        let mut report = AgentReport::new(AgentKind::Platform);
        assert!(!heard.leaves(&schedule, true, 10.0, 0.5, &mut report));
        heard.take_one(
            &finished(1.0),
            10.0,
            &mut link_in,
            None,
            &schedule,
            &mut report,
        );
        // The goal never comes: the agent leaves once 0.5 s of wall time have passed
        // since "finished", and counts a timed-out wait.
        assert!(!heard.leaves(&schedule, true, 10.5, 0.5, &mut report));
        assert_eq!(report.waits_timed_out, 0);
        assert!(heard.leaves(&schedule, true, 10.51, 0.5, &mut report));
        assert_eq!(report.waits_timed_out, 1);
        // A peer out of the loop, or restarting, is not waited for.
        let mut report = AgentReport::new(AgentKind::Platform);
        assert!(heard.leaves(&schedule, false, 10.0, 0.5, &mut report));
        heard.peer_restarting = true;
        assert!(heard.leaves(&schedule, true, 10.0, 0.5, &mut report));
        assert_eq!(report.waits_timed_out, 0);
    }

    #[test]
    fn with_every_goal_taken_or_in_real_time_an_agent_leaves_at_finished() {
        let schedule = Schedule::of(&TrialConfig::default());
        let last = multirotor_only_step(&schedule, 300);
        let (mut heard, mut link_in, goals) = platform_heard(&schedule, last, last);
        let mut report = AgentReport::new(AgentKind::Platform);
        heard.take_one(
            &finished(1.0),
            10.0,
            &mut link_in,
            None,
            &schedule,
            &mut report,
        );
        assert!(heard.leaves(&schedule, true, 10.0, 0.5, &mut report));
        assert_eq!(link_in.stats().sent, goals);
        let mut real_time = LoopState::new(AgentKind::Platform, false);
        assert!(!real_time.leaves(&schedule, true, 10.0, 0.5, &mut report));
        real_time.take_one(
            &finished(1.0),
            10.0,
            &mut link_in,
            None,
            &schedule,
            &mut report,
        );
        assert!(real_time.leaves(&schedule, true, 10.0, 0.5, &mut report));
        assert_eq!(report.waits_timed_out, 0);
    }

    /// The lost-peer hold over a steep deck: the harsh wave at the start (the origin)
    /// pitches the pad by up to `8 · 3.5 = 28°`, so its edge rises up to
    /// `½ s sin 28° = 0.117 m`, beyond what the literal `z_d + h_d + 0.02` clears
    /// (`0.18 − l_f = 0.15 m` of feet height: 0.033 m above that edge). The multirotor
    /// keeps stepping while the platform is lost, as in [`multirotor_period`], the
    /// `return` policy flies it over its start with [`lost_peer_input`], and the model
    /// integrates each command for a period. The feet's clearance above the pad's raised
    /// edge `z − l_f − (z_d + ½ s sin φ(t))`, with `φ(t)` the wave's true tilt at the
    /// vehicle, then stays near `c_d = 0.1 m`.
    #[test]
    fn the_lost_peer_hold_keeps_the_feet_clear_of_a_steep_decks_raised_edge() {
        use crate::tilt::{TiltMap, WaveModel};
        let mut config = TrialConfig::default();
        config.distributed.lost_peer = LostPeerPolicy::Return;
        let mc = config.multirotor.clone();
        let (z_d, side) = (config.platform.deck_height_m, 0.5);
        let wave = WaveModel::harsh();
        let map: std::rc::Rc<dyn TiltMap> = std::rc::Rc::new(wave);
        let mut a = MultirotorAgent::new(
            &mc,
            crate::strategy::Strategy::Proposed,
            z_d,
            side,
            1.5,
            Some(map),
        )
        .unwrap();
        let dt = mc.mpc.dt_secs;
        let mut x = [0.0; MR_NX];
        x[2] = z_d + mc.holding_height_m + crate::landing::HOLDING_MARGIN_M;
        let point = [x[0], x[1], x[2]];
        let (mut lowest, mut highest_edge) = (f64::INFINITY, 0.0_f64);
        let steps = (6.0 / dt).round() as u32;
        for k in 0..steps {
            let t = dt * f64::from(k);
            a.step(t, t, &x);
            let u = lost_peer_input(&config, &x, point, t, a.hold_above_deck_m());
            let mut next = [0.0; MR_NX];
            mc.model.step(&x, &u, dt, &mut next);
            x = next;
            let edge = z_d + 0.5 * side * wave.tilt_rad(x[0], t + dt).sin();
            highest_edge = highest_edge.max(edge - z_d);
            // After the climb from the literal altitude (PD time constant ~1 s).
            if t >= 2.0 {
                lowest = lowest.min(x[2] - mc.feet_offset_m - edge);
            }
        }
        assert!(
            (highest_edge - 0.25 * 28.0_f64.to_radians().sin()).abs() < 2e-3,
            "the deck's edge rises {highest_edge} m"
        );
        assert!(
            lowest >= 0.08,
            "the feet came within {lowest} m of the pad's raised edge (c_d = {} m)",
            mc.deck_clearance_m
        );
    }
}
