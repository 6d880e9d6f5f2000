//! `dmpc-cli world`, `dmpc-cli agent multirotor|platform` and `dmpc-cli run
//! --distributed`: the simulated world and each agent as its own process, over zenoh
//! (`dmpc::distributed`, feature `zenoh` of dmpc-cli).

use std::path::{Path, PathBuf};

use anyhow::Result;
#[cfg(feature = "zenoh")]
use anyhow::{Context, bail};
use clap::ValueEnum;

use crate::trial_args::TrialArgs;

/// Which agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AgentArg {
    /// The multirotor's MPC and landing logic.
    Multirotor,
    /// The platform's MPC (the carrier and the pad's goal).
    Platform,
}

/// Where a node listens and whom it connects to.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct NetArgs {
    /// Key prefix shared by the three nodes of one system (keys are `{prefix}/v2/...`).
    #[arg(long, default_value = "dmpc")]
    pub prefix: String,
    /// zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// zenoh endpoint of another node to connect to, e.g. `tcp/192.168.1.20:7447`
    /// (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Also find peers by UDP multicast scouting (off: only the endpoints given).
    #[arg(long)]
    pub multicast: bool,
    /// Mutual TLS (with `tls/HOST:PORT` endpoints): the certificate authority (PEM) the
    /// other nodes' certificates must be signed by.
    #[arg(long, requires_all = ["tls_cert", "tls_key"])]
    pub tls_root_ca: Option<PathBuf>,
    /// This node's certificate (PEM), signed by the authority.
    #[arg(long, requires = "tls_root_ca")]
    pub tls_cert: Option<PathBuf>,
    /// This node's private key (PEM).
    #[arg(long, requires = "tls_root_ca")]
    pub tls_key: Option<PathBuf>,
    /// User-password authentication: this node's user name.
    #[arg(long, requires_all = ["auth_password_file", "auth_dictionary"])]
    pub auth_user: Option<String>,
    /// A file holding this node's password (first line).
    #[arg(long, requires = "auth_user")]
    pub auth_password_file: Option<PathBuf>,
    /// The `user:password` lines this node accepts from the others.
    #[arg(long, requires = "auth_user")]
    pub auth_dictionary: Option<PathBuf>,
    /// Listen on an endpoint other than loopback (or scout by multicast) without TLS or
    /// authentication: anyone who can reach it can then read and forge every message.
    /// Refused without this flag.
    #[arg(long)]
    pub insecure: bool,
}

#[cfg(feature = "zenoh")]
impl NetArgs {
    /// The network configuration of `role`'s node, checked before any session opens:
    /// the prefix is a key name ([`dmpc::wire::key_name`]; a ROS-style leading `/` is
    /// dropped) and the node is not exposed off loopback without TLS, authentication or
    /// `--insecure` ([`dmpc::net::check_exposure`]).
    ///
    /// # Errors
    /// An invalid prefix, an exposed endpoint, an unreadable password file.
    pub fn config(&self, role: dmpc::wire::Role) -> Result<dmpc::net::NetConfig> {
        let prefix = dmpc::wire::key_name("--prefix", &self.prefix)?;
        let mut net = dmpc::distributed::net_config(
            role,
            &prefix,
            self.listen.clone(),
            self.connect.clone(),
            self.multicast,
        );
        net.insecure = self.insecure;
        if let (Some(ca), Some(cert), Some(key)) =
            (&self.tls_root_ca, &self.tls_cert, &self.tls_key)
        {
            net.tls = Some(dmpc::net::TlsConfig {
                root_ca: ca.clone(),
                certificate: cert.clone(),
                private_key: key.clone(),
                verify_name: true,
            });
        }
        if let (Some(user), Some(pw), Some(dict)) = (
            &self.auth_user,
            &self.auth_password_file,
            &self.auth_dictionary,
        ) {
            let text = crate::files::read_text(pw, crate::files::PASSWORD_BYTES, "password file")?;
            net.auth = Some(dmpc::net::AuthConfig {
                user: user.clone(),
                password: text.lines().next().unwrap_or("").to_owned(),
                dictionary_file: dict.clone(),
            });
        }
        dmpc::net::check_exposure(&net)?;
        Ok(net)
    }
}

