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
//! are written every `node.checkpoint.every_steps` stored steps and at the end.

use crate::checkpoint;
use crate::config::Config;
use crate::fleet::ledger::{Admit, Ledger, Reorder};
use crate::fleet::snapshot::{SnapshotInfo, encode};
use crate::fleet::transition::from_msg;
use crate::msgs::{Header, LearnerStatus, PolicySnapshot, Time, Transition as TransitionMsg};
use crate::ros::learner::lock;
use crate::ros::{checkpoint_file, io};
use anyhow::{Context as _, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Early steps held per robot (a resend's worth many times over).
const REORDER_LIMIT: usize = 20_000;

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
}

/// What the learner thread tells the link thread for the heartbeat.
#[derive(Clone)]
struct Shared {
    /// The heartbeat but for its stamp and `taken_seq`.
    status: LearnerStatus,
    /// Robots whose early steps wait for lost ones.
    gaps: BTreeSet<String>,
}

fn header() -> Header {
    Header {
        stamp: Time::from_nanos(io::wall_clock_ns()),
        frame_id: String::new(),
    }
}

fn reorder_empty() -> BTreeSet<String> {
    BTreeSet::new()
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
    let resume = match &options.resume {
        Some(dir) => {
            let f = checkpoint_file(dir);
            if !f.exists() {
                bail!(
                    "--resume {}: no checkpoint at {}",
                    dir.display(),
                    f.display()
                );
            }
            Some(f)
        }
        None => None,
    };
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
        Ok(())
    };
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
    }));
    publish_acks(&shared, &ledger, &agent, &reorder_empty());
    let (inbox_tx, inbox) = std::sync::mpsc::channel::<TransitionMsg>();
    let (outbox, snapshot_rx) = std::sync::mpsc::channel::<(SnapshotInfo, Vec<f32>)>();
    let link_stop = Arc::new(AtomicBool::new(false));
    let link = {
        let (shared, link_stop, r) = (shared.clone(), link_stop.clone(), r.clone());
        let learner_id = r.learner_id.clone();
        std::thread::Builder::new()
            .name("apc-learner-link".into())
            .spawn(move || {
                let status_period = Duration::from_millis(r.status_period_ms);
                let mut last_status: Option<Instant> = None;
                let mut taken: BTreeMap<String, u64> = BTreeMap::new();
                let mut sizes = (0u64, 0u64);
                while !link_stop.load(Ordering::Relaxed) {
                    let mut got = 0;
                    while let Ok(Some((m, _))) = transitions.take() {
                        got += 1;
                        if m.learner_id != learner_id {
                            continue; // another learner's robot
                        }
                        let t = taken.entry(m.robot_id.clone()).or_default();
                        *t = (*t).max(m.seq);
                        if inbox_tx.send(m).is_err() {
                            return sizes;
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
                        s.status.header = header();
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
                publish_acks(&shared, &ledger, &agent, &reorder.robots());
                if agent.update_due() {
                    for _ in 0..config.node.updates_per_step {
                        agent.update();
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
        // the gaps still open once the inbox is empty wait for steps that were lost
        publish_acks(&shared, &ledger, &agent, &reorder.robots());
        let now = Instant::now();
        if rounds_since_snapshot > 0 && last_snapshot.is_none_or(|t| now - t >= snapshot_period) {
            let info = SnapshotInfo {
                learner_id: r.learner_id.clone(),
                spec_hash: spec_hash.clone(),
                version: agent.counters().update_rounds,
                learning: agent.learning(),
                header: header(),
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
        if got == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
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
