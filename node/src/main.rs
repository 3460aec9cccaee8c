//! `vxs-node`: runs an exported DREAMer-VXS model as a ROS 2 node (pure Rust DDS through
//! ros2-client; no ROS installation needed). See docs/deployment.md, "From ROS 2".
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _};
use clap::Parser;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
};
use vxs_node::{Config, Controller, Tick};
use vxs_ros::msg::{LaserScanMsg, Odometry, Twist, TypeName, LASER_SCAN, ODOMETRY, TWIST};
use vxs_runtime::{AlignedBytes, Model, Policy};

/// ROS 2 node: LaserScan (and Odometry, for models that read the map) in, Twist out.
///
/// The DDS domain is ROS_DOMAIN_ID (default 0).
#[derive(Debug, Parser)]
#[command(name = "vxs-node", version, about, long_about = None)]
struct Args {
    /// The exported model (vxs-export).
    #[arg(long, value_name = "FILE.vxs")]
    model: PathBuf,
    /// LaserScan topic (sensor-data QoS: best effort, keep last 5).
    #[arg(long, default_value = "/scan")]
    scan_topic: String,
    /// Odometry topic (read only by models that take the pose).
    #[arg(long, default_value = "/odom")]
    odom_topic: String,
    /// Twist topic the commands go to.
    #[arg(long, default_value = "/cmd_vel")]
    cmd_topic: String,
    /// Largest command rate (Hz); the policy steps at most this often, on the latest scan.
    #[arg(long, default_value_t = 10.0)]
    rate: f64,
    /// Seconds without a scan (or, for map models, odometry) before zero Twists are sent.
    #[arg(long, default_value_t = 0.5)]
    watchdog_s: f64,
    /// Yaw of the laser on the robot (rad, counter-clockwise from the heading).
    #[arg(
        long,
        default_value_t = 0.0,
        allow_hyphen_values = true,
        value_name = "RAD"
    )]
    laser_yaw: f32,
}

/// Time since the node started, for log lines.
fn log(start: Instant, msg: impl std::fmt::Display) {
    eprintln!("vxs-node [{:9.3}] {msg}", start.elapsed().as_secs_f64());
}

fn domain_id() -> anyhow::Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => s
            .trim()
            .parse::<u16>()
            .ok()
            .filter(|&d| d <= 232)
            .ok_or_else(|| anyhow!("ROS_DOMAIN_ID must be an integer in 0..=232 (got {s:?})")),
    }
}

fn topic_name(topic: &str) -> anyhow::Result<Name> {
    Name::parse(topic).map_err(|e| anyhow!("bad topic name {topic:?}: {e:?}"))
}

fn msg_type(t: TypeName) -> MessageTypeName {
    MessageTypeName::new(t.package, t.name)
}