/// How the world's time runs.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct TimingArgs {
    /// Follow the wall clock (default: lockstep with the world's published clock,
    /// deterministic and faster than real time).
    #[arg(long)]
    pub real_time: bool,
    /// Lockstep only: at most this many simulated seconds per wall second (0: as fast as
    /// the agents go).
    #[arg(long, default_value_t = 0.0)]
    pub speed: f64,
}

/// The ROS 2 middleware (`--rmw`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RmwArg {
    /// rmw_zenoh.
    Zenoh,
    /// DDS on every interface.
    Dds,
    /// DDS on 127.0.0.1 only.
    DdsLoopback,
}

impl From<RmwArg> for dmpc::ros2::Rmw {
    fn from(a: RmwArg) -> Self {
        match a {
            RmwArg::Zenoh => dmpc::ros2::Rmw::Zenoh,
            RmwArg::Dds => dmpc::ros2::Rmw::Dds,
            RmwArg::DdsLoopback => dmpc::ros2::Rmw::DdsLoopback,
        }
    }
}

/// Arguments of `world`.
#[derive(Debug, clap::Args)]
pub struct WorldArgs {
    /// TOML configuration (the same file for all three nodes).
    pub config: Option<PathBuf>,
    /// The hardware world node: the configuration's `[hw]` table's devices (motion
    /// capture in; Crazyflie, ground robot, pad out) with `run --hw`'s pre-flight,
    /// watchdogs and abort path, driven by the two agent processes.
    #[arg(long, conflicts_with = "ros2_poses")]
    pub hw: bool,
    /// With `--hw`: spawn the pad emulator behind a pseudo-terminal instead of opening
    /// `hw.pad_port` (a dry run without the pad; with the simulated vehicles in lockstep
    /// unless `--real-time`).
    #[arg(long, requires = "hw")]
    pub emulate_pad: bool,
    /// The trial's flags.
    #[command(flatten)]
    pub trial: TrialArgs,
    /// Network.
    #[command(flatten)]
    pub net: NetArgs,
    /// Timing.
    #[command(flatten)]
    pub timing: TimingArgs,
    /// Also publish both poses as ROS 2 `geometry_msgs/PoseStamped` on the topics
    /// `NS/multirotor/pose` and `NS/carrier/pose` (rmw_zenoh's keys, attachments and
    /// liveliness tokens: `ros2 topic echo` on `rmw_zenoh_cpp` shows them), and in
    /// lockstep the sim time on `/clock`.
    #[arg(long, value_name = "NS")]
    pub ros2_poses: Option<String>,
    /// The ROS domain id of the ROS 2 topics (default: `ROS_DOMAIN_ID`, else 0).
    #[arg(long, value_name = "ID")]
    pub ros_domain_id: Option<u32>,
    /// The middleware of the ROS 2 topics: rmw_zenoh (on this node's zenoh network) or
    /// DDS (ROS 2's default; `dds-loopback`: 127.0.0.1 only; dmpc-cli feature `dds`).
    #[arg(long, value_enum, default_value = "zenoh")]
    pub rmw: RmwArg,
    /// Write the world's report (result, 50 Hz trace, events) as JSON to this file.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Print the world's result as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `agent`.
#[derive(Debug, clap::Args)]
pub struct AgentArgs {
    /// Which agent this process runs.
    #[arg(value_enum)]
    pub agent: AgentArg,
    /// TOML configuration (the same file for all three nodes).
    pub config: Option<PathBuf>,
    /// The trial's flags.
    #[command(flatten)]
    pub trial: TrialArgs,
    /// Network.
    #[command(flatten)]
    pub net: NetArgs,
    /// Timing (must match the world's).
    #[command(flatten)]
    pub timing: TimingArgs,
    /// Platform: also publish the carrier's commands as ROS 2 `geometry_msgs/Twist` on
    /// this topic (e.g. `/husky/cmd_vel`), the way rmw_zenoh does.
    #[arg(long, value_name = "TOPIC")]
    pub ros2_cmd_vel: Option<String>,
    /// With `--ros2-cmd-vel`: publish `geometry_msgs/TwistStamped` instead (a Husky on
    /// Jazzy whose controller has `use_stamped_vel`).
    #[arg(long, requires = "ros2_cmd_vel")]
    pub ros2_twist_stamped: bool,
    /// The ROS domain id of the ROS 2 topics (default: `ROS_DOMAIN_ID`, else 0).
    #[arg(long, value_name = "ID")]
    pub ros_domain_id: Option<u32>,
    /// The middleware of the ROS 2 topics: rmw_zenoh (on this node's zenoh network) or
    /// DDS (ROS 2's default; `dds-loopback`: 127.0.0.1 only; dmpc-cli feature `dds`).
    #[arg(long, value_enum, default_value = "zenoh")]
    pub rmw: RmwArg,
    /// Write the agent's report (solves, messages, events) as JSON to this file.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

#[cfg(not(feature = "zenoh"))]
fn missing_feature() -> anyhow::Error {
    anyhow::anyhow!(
        "this dmpc-cli was built without the distributed system: rebuild with \
         `cargo build --release -p dmpc-cli --features zenoh`"
    )
}

/// Runs `world`.
///
/// # Errors
/// A bad configuration, a missing feature, a transport failure or agents not heard.
#[cfg(not(feature = "zenoh"))]
pub fn world(_args: &WorldArgs) -> Result<()> {
    Err(missing_feature())
}

/// Runs `agent`.
///
/// # Errors
/// A bad configuration, a missing feature, a transport failure or peers not heard.
#[cfg(not(feature = "zenoh"))]
pub fn agent(_args: &AgentArgs) -> Result<()> {
    Err(missing_feature())
}

/// Runs `run --distributed`.
///
/// # Errors
/// A bad configuration, a missing feature, or a node that failed.
#[cfg(not(feature = "zenoh"))]
pub fn run_distributed(
    _config: Option<&Path>,
    _trial: &TrialArgs,
    _timing: TimingArgs,
    _attach: &[String],
    _json: bool,
) -> Result<()> {
    Err(missing_feature())
}

/// Runs `run --hw --distributed`.
///
/// # Errors
/// A missing feature.
#[cfg(not(feature = "zenoh"))]
pub fn run_hw_distributed(
    _config: &crate::hwrun::HwTrialConfig,
    _args: &crate::trial_args::RunArgs,
) -> Result<()> {
    Err(missing_feature())
}

#[cfg(feature = "zenoh")]
mod imp {
    use super::*;
    use dmpc::channel::AgentKind;
    use dmpc::distributed::{
        AgentReport, Ros2Config, Timing, WorldReport, merge, run_agent, run_world,
    };
    use dmpc::wire::Role;
    use std::process::{Child, Command, Stdio};
    use std::time::{Duration, Instant};

