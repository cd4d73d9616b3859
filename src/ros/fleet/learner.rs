//! `apc learn`: the learner in a process of its own, for any number of robots acting in
//! remote mode (`node.learner: remote`, [`super::robot`]). It owns the agent, the replay
//! memory, the update rounds and the checkpoints. Each step that comes on
//! `node.remote.topics.transitions` is checked (the agent spec's hash, the robot's sequence
//! number through the [`Ledger`]: a step stored before is dropped and counted) and stored as a
//! local learner stores it; `apc.update_every` counts the steps of every robot together, and
//! each due round runs `node.updates_per_step` updates. After a round, at most every
//! `node.remote.snapshot_period_ms`, the policy goes out in chunks; every
//! `node.remote.status_period_ms` a heartbeat says, per robot, what is stored and what the
//! newest checkpoint holds. Checkpoints (with the replay memory and the ledger, `robots.json`)
//! are written every `node.checkpoint.every_steps` stored steps and at the end. Every
//! `node.status_period_s` the learner publishes its own TrainingStatus on `/apc_learner/status`
//! and its health on `/diagnostics` (one status for itself, one per robot).

use crate::checkpoint;
use crate::config::Config;
use crate::config::node::TopicConfig;
use crate::fleet::ledger::{Admit, Ledger, Reorder};
use crate::fleet::snapshot::{SnapshotInfo, encode};
use crate::fleet::transition::from_msg;
use crate::msgs::{
    DiagnosticArray, DiagnosticStatus, KeyValue, LearnerStatus, PolicySnapshot, TrainingStatus,
    Transition as TransitionMsg,
};
use crate::ros::health_log::LearnerHealthLog;
use crate::ros::learner::lock;
use crate::ros::{checkpoint_file, io};
use anyhow::{Context as _, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Early steps held per robot (a resend's worth many times over).
const REORDER_LIMIT: usize = 20_000;

/// Steps the link thread holds for the learner's loop at most. A learner slower than its robots
/// (it stores a step only as fast as its update rounds go) leaves the steps beyond it untaken:
/// they are counted, warned about, and sent again by their robots (the heartbeat says they are
/// missing), so the learner's memory stays bounded however far behind it falls; the robots'
/// outboxes (`node.remote.buffer`) hold them meanwhile.
pub const INBOX_LIMIT: usize = 4096;

/// How often at most a learner behind its robots says so.
const FULL_WARN_PERIOD: Duration = Duration::from_secs(10);

/// The ledger's file beside the checkpoint.
pub fn ledger_file(dir: &Path) -> PathBuf {
    dir.join("robots.json")
}

/// What `apc learn` is asked to do.
pub struct LearnOptions {
    /// The run file (the same as the robots').
    pub config: Config,
    /// Checkpoints go to DIR/agent.ckpt.
    pub checkpoint_dir: PathBuf,
    /// Resume from DIR/agent.ckpt (its replay memory and ledger beside it).
    pub resume: Option<PathBuf>,
    /// DDS domain.
    pub domain_id: u16,
    /// DDS Security enclave.
    pub enclave: Option<crate::ros::security::Enclave>,
    /// Stop once this many steps are stored (every robot's, a resumed checkpoint's included).
    pub max_steps: Option<u64>,
    /// Steps the inbox holds at most ([`INBOX_LIMIT`]; smaller in tests).
    pub inbox_limit: usize,
    /// `--health-csv`: a row of counts and memory every this often ([`LearnerHealthLog`]).
    pub health: Option<(PathBuf, Duration)>,
}

/// What the learner did (`apc learn --summary FILE`).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct LearnSummary {
    /// The learner's id.
    pub learner_id: String,
    /// The agent spec's hash.
    pub spec_hash: String,
    /// Steps stored, a resumed checkpoint's included.
    pub steps: u64,
    /// Update rounds done, likewise.
    pub update_rounds: u64,
    /// Snapshots published.
    pub snapshots: u64,
    /// Bytes of one snapshot and its chunks.
    pub snapshot_bytes: u64,
    /// Chunks of one snapshot.
    pub snapshot_chunks: u64,
    /// Steps refused (another spec; the agent refused them).
    pub refused: u64,
    /// Per robot: received, stored, duplicates, missing.
    pub robots: Ledger,
    /// The last checkpoint.
    pub checkpoint: Option<PathBuf>,
    /// The process's CPU time against its wall time.
    #[serde(default)]
    pub cpu: Option<crate::ros::cpu::CpuUse>,
    /// Steps that came while the inbox was full ([`INBOX_LIMIT`]): not taken, their robots send
    /// them again.
    #[serde(default)]
    pub inbox_full: u64,
}

/// What the learner thread tells the link thread for the heartbeat.
#[derive(Clone)]
struct Shared {
    /// The heartbeat but for its stamp and `taken_seq`.
    status: LearnerStatus,
    /// Robots whose early steps wait for lost ones.
    gaps: BTreeSet<String>,
    /// The learner's TrainingStatus but for its stamp (on `/apc_learner/status`).
    training: TrainingStatus,
    /// Every robot's counts, for /diagnostics.
    robots: Ledger,
}

/// The ledger's acknowledgements and the agent's counters into the next heartbeat.
fn publish_acks(
    shared: &Mutex<Shared>,
    ledger: &Ledger,
    agent: &crate::apc::Agent,
    gaps: &BTreeSet<String>,
) {
    let (robot_ids, stored_seq, saved_seq) = ledger.acks();
    let mut s = lock(shared);
    s.status.version = agent.counters().update_rounds;
    s.status.steps = agent.counters().steps;
    s.status.robot_ids = robot_ids;
    s.status.stored_seq = stored_seq;
    s.status.saved_seq = saved_seq;
    s.gaps.clone_from(gaps);
    s.robots.clone_from(ledger);
    let t = &mut s.training;
    t.steps = agent.counters().steps;
    t.actor_names = agent.actor_names();
    t.updates = agent.actors.iter().map(|a| a.sac.updates()).collect();
    t.alpha = agent.actors.iter().map(|a| a.sac.alpha()).collect();
    t.latents_out_of_bound = agent
        .actors
        .iter()
        .map(|a| a.out_of_bound_fraction())
        .collect();
}

/// The newest losses of each actor's update into the learner's TrainingStatus.
fn note_losses(shared: &Mutex<Shared>, stats: &[Option<crate::sac::UpdateStats>]) {
    let mut s = lock(shared);
    let t = &mut s.training;
    t.critic_loss.resize(stats.len(), f64::NAN);
    t.actor_loss.resize(stats.len(), f64::NAN);
    for (i, u) in stats.iter().enumerate() {
        if let Some(u) = u {
            t.critic_loss[i] = f64::from(u.q_loss);
            t.actor_loss[i] = f64::from(u.actor_loss);
        }
    }
}

/// The learner's /diagnostics: `apc_learner: learner` (OK; warm-up or learning, steps, update
/// rounds, snapshot version) and one `apc_learner: robot <id>` per robot (OK; received, stored,
/// duplicates, early, missing; WARN once steps went missing).
fn diagnostics(s: &Shared, learning: bool) -> DiagnosticArray {
    let kv = |k: &str, v: String| KeyValue {
        key: k.into(),
        value: v,
    };
    let mut status = vec![DiagnosticStatus {
        level: crate::ros::diagnostics::OK,
        name: "apc_learner: learner".into(),
        message: format!(
            "`{}` {}",
            s.status.learner_id,
            if learning { "learning" } else { "warm-up" }
        ),
        hardware_id: "/apc_learner".into(),
        values: vec![
            kv("steps", s.status.steps.to_string()),
            kv("update_rounds", s.status.version.to_string()),
            kv("robots", s.robots.robots.len().to_string()),
            kv("spec_hash", s.status.spec_hash.clone()),
        ],
    }];
    for (id, r) in &s.robots.robots {
        status.push(DiagnosticStatus {
            level: if r.missing > 0 {
                crate::ros::diagnostics::WARN
            } else {
                crate::ros::diagnostics::OK
            },
            name: format!("apc_learner: robot {id}"),
            message: if r.missing > 0 {
                format!(
                    "{} steps missing (dropped by the robot's full outbox)",
                    r.missing
                )
            } else {
                "ok".into()
            },
            hardware_id: id.clone(),
            values: vec![
                kv("received", r.received.to_string()),
                kv("stored", r.stored.to_string()),
                kv("duplicates", r.duplicates.to_string()),
                kv("early", r.early.to_string()),
                kv("missing", r.missing.to_string()),
            ],
        });
    }
    DiagnosticArray {
        header: io::wall_header(),
        status,
    }
}

/// Runs the learner until `stop` is set or `max_steps` are stored; a last checkpoint then.
pub fn learn(options: LearnOptions, stop: Arc<AtomicBool>) -> Result<LearnSummary> {
    let config = options.config;
    let r = config.node.remote.clone();
    if config.apc.selector == crate::apc::SelectorKind::Learned {
        bail!(
            "apc learn needs apc.selector: arbitrator (a learned selector is not in a policy snapshot)"
        );
    }
    let spec_hash = crate::fleet::spec::spec_hash(&config)?;
    std::fs::create_dir_all(&options.checkpoint_dir)
        .with_context(|| format!("cannot create {}", options.checkpoint_dir.display()))?;
    let resume = options
        .resume
        .as_deref()
        .map(crate::ros::resume_file)
        .transpose()?;
    let mut ledger = match &options.resume {
        Some(dir) => {
            let f = ledger_file(dir);
            match std::fs::read(&f) {
                Ok(bytes) => serde_json::from_slice::<Ledger>(&bytes)
                    .with_context(|| format!("{}: not a ledger of robots' steps", f.display()))?,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    tracing::warn!(
                        "no {} beside the checkpoint: steps robots send again may be stored twice",
                        f.display()
                    );
                    Ledger::default()
                }
                Err(e) => bail!("cannot read {}: {e}", f.display()),
            }
        }
        None => Ledger::default(),
    };
    let mut agent = crate::ros::learner::build_agent(&config, resume.as_ref(), None)?;
    agent.set_side_by_side(true);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("cannot start the DDS runtime")?;
    let _guard = runtime.enter();
    let (_context, mut node) =
        io::start_node(options.domain_id, "apc_learner", options.enclave.as_ref())?;
    let transitions = io::subscription::<TransitionMsg>(&mut node, &r.topics.transitions)?;
    // A robot killed keeps its readers matched until its lease runs out: these writers never
    // wait for them (a snapshot not sent whole is replaced by the next one, a heartbeat by
    // the next one).
    let snapshots = io::publisher_never_waiting::<PolicySnapshot>(&mut node, &r.topics.snapshot)?;
    let status = io::publisher_never_waiting::<LearnerStatus>(&mut node, &r.topics.learner)?;
    // The learner's own TrainingStatus (as a node's, on its private topic) and /diagnostics.
    let training = io::publisher::<TrainingStatus>(
        &mut node,
        &TopicConfig {
            name: "/apc_learner/status".into(),
            qos: Default::default(),
        },
    )?;
    let diagnostics_pub = io::publisher::<DiagnosticArray>(
        &mut node,
        &TopicConfig {
            name: "/diagnostics".into(),
            qos: Default::default(),
        },
    )?;
    let report_period = Duration::from_secs_f64(config.node.status_period_s);
    let learning_starts = config.apc.learning_starts;
    tracing::info!(
        "learner `{}` on domain {}: agent spec {spec_hash}, actors {:?}, {} steps stored{}; \
         steps on {}, snapshots on {}, heartbeat on {}",
        r.learner_id,
        options.domain_id,
        agent.actor_names(),
        agent.counters().steps,
        if options.resume.is_some() {
            " (resumed)"
        } else {
            ""
        },
        r.topics.transitions.name,
        r.topics.snapshot.name,
        r.topics.learner.name
    );
    let ckpt = checkpoint_file(&options.checkpoint_dir);
    let save = |agent: &crate::apc::Agent, ledger: &mut Ledger| -> Result<()> {
        if config.node.checkpoint.replay {
            checkpoint::save_replay(agent, checkpoint::replay_file(&ckpt))?;
        }
        checkpoint::save(agent, &config.agent_spec(), &ckpt)?;
        // The ledger last: what it says is saved, the checkpoint holds.
        let mut saved = ledger.clone();
        saved.saved();
        crate::atomic_file::write(
            &ledger_file(&options.checkpoint_dir),
            &serde_json::to_vec_pretty(&saved)?,
        )
        .with_context(|| {
            format!(
                "cannot write {}",
                ledger_file(&options.checkpoint_dir).display()
            )
        })?;
        *ledger = saved;
        apc_core::memory::release_free_memory();
        Ok(())
    };
    let clock = crate::ros::cpu::CpuClock::start();
    let mut summary = LearnSummary {
        learner_id: r.learner_id.clone(),
        spec_hash: spec_hash.clone(),
        ..LearnSummary::default()
    };
    // The link thread: steps off the wire into `inbox`, the heartbeat every period, snapshots
    // out; so that neither waits for an update round.
    let shared = Arc::new(Mutex::new(Shared {
        status: LearnerStatus {
            learner_id: r.learner_id.clone(),
            spec_hash: spec_hash.clone(),
            version: agent.counters().update_rounds,
            steps: agent.counters().steps,
            ..LearnerStatus::default()
        },
        gaps: BTreeSet::new(),
        training: TrainingStatus::default(),
        robots: Ledger::default(),
    }));
    publish_acks(&shared, &ledger, &agent, &BTreeSet::new());
    let inbox_limit = options.inbox_limit.max(1);
    let (inbox_tx, inbox) = std::sync::mpsc::sync_channel::<TransitionMsg>(inbox_limit);
    let inbox_full = Arc::new(AtomicU64::new(0));
    let (outbox, snapshot_rx) = std::sync::mpsc::channel::<(SnapshotInfo, Vec<f32>)>();
    let link_stop = Arc::new(AtomicBool::new(false));
    let link = {
        let (shared, link_stop, r) = (shared.clone(), link_stop.clone(), r.clone());
        let inbox_full = inbox_full.clone();
        let learner_id = r.learner_id.clone();
        std::thread::Builder::new()
            .name("apc-learner-link".into())
            .spawn(move || {
                let status_period = Duration::from_millis(r.status_period_ms);
                let mut last_status: Option<Instant> = None;
                let mut last_report: Option<Instant> = None;
                let mut taken: BTreeMap<String, u64> = BTreeMap::new();
                let mut sizes = (0u64, 0u64);
                while !link_stop.load(Ordering::Relaxed) {
                    let mut got = 0;
                    while let Ok(Some((m, _))) = transitions.take() {
                        got += 1;
                        if m.learner_id != learner_id {
                            continue; // another learner's robot
                        }
                        let (robot, seq) = (m.robot_id.clone(), m.seq);
                        match inbox_tx.try_send(m) {
                            Ok(()) => {
                                let t = taken.entry(robot).or_default();
                                *t = (*t).max(seq);
                            }
                            // not taken: the heartbeat leaves it missing, the robot sends it again
                            Err(std::sync::mpsc::TrySendError::Full(_)) => {
                                inbox_full.fetch_add(1, Ordering::Relaxed);
                            }
                            Err(std::sync::mpsc::TrySendError::Disconnected(_)) => return sizes,
                        }
                    }
                    while let Ok((info, values)) = snapshot_rx.try_recv() {
                        let chunks = encode(&info, &values, r.encoding, r.chunk_kib << 10);
                        sizes = (
                            chunks.iter().map(|c| c.data.len() as u64).sum(),
                            chunks.len() as u64,
                        );
                        for c in chunks {
                            if let Err(e) = snapshots.publish(c) {
                                tracing::warn!("a snapshot chunk could not be sent: {e:?}");
                                break;
                            }
                        }
                    }
                    let now = Instant::now();
                    if last_status.is_none_or(|t| now - t >= status_period) {
                        let mut s = lock(&shared).clone();
                        s.status.header = io::wall_header();
                        s.status.taken_seq = s
                            .status
                            .robot_ids
                            .iter()
                            .zip(&s.status.stored_seq)
                            .map(|(id, &stored)| {
                                // a gap waits for lost steps: ask from what is stored
                                if s.gaps.contains(id) {
                                    stored
                                } else {
                                    taken.get(id).copied().unwrap_or(0).max(stored)
                                }
                            })
                            .collect();
                        if last_report.is_none_or(|t| now - t >= report_period) {
                            let learning = s.status.steps >= learning_starts;
                            let _ = diagnostics_pub.publish(diagnostics(&s, learning));
                            let mut t = s.training.clone();
                            t.header = io::wall_header();
                            let _ = training.publish(t);
                            last_report = Some(now);
                        }
                        let _ = status.publish(s.status);
                        last_status = Some(now);
                    }
                    if got == 0 {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
                sizes
            })
            .context("cannot start the learner's link thread")?
    };
    let snapshot_period = Duration::from_millis(r.snapshot_period_ms);
    let mut last_snapshot: Option<Instant> = None;
    let mut rounds_since_snapshot = 0u64;
    let mut since_checkpoint = 0u64;
    let mut warned = BTreeSet::new();
    let mut reorder = Reorder::new(REORDER_LIMIT);
    let every = config.node.checkpoint.every_steps;
    let mut full_reported = (0u64, None::<Instant>);
    let mut health = match &options.health {
        Some((path, period)) => Some((LearnerHealthLog::open(path)?, *period, Instant::now())),
        None => None,
    };
    while !stop.load(Ordering::Relaxed)
        && options.max_steps.is_none_or(|m| agent.counters().steps < m)
    {
        let mut got = 0;
        while got < 64 {
            let Ok(m) = inbox.try_recv() else {
                break;
            };
            got += 1;
            if m.spec_hash != spec_hash {
                summary.refused += 1;
                if warned.insert(format!("spec {}", m.robot_id)) {
                    tracing::error!(
                        "robot `{}` acts with agent spec {}, this learner's is {spec_hash}: its \
                         steps are refused (start both from the same config and priors)",
                        m.robot_id,
                        m.spec_hash
                    );
                }
                continue;
            }
            let (robot, seq) = (m.robot_id.clone(), m.seq);
            match ledger.admit(&robot, seq, m.first_seq, m.oldest_seq) {
                Admit::Duplicate => continue,
                Admit::Early => {
                    // held until the steps before it come (the robot sends them again)
                    reorder.hold(&robot, seq, m);
                    continue;
                }
                Admit::Store => {}
            }
            if warned.insert(format!("robot {robot}")) {
                tracing::info!("robot `{robot}`: first step (number {seq})");
            }
            // this step, then any held ones it lets through
            let mut next = Some((seq, m));
            while let Some((seq, m)) = next.take() {
                let (t, d) = from_msg(m);
                // stored or refused, it is done with: the robot need not send it again
                match agent.observe(&t, &d) {
                    Ok(()) => ledger.stored(&robot, seq),
                    Err(e) => {
                        summary.refused += 1;
                        ledger.refused(&robot, seq);
                        tracing::warn!("robot `{robot}` step {seq} refused by the agent: {e}");
                    }
                }
                since_checkpoint += 1;
                if agent.update_due() {
                    for _ in 0..config.node.updates_per_step {
                        let stats = agent.update();
                        note_losses(&shared, &stats);
                        rounds_since_snapshot += 1;
                    }
                }
                next = reorder.next(&robot, seq);
            }
            if every > 0 && since_checkpoint >= every {
                save(&agent, &mut ledger)?;
                since_checkpoint = 0;
            }
        }
        // once per batch: the acks, and the gaps still open (they wait for lost steps)
        publish_acks(&shared, &ledger, &agent, &reorder.robots());
        let now = Instant::now();
        if rounds_since_snapshot > 0 && last_snapshot.is_none_or(|t| now - t >= snapshot_period) {
            let info = SnapshotInfo {
                learner_id: r.learner_id.clone(),
                spec_hash: spec_hash.clone(),
                version: agent.counters().update_rounds,
                learning: agent.learning(),
                header: io::wall_header(),
            };
            if outbox
                .send((info, agent.policy().learner_params()))
                .is_err()
            {
                bail!("the learner's link thread ended");
            }
            summary.snapshots += 1;
            rounds_since_snapshot = 0;
            last_snapshot = Some(now);
        }
        // A learner behind its robots says so, every 10 s at most.
        let full = inbox_full.load(Ordering::Relaxed);
        if full > full_reported.0 && full_reported.1.is_none_or(|t| now - t >= FULL_WARN_PERIOD) {
            tracing::warn!(
                "the learner is behind its robots: {} step(s) came while its inbox held {inbox_limit} \
                 (it stores a step as fast as its update rounds go); their robots send them again",
                full - full_reported.0
            );
            full_reported = (full, Some(now));
        }
        if let Some((log, period, last)) = &mut health
            && now - *last >= *period
        {
            health_row(log, &agent, summary.snapshots, full);
            *last = now;
        }
        if got == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    summary.inbox_full = inbox_full.load(Ordering::Relaxed);
    // The health log's last row holds the counts the learner stops with (the summary's).
    if let Some((log, _, _)) = &mut health {
        health_row(log, &agent, summary.snapshots, summary.inbox_full);
    }
    link_stop.store(true, Ordering::Relaxed);
    let (bytes, chunks) = link
        .join()
        .map_err(|_| anyhow::anyhow!("the learner's link thread panicked"))?;
    summary.snapshot_bytes = bytes;
    summary.snapshot_chunks = chunks;
    save(&agent, &mut ledger).context("the last checkpoint")?;
    summary.checkpoint = Some(ckpt);
    summary.steps = agent.counters().steps;
    summary.update_rounds = agent.counters().update_rounds;
    summary.robots = ledger;
    summary.cpu = Some(clock.used());
    tracing::info!(
        "learner stops: {} steps stored, {} update rounds, {} snapshots, checkpoint {}",
        summary.steps,
        summary.update_rounds,
        summary.snapshots,
        checkpoint_file(&options.checkpoint_dir).display()
    );
    drop(node);
    runtime.shutdown_timeout(Duration::from_secs(1));
    Ok(summary)
}

/// The health log's row of the learner's counts now; one that cannot be written is warned about.
fn health_row(log: &mut LearnerHealthLog, agent: &crate::apc::Agent, snapshots: u64, full: u64) {
    let c = agent.counters();
    if let Err(e) = log.row([c.steps, c.update_rounds, snapshots, full]) {
        tracing::warn!("the health log: {e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_learner_s_diagnostics_name_each_robot_and_warn_of_missing_steps() {
        let mut robots = Ledger::default();
        for (robot, seq) in [
            ("/r1/apc", 1),
            ("/r1/apc", 2),
            ("/r2/apc", 1),
            ("/r2/apc", 5),
        ] {
            robots.admit(robot, seq, 1, seq);
            robots.stored(robot, seq);
        }
        let s = Shared {
            status: LearnerStatus {
                learner_id: "apc_learner".into(),
                steps: 4,
                ..LearnerStatus::default()
            },
            gaps: BTreeSet::new(),
            training: TrainingStatus::default(),
            robots,
        };
        let d = diagnostics(&s, false);
        let names: Vec<&str> = d.status.iter().map(|x| x.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "apc_learner: learner",
                "apc_learner: robot /r1/apc",
                "apc_learner: robot /r2/apc"
            ]
        );
        assert!(d.status[0].message.contains("warm-up"));
        let levels: Vec<u8> = d.status.iter().map(|x| x.level).collect();
        use crate::ros::diagnostics::{OK, WARN};
        assert_eq!(levels, [OK, OK, WARN], "r2 skipped 2, 3 and 4");
        assert!(d.status[2].message.contains("3 steps missing"));
    }
}