fn run(args: Args) -> anyhow::Result<()> {
    let start = Instant::now();
    let cfg = Config {
        rate_hz: args.rate,
        watchdog_s: args.watchdog_s,
        laser_yaw: args.laser_yaw,
    };
    cfg.validate().map_err(|e| anyhow!(e))?;
    let raw = std::fs::read(&args.model)
        .with_context(|| format!("cannot read {}", args.model.display()))?;
    let bytes = AlignedBytes::from(raw);
    let model = Model::from_bytes(bytes.as_bytes())
        .map_err(|e| anyhow!("{}: not a valid model: {e}", args.model.display()))?;
    let mut workspace = vec![0.0f32; model.workspace_len()];
    let policy = Policy::new(&model, &mut workspace)
        .map_err(|e| anyhow!("{}: {e}", args.model.display()))?;
    let domain = domain_id()?;

    let context = Context::with_options(ContextOptions::new().domain_id(domain))
        .map_err(|e| anyhow!("cannot start DDS: {e:?}"))?;
    let mut node = context
        .new_node(
            NodeName::new("/", "vxs_node").map_err(|e| anyhow!("{e:?}"))?,
            NodeOptions::new(),
        )
        .map_err(|e| anyhow!("cannot create the node: {e:?}"))?;
    // REP 2003 / rclcpp's SensorDataQoS: best effort, volatile, keep last 5.
    let sensor_qos = QosProfile::subscription_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 5 });
    // rclcpp's default for publishers: reliable, volatile, keep last 10.
    let cmd_qos = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 });
    let scan_topic = node
        .create_topic(
            &topic_name(&args.scan_topic)?,
            msg_type(LASER_SCAN),
            &sensor_qos,
        )
        .map_err(|e| anyhow!("topic {}: {e:?}", args.scan_topic))?;
    let scans = node
        .create_subscription::<LaserScanMsg>(&scan_topic, None)
        .map_err(|e| anyhow!("subscription {}: {e:?}", args.scan_topic))?;
    let cmd_topic = node
        .create_topic(&topic_name(&args.cmd_topic)?, msg_type(TWIST), &cmd_qos)
        .map_err(|e| anyhow!("topic {}: {e:?}", args.cmd_topic))?;
    let cmds = node
        .create_publisher::<Twist>(&cmd_topic, None)
        .map_err(|e| anyhow!("publisher {}: {e:?}", args.cmd_topic))?;

    let mut ctl = Controller::new(policy, cfg, 0.0);
    let odoms = if ctl.needs_pose() {
        let t = node
            .create_topic(
                &topic_name(&args.odom_topic)?,
                msg_type(ODOMETRY),
                &sensor_qos,
            )
            .map_err(|e| anyhow!("topic {}: {e:?}", args.odom_topic))?;
        Some(
            node.create_subscription::<Odometry>(&t, None)
                .map_err(|e| anyhow!("subscription {}: {e:?}", args.odom_topic))?,
        )
    } else {
        None
    };
    let arch = model.arch();
    log(
        start,
        format!(
            "{}: {} beams, {}; domain {domain}; {} -> {} at <= {} Hz, watchdog {} s{}",
            args.model.display(),
            arch.beams,
            if ctl.needs_pose() {
                "reads the map (needs odometry)"
            } else {
                "scan only"
            },
            args.scan_topic,
            args.cmd_topic,
            cfg.rate_hz,
            cfg.watchdog_s,
            if ctl.needs_pose() {
                format!(", odometry from {}", args.odom_topic)
            } else {
                String::new()
            }
        ),
    );

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst))
            .map_err(|e| anyhow!("cannot install the Ctrl-C handler: {e}"))?;
    }
    let publish = |t: Twist| {
        if let Err(e) = cmds.publish(t) {
            log(
                start,
                format!("publishing on {} failed: {e:?}", args.cmd_topic),
            );
        }
    };
    let mut steps: u64 = 0;
    let mut was_holding = false;
    while !stop.load(Ordering::SeqCst) {
        // Bounded drains: a flood of messages cannot starve the control tick.
        for _ in 0..64 {
            match scans.take() {
                Ok(Some((msg, _))) => {
                    if let Err(e) = ctl.on_scan(start.elapsed().as_secs_f64(), msg) {
                        log(start, format!("LaserScan skipped: {e}"));
                    }
                }
                Ok(None) => break,
                Err(e) => log(start, format!("malformed LaserScan skipped: {e:?}")),
            }
        }
        if let Some(odoms) = &odoms {
            for _ in 0..64 {
                match odoms.take() {
                    Ok(Some((msg, _))) => {
                        if let Err(e) = ctl.on_odom(start.elapsed().as_secs_f64(), &msg) {
                            log(start, format!("Odometry skipped: {e}"));
                        }
                    }
                    Ok(None) => break,
                    Err(e) => log(start, format!("malformed Odometry skipped: {e:?}")),
                }
            }
        }
        match ctl.tick(start.elapsed().as_secs_f64()) {
            Tick::Idle => {}
            Tick::Drive { twist, action } => {
                if was_holding {
                    log(start, "inputs back: driving");
                    was_holding = false;
                }
                steps += 1;
                if steps == 1 || steps.is_multiple_of(100) {
                    log(
                        start,
                        format!(
                            "step {steps}: v {:.3} m/s, w {:.3} rad/s",
                            action.v, action.w
                        ),
                    );
                }
                publish(twist);
            }
            Tick::Stop { reason, started } => {
                if started {
                    log(
                        start,
                        format!(
                            "watchdog: {reason} for {} s: publishing zero Twist",
                            cfg.watchdog_s
                        ),
                    );
                }
                was_holding = true;
                publish(Twist::default());
            }
            Tick::Failed(e) => log(start, format!("step skipped: {e}")),
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    publish(Twist::default());
    log(
        start,
        format!("stopped after {steps} steps (sent a zero Twist)"),
    );
    // Give the zero command a moment to leave before the participant goes away.
    std::thread::sleep(Duration::from_millis(200));
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vxs-node: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