    fn timing(t: TimingArgs) -> Result<Timing> {
        if !(t.speed.is_finite() && t.speed >= 0.0) {
            bail!("--speed must be a finite number ≥ 0, got {}", t.speed);
        }
        Ok(if t.real_time {
            Timing::RealTime
        } else {
            Timing::Lockstep { speed: t.speed }
        })
    }

    /// `--rmw`, refused before any session when this build has no DDS.
    fn rmw(arg: RmwArg) -> Result<dmpc::ros2::Rmw> {
        if arg != RmwArg::Zenoh && !cfg!(feature = "dds") {
            let name = if arg == RmwArg::Dds {
                "dds"
            } else {
                "dds-loopback"
            };
            bail!("--rmw {name} needs dmpc-cli built with `--features dds`");
        }
        Ok(arg.into())
    }

    /// The ROS domain id: the flag, else `ROS_DOMAIN_ID`, else 0.
    pub(crate) fn domain_id(flag: Option<u32>) -> Result<u32> {
        let env = std::env::var("ROS_DOMAIN_ID").ok();
        Ok(dmpc::ros2::names::domain_id(flag, env.as_deref())?)
    }

    fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
        let text = serde_json::to_string_pretty(value)?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
    }

    /// Runs `world`.
    ///
    /// # Errors
    /// A bad configuration, a transport failure or agents not heard.
    pub fn world(args: &WorldArgs) -> Result<()> {
        if args.hw {
            return hw_world(args);
        }
        let config = crate::trial_args::config_of(args.config.as_deref(), &args.trial)?;
        let net = args.net.config(Role::World)?;
        let ros2 = Ros2Config {
            rmw: rmw(args.rmw)?,
            domain_id: domain_id(args.ros_domain_id)?,
            poses: args
                .ros2_poses
                .as_deref()
                .map(|ns| dmpc::ros2::names::topic("--ros2-poses", ns))
                .transpose()?,
            ..Ros2Config::default()
        };
        let json = args.json;
        let report = run_world(&config, &net, timing(args.timing)?, &ros2, &mut || {
            announce("world", json)
        })?;
        if let Some(path) = &args.report {
            write_json(path, &report)?;
        }
        if args.json {
            println!("{}", serde_json::to_string_pretty(&report.result)?);
        } else {
            print!("{}", crate::trial_args::table(&report.result));
            println!(
                "world: {:.2} s simulated in {:.2} s wall; {} lockstep waits timed out; events: {}",
                report.result.sim_duration_secs,
                report.wall_secs,
                report.waits_timed_out,
                events(&report.events)
            );
        }
        Ok(())
    }

    /// The hardware world node's report (`world --hw --report`).
    #[derive(Debug, serde::Serialize, serde::Deserialize)]
    pub struct HwWorldReport {
        /// The hardware run's result (the agents' solves are in their own reports).
        pub result: crate::hwrun::HwTrialResult,
        /// What the node saw of the agents.
        pub agents: crate::hwrun::remote::RemoteReport,
    }

    /// Runs `world --hw`.
    ///
    /// # Errors
    /// A bad configuration, a schedule off the loop's periods, a failed pre-flight check,
    /// agents not heard.
    fn hw_world(args: &WorldArgs) -> Result<()> {
        let config = crate::hwrun::hw_config_of(args.config.as_deref(), &args.trial)?;
        let simulated = config.hw.simulated();
        if !simulated && args.timing.real_time {
            bail!(
                "--real-time paces the simulated vehicles; real ones run on the real clock anyway"
            );
        }
        // Lockstep only with the simulated vehicles on their own clock.
        let timing = if simulated && !args.timing.real_time {
            timing(args.timing)?
        } else {
            Timing::RealTime
        };
        if timing != Timing::RealTime && args.timing.speed > 0.0 {
            bail!("--speed is not available with --hw (use --real-time to pace it)");
        }
        let net = args.net.config(Role::World)?;
        let json = args.json;
        let mut agents = crate::hwrun::remote::RemoteAgents::new(
            &config,
            &net,
            timing,
            Box::new(move || announce("world", json)),
        )?;
        let result = crate::hwrun::fly(
            &config,
            args.emulate_pad,
            args.timing.real_time,
            &mut agents,
        )?;
        let report = HwWorldReport {
            result,
            agents: agents.report(),
        };
        if let Some(path) = &args.report {
            write_json(path, &report)?;
        }
        if args.json {
            println!("{}", serde_json::to_string_pretty(&report.result)?);
        } else {
            print!("{}", crate::hwrun::table(&report.result));
            let a = &report.agents;
            println!(
                "world --hw: {} carrier commands forwarded, {} commands dropped, {} periods \
                 held for want of a command, {} lockstep waits timed out; events: {}",
                a.carrier_commands,
                a.commands_dropped,
                a.held_periods,
                a.waits_timed_out,
                events(&a.events)
            );
        }
        Ok(())
    }

    /// One line when the node enters its loop (scripts and tests wait for it): on
    /// stdout, or on stderr when stdout is for JSON only (`json`).
    fn announce(name: &str, json: bool) {
        use std::io::Write;
        let line = format!("{name}: running");
        if json {
            let mut err = std::io::stderr().lock();
            let _ = writeln!(err, "{line}");
        } else {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "{line}");
            let _ = out.flush();
        }
    }

    fn events(e: &[dmpc::distributed::PeerEvent]) -> String {
        if e.is_empty() {
            return "none".into();
        }
        e.iter()
            .map(|e| format!("{} {} at t = {:.2} s", e.node, e.event, e.t_secs))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Runs `agent`.
    ///
    /// # Errors
    /// A bad configuration, a transport failure, peers not heard, or a lost world.
    pub fn agent(args: &AgentArgs) -> Result<()> {
        let config = crate::trial_args::config_of(args.config.as_deref(), &args.trial)?;
        let map = crate::trial_args::map_of(&config)?;
        let (kind, role) = match args.agent {
            AgentArg::Multirotor => (AgentKind::Multirotor, Role::Multirotor),
            AgentArg::Platform => (AgentKind::Platform, Role::Platform),
        };
        let net = args.net.config(role)?;
        if args.ros2_cmd_vel.is_some() && kind != AgentKind::Platform {
            bail!("--ros2-cmd-vel is the platform's (it drives the carrier)");
        }
        let ros2 = Ros2Config {
            rmw: rmw(args.rmw)?,
            domain_id: domain_id(args.ros_domain_id)?,
            poses: None,
            cmd_vel: args
                .ros2_cmd_vel
                .as_deref()
                .map(|topic| dmpc::ros2::names::topic("--ros2-cmd-vel", topic))
                .transpose()?,
            cmd_vel_stamped: args.ros2_twist_stamped,
        };
        let report = run_agent(
            kind,
            &config,
            &map,
            &net,
            timing(args.timing)?,
            &ros2,
            &mut || announce(role.name(), false),
        )?;
        if let Some(path) = &args.report {
            write_json(path, &report)?;
        }
        println!(
            "{}: {} periods, solve median {:.0} µs; {} goals in, {} dropped by the link model, \
             {} rejected; {} refused by sequence number, {} malformed and {} from unknown \
             senders dropped; events: {}",
            role.name(),
            report.steps,
            report.solves.median_us,
            report.link.sent,
            report.link.dropped,
            report.rejected,
            report.inbox.rejected_seq,
            report.inbox.malformed,
            report.inbox.unknown_sender,
            events(&report.events)
        );
        Ok(())
    }

    fn free_port() -> Result<u16> {
        let l = std::net::TcpListener::bind("127.0.0.1:0").context("finding a free port")?;
        Ok(l.local_addr()?.port())
    }

    struct Node {
        name: &'static str,
        child: Child,
        report: PathBuf,
        tee: Option<std::thread::JoinHandle<()>>,
    }

    /// Kills the children still running when dropped (an error on the way).
    struct Nodes(Vec<Node>);

    impl Drop for Nodes {
        fn drop(&mut self) {
            for n in &mut self.0 {
                let _ = n.child.kill();
                let _ = n.child.wait();
            }
        }
    }

    /// A fresh scratch directory for one run's configuration, reports and logs.
    fn scratch_dir() -> Result<PathBuf> {
        let dir = std::env::temp_dir().join(format!(
            "dmpc-distributed-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos())
        ));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(dir)
    }

    /// Starts the world (`world_args` after `world`) and the two agents as processes of
    /// this executable on loopback, all on `config_path`, each node with its `flags`
    /// (world, multirotor, platform); waits for all three (the first failure stops the
    /// others) and returns their report files.
    fn run_three(
        dir: &Path,
        config_path: &Path,
        world_args: &[&str],
        flags: [&[String]; 3],
        within_secs: f64,
    ) -> Result<[PathBuf; 3]> {
        let exe = std::env::current_exe().context("locating dmpc-cli")?;
        let prefix = format!("dmpc/run-{}", std::process::id());
        let (world_port, multirotor_port) = (free_port()?, free_port()?);
        let ep = |p: u16| format!("tcp/127.0.0.1:{p}");
        let spawn = |name: &'static str, args: Vec<String>, flags: &[String]| -> Result<Node> {
            let report = dir.join(format!("{name}.json"));
            let stderr = std::fs::File::create(dir.join(format!("{name}.stderr")))?;
            let mut child = Command::new(&exe)
                .args(&args)
                .arg(config_path)
                .args(["--prefix", &prefix])
                .args(flags)
                .arg("--report")
                .arg(&report)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .with_context(|| format!("starting the {name} process"))?;
            let tee = child
                .stderr
                .take()
                .map(|pipe| tee_stderr(name, pipe, stderr));
            Ok(Node {
                name,
                child,
                report,
                tee,
            })
        };
        let s = |v: &[&str]| v.iter().map(|&x| x.to_owned()).collect::<Vec<_>>();
        let mut nodes = Nodes(Vec::new());
        let mut world = s(&["world"]);
        world.extend(s(world_args));
        world.extend(s(&["--listen", &ep(world_port)]));
        nodes.0.push(spawn("world", world, flags[0])?);
        nodes.0.push(spawn(
            "multirotor",
            s(&[
                "agent",
                "multirotor",
                "--listen",
                &ep(multirotor_port),
                "--connect",
                &ep(world_port),
            ]),
            flags[1],
        )?);
        nodes.0.push(spawn(
            "platform",
            s(&[
                "agent",
                "platform",
                "--connect",
                &ep(world_port),
                "--connect",
                &ep(multirotor_port),
            ]),
            flags[2],
        )?);
        let deadline = Instant::now() + Duration::from_secs_f64(within_secs);
        let mut done = [false; 3];
        while !done.iter().all(|&d| d) {
            for (k, n) in nodes.0.iter_mut().enumerate() {
                if done[k] {
                    continue;
                }
                if let Some(status) = n.child.try_wait()? {
                    done[k] = true;
                    if let Some(tee) = n.tee.take() {
                        let _ = tee.join();
                    }
                    if !status.success() {
                        let err = crate::files::read_text(
                            &dir.join(format!("{}.stderr", n.name)),
                            crate::files::RESULT_BYTES,
                            "node's log",
                        )
                        .unwrap_or_default();
                        bail!("the {} process failed ({status}):\n{}", n.name, err.trim());
                    }
                }
            }
            if Instant::now() > deadline {
                bail!(
                    "the distributed trial did not finish in time (logs in {})",
                    dir.display()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok([0, 1, 2].map(|k| nodes.0[k].report.clone()))
    }

    /// Copies a node's stderr, as it comes, line by line to this process's stderr (each
    /// line after `[name] `: its warnings show when they happen) and to `file` (for the
    /// error message if it fails).
    fn tee_stderr(
        name: &'static str,
        pipe: std::process::ChildStderr,
        mut file: std::fs::File,
    ) -> std::thread::JoinHandle<()> {
        use std::io::{BufRead, Write};
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(pipe).lines() {
                let Ok(line) = line else { break };
                let _ = writeln!(file, "{line}");
                eprintln!("[{name}] {line}");
            }
        })
    }

    fn read_report<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
        let text = crate::files::read_text(path, crate::files::RESULT_BYTES, "node's report")?;
        Ok(serde_json::from_str(&text)?)
    }

    /// Runs `run --distributed`: the three nodes as processes of this executable on
    /// loopback, then the trial's result as `run` reports it.
    ///
    /// # Errors
    /// A bad configuration, or a node that failed (its stderr is shown).
    pub fn run_distributed(
        config_file: Option<&Path>,
        trial: &TrialArgs,
        timing_args: TimingArgs,
        attach: &[String],
        json: bool,
    ) -> Result<()> {
        let config = crate::trial_args::config_of(config_file, trial)?;
        timing(timing_args)?;
        let dir = scratch_dir()?;
        let config_path = dir.join("trial.toml");
        std::fs::write(&config_path, config.to_toml()?)?;
        let mut node_flags = vec!["--speed".to_owned(), timing_args.speed.to_string()];
        if timing_args.real_time {
            node_flags.push("--real-time".into());
        }
        for ep in attach {
            node_flags.extend(["--connect".to_owned(), ep.clone()]);
        }
        let within = config.time_limit_secs * if timing_args.real_time { 1.0 } else { 4.0 }
            + 2.0 * config.distributed.startup_timeout_secs
            + 60.0;
        let f = node_flags.as_slice();
        let reports = run_three(&dir, &config_path, &[], [f, f, f], within)?;
        let world: WorldReport = read_report(&reports[0])?;
        let multirotor: AgentReport = read_report(&reports[1])?;
        let platform: AgentReport = read_report(&reports[2])?;
        let result = merge(&world, &multirotor, &platform);
        if json {
            println!("{}", serde_json::to_string_pretty(&result)?);
        } else {
            print!("{}", crate::trial_args::table(&result));
            println!(
                "three processes on loopback ({}): {:.2} s simulated in {:.2} s wall",
                if timing_args.real_time {
                    "real time"
                } else {
                    "lockstep"
                },
                result.sim_duration_secs,
                world.wall_secs
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
        Ok(())
    }

    /// The hardware run's result from the hardware node's and the agents' reports: the
    /// node's, with the agents' solves, messages, descents and the time landing was
    /// allowed.
    #[must_use]
    pub fn merge_hw(
        world: &HwWorldReport,
        multirotor: &AgentReport,
        platform: &AgentReport,
    ) -> crate::hwrun::HwTrialResult {
        let allowed = multirotor.landing_allowed_secs;
        crate::hwrun::HwTrialResult {
            landing_allowed_secs: allowed.is_finite().then_some(allowed),
            descents_aborted: multirotor.aborts,
            multirotor_solves: multirotor.solves.clone(),
            platform_solves: platform.solves.clone(),
            messages_to_platform: platform.link,
            messages_to_multirotor: multirotor.link,
            ..world.result.clone()
        }
    }

    /// Runs `run --hw --distributed`: the hardware world node (`world --hw`) and the two
    /// agents as processes of this executable on loopback, then the result as `run --hw`
    /// reports it.
    ///
    /// # Errors
    /// A node that failed (its stderr is shown).
    pub fn run_hw_distributed(
        config: &crate::hwrun::HwTrialConfig,
        args: &crate::trial_args::RunArgs,
    ) -> Result<()> {
        if args.speed != 0.0 {
            bail!("--speed is not available with --hw (use --real-time to pace it)");
        }
        let dir = scratch_dir()?;
        let config_path = dir.join("trial.toml");
        std::fs::write(&config_path, crate::hwrun::to_toml(config)?)?;
        let real_time = args.real_time || !config.hw.simulated();
        let agent_flags: Vec<String> = if real_time {
            vec!["--real-time".into()]
        } else {
            Vec::new()
        };
        let world_flags: Vec<String> = if args.real_time {
            vec!["--real-time".into()]
        } else {
            Vec::new()
        };
        let world_args: &[&str] = if args.emulate_pad {
            &["--hw", "--emulate-pad"]
        } else {
            &["--hw"]
        };
        let within = config.hw.max_duration_secs * if real_time { 1.5 } else { 4.0 }
            + 2.0 * config.trial.distributed.startup_timeout_secs
            + 60.0;
        let reports = run_three(
            &dir,
            &config_path,
            world_args,
            [&world_flags, &agent_flags, &agent_flags],
            within,
        )?;
        let world: HwWorldReport = read_report(&reports[0])?;
        let multirotor: AgentReport = read_report(&reports[1])?;
        let platform: AgentReport = read_report(&reports[2])?;
        let result = merge_hw(&world, &multirotor, &platform);
        if args.json {
            println!("{}", serde_json::to_string_pretty(&result)?);
        } else {
            print!("{}", crate::hwrun::table(&result));
            println!(
                "the hardware node and two agent processes on loopback ({})",
                if real_time { "real time" } else { "lockstep" }
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
        Ok(())
    }
}

#[cfg(feature = "zenoh")]
pub use imp::{HwWorldReport, agent, merge_hw, run_distributed, run_hw_distributed, world};
