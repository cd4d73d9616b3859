//! Replay storage for n + 1 actors that share their experience.
//!
//! With reward sharing every actor learns from every executed step: the transition
//! `(s, a, r, s', terminated, truncated)` is the same for all of them and only the latent action
//! `z_i = T~_i(a; s)` differs. [`SharedReplay`] therefore stores the shared part once, in one ring
//! buffer, and each actor keeps a [`LatentStore`]: the ids of the transitions it has (as runs
//! of consecutive ids) and its own latent for each. Without reward sharing only the chosen
//! actor's store receives the step.
//!
//! Memory: the shared ring holds `2 * obs + act + 1` floats and two flags per step; a prior
//! actor's store holds `act` floats per step it has, and the prior-free actor's none (its latent
//! is the executed action, already in the ring). For FrankaKitchen (obs 59, act 9) that is 514
//! bytes shared and 36 bytes per prior, so n priors and the prior-free actor cost
//! (1 + 0.07 n) times one plain SAC buffer (tested; `apc bench replay` prints it).

use rand::Rng;
use std::collections::VecDeque;

/// One executed step, as every actor sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// Observation before the step.
    pub obs: Vec<f32>,
    /// The executed (real) action.
    pub action: Vec<f32>,
    /// Reward of the step.
    pub reward: f32,
    /// Observation after the step (the final one if the episode ended).
    pub next_obs: Vec<f32>,
    /// The episode ended in a terminal state: no bootstrapping.
    pub terminated: bool,
    /// The episode was cut by a time limit: bootstrap from `next_obs`.
    pub truncated: bool,
}

/// A minibatch for one actor, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// `[len, obs_dim]`
    pub obs: Vec<f32>,
    /// The actor's own (latent) actions, `[len, act_dim]`.
    pub action: Vec<f32>,
    /// `[len]`
    pub reward: Vec<f32>,
    /// `[len, obs_dim]`
    pub next_obs: Vec<f32>,
    /// `[len]`
    pub terminated: Vec<bool>,
    /// `[len]`
    pub truncated: Vec<bool>,
    /// Number of rows.
    pub len: usize,
}

/// The shared ring buffer of transitions; ids are global step counts.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SharedReplay {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// Id the next pushed transition gets.
    next_id: u64,
}

/// Why a transition was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReplayError {
    /// A vector had the wrong length.
    #[error("transition field `{field}` has length {got}, expected {expected}")]
    Shape {
        /// Field name.
        field: &'static str,
        /// Its length.
        got: usize,
        /// The expected length.
        expected: usize,
    },
    /// A value was NaN or infinite.
    #[error("transition field `{field}` holds a non-finite value")]
    NonFinite {
        /// Field name.
        field: &'static str,
    },
}

fn check(field: &'static str, v: &[f32], expected: usize) -> Result<(), ReplayError> {
    if v.len() != expected {
        return Err(ReplayError::Shape {
            field,
            got: v.len(),
            expected,
        });
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(ReplayError::NonFinite { field });
    }
    Ok(())
}

impl SharedReplay {
    /// An empty buffer holding at most `capacity` transitions.
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            obs_dim,
            act_dim,
            capacity,
            obs: Vec::new(),
            next_obs: Vec::new(),
            action: Vec::new(),
            reward: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
            next_id: 0,
        }
    }

    /// Number of transitions held.
    pub fn len(&self) -> usize {
        (self.next_id as usize).min(self.capacity)
    }

    /// Whether nothing is held.
    pub fn is_empty(&self) -> bool {
        self.next_id == 0
    }

    /// Capacity in transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Smallest id still held.
    pub fn oldest_id(&self) -> u64 {
        self.next_id.saturating_sub(self.capacity as u64)
    }

    /// Checks a transition's shapes and values without storing it.
    pub fn validate(&self, t: &Transition) -> Result<(), ReplayError> {
        check("obs", &t.obs, self.obs_dim)?;
        check("action", &t.action, self.act_dim)?;
        check("next_obs", &t.next_obs, self.obs_dim)?;
        check("reward", &[t.reward], 1)
    }

    /// Stores a transition, overwriting the oldest when full; returns its id.
    pub fn push(&mut self, t: &Transition) -> Result<u64, ReplayError> {
        self.validate(t)?;
        let id = self.next_id;
        let slot = (id % self.capacity as u64) as usize;
        if self.reward.len() < self.capacity {
            self.obs.extend_from_slice(&t.obs);
            self.next_obs.extend_from_slice(&t.next_obs);
            self.action.extend_from_slice(&t.action);
            self.reward.push(t.reward);
            self.terminated.push(t.terminated);
            self.truncated.push(t.truncated);
        } else {
            let (o, a) = (self.obs_dim, self.act_dim);
            self.obs[slot * o..(slot + 1) * o].copy_from_slice(&t.obs);
            self.next_obs[slot * o..(slot + 1) * o].copy_from_slice(&t.next_obs);
            self.action[slot * a..(slot + 1) * a].copy_from_slice(&t.action);
            self.reward[slot] = t.reward;
            self.terminated[slot] = t.terminated;
            self.truncated[slot] = t.truncated;
        }
        self.next_id += 1;
        Ok(id)
    }

    /// The transition with `id`, if still held.
    pub fn get(&self, id: u64) -> Option<Transition> {
        if id >= self.next_id || id < self.oldest_id() {
            return None;
        }
        let slot = (id % self.capacity as u64) as usize;
        let (o, a) = (self.obs_dim, self.act_dim);
        Some(Transition {
            obs: self.obs[slot * o..(slot + 1) * o].to_vec(),
            action: self.action[slot * a..(slot + 1) * a].to_vec(),
            reward: self.reward[slot],
            next_obs: self.next_obs[slot * o..(slot + 1) * o].to_vec(),
            terminated: self.terminated[slot],
            truncated: self.truncated[slot],
        })
    }

    /// Releases spare capacity (for measuring memory).
    pub fn shrink_to_fit(&mut self) {
        self.obs.shrink_to_fit();
        self.next_obs.shrink_to_fit();
        self.action.shrink_to_fit();
        self.reward.shrink_to_fit();
        self.terminated.shrink_to_fit();
        self.truncated.shrink_to_fit();
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Id the next pushed transition gets (the number of transitions ever pushed).
    pub fn next_id(&self) -> u64 {
        self.next_id
    }

    /// Bytes held by the stored data (excluding the struct itself).
    pub fn memory_bytes(&self) -> usize {
        4 * (self.obs.capacity() + self.next_obs.capacity() + self.action.capacity())
            + 4 * self.reward.capacity()
            + self.terminated.capacity()
            + self.truncated.capacity()
    }

    /// Uniformly samples `batch_size` of `store`'s transitions (with replacement).
    pub fn sample<R: Rng + ?Sized>(
        &self,
        store: &LatentStore,
        batch_size: usize,
        rng: &mut R,
    ) -> Option<Batch> {
        // Entries the ring has overwritten since the store was last pruned are skipped.
        let first = store.count_below(self.oldest_id());
        let live = store.len() - first;
        if live == 0 {
            return None;
        }
        let o = self.obs_dim;
        let la = store.latent_dim;
        let mut b = Batch {
            obs: Vec::with_capacity(batch_size * o),
            action: Vec::with_capacity(batch_size * la),
            reward: Vec::with_capacity(batch_size),
            next_obs: Vec::with_capacity(batch_size * o),
            terminated: Vec::with_capacity(batch_size),
            truncated: Vec::with_capacity(batch_size),
            len: batch_size,
        };
        for _ in 0..batch_size {
            let k = first + rng.random_range(0..live);
            let id = store.id_at(k);
            let slot = (id % self.capacity as u64) as usize;
            b.obs.extend_from_slice(&self.obs[slot * o..(slot + 1) * o]);
            b.next_obs
                .extend_from_slice(&self.next_obs[slot * o..(slot + 1) * o]);
            if store.uses_actions {
                b.action
                    .extend_from_slice(&self.action[slot * la..(slot + 1) * la]);
            } else {
                b.action.extend(store.latents.range(k * la..(k + 1) * la));
            }
            b.reward.push(self.reward[slot]);
            b.terminated.push(self.terminated[slot]);
            b.truncated.push(self.truncated[slot]);
        }
        Some(b)
    }
}

/// One actor's share of the replay: which transitions it has and its latent action for each.
///
/// The ids are kept as runs of consecutive ids: with reward sharing an actor has every step, so
/// its ids are one run (a new run starts only where a step is missing), and an id costs nothing.
/// An actor whose latents are the executed actions (the prior-free actor: `T` is the identity)
/// is made with [`LatentStore::actions`] and stores no latents; sampling reads the shared ring's
/// action instead.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatentStore {
    latent_dim: usize,
    /// Latents are the shared ring's actions; none are stored here.
    uses_actions: bool,
    /// `(first id, absolute index of its entry)` per run, oldest first.
    runs: VecDeque<(u64, u64)>,
    /// Absolute index of the oldest entry held.
    base: u64,
    /// Absolute index one past the newest entry.
    end: u64,
    latents: VecDeque<f32>,
}

impl LatentStore {
    /// An empty store for latents of `latent_dim`.
    pub fn new(latent_dim: usize) -> Self {
        Self {
            latent_dim,
            uses_actions: false,
            runs: VecDeque::new(),
            base: 0,
            end: 0,
            latents: VecDeque::new(),
        }
    }

    /// An empty store whose latents are the executed actions (of width `act_dim`).
    pub fn actions(act_dim: usize) -> Self {
        Self {
            uses_actions: true,
            ..Self::new(act_dim)
        }
    }

    /// Whether the latents are the shared ring's actions.
    pub fn uses_actions(&self) -> bool {
        self.uses_actions
    }

    /// Number of transitions this actor can learn from.
    pub fn len(&self) -> usize {
        (self.end - self.base) as usize
    }

    /// Whether it has none.
    pub fn is_empty(&self) -> bool {
        self.end == self.base
    }

    /// The id of the `k`-th entry held (0 = oldest).
    fn id_at(&self, k: usize) -> u64 {
        let j = self.base + k as u64;
        let r = self.runs.partition_point(|&(_, start)| start <= j) - 1;
        let (first_id, start) = self.runs[r];
        first_id + (j - start)
    }

    /// Number of entries with an id below `id` (ids increase with the entries).
    fn count_below(&self, id: u64) -> usize {
        let (mut lo, mut hi) = (0, self.len());
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.id_at(mid) < id {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// Records that this actor has transition `id` with latent `z`, forgetting the entries the
    /// shared ring no longer holds (those older than `oldest_id`). Ids must increase. An action
    /// store checks `z`'s width and keeps only the id.
    pub fn push(&mut self, id: u64, z: &[f32], oldest_id: u64) -> Result<(), ReplayError> {
        check("latent", z, self.latent_dim)?;
        self.prune(oldest_id);
        let continues = !self.is_empty() && self.last_id().is_some_and(|last| last + 1 == id);
        if !continues {
            self.runs.push_back((id, self.end));
        }
        self.end += 1;
        if !self.uses_actions {
            self.latents.extend(z.iter().copied());
        }
        Ok(())
    }

    /// Forgets the entries older than `oldest_id` (overwritten in the shared ring).
    pub fn prune(&mut self, oldest_id: u64) {
        if self.is_empty() || self.id_at(0) >= oldest_id {
            return;
        }
        let stale = self.count_below(oldest_id);
        self.base += stale as u64;
        while self.runs.len() > 1 && self.runs[1].1 <= self.base {
            self.runs.pop_front();
        }
        if self.is_empty() {
            self.runs.clear();
        }
        if !self.uses_actions {
            self.latents.drain(..stale * self.latent_dim);
        }
    }

    /// The latent stored for transition `id`, if this actor has it (`None` for an action
    /// store: its latents are [`SharedReplay::get`]'s actions).
    pub fn latent(&self, id: u64) -> Option<Vec<f32>> {
        if self.uses_actions {
            return None;
        }
        let k = self.count_below(id);
        (k < self.len() && self.id_at(k) == id).then(|| {
            self.latents
                .range(k * self.latent_dim..(k + 1) * self.latent_dim)
                .copied()
                .collect()
        })
    }

    /// Whether this actor has transition `id`.
    pub fn contains(&self, id: u64) -> bool {
        let k = self.count_below(id);
        k < self.len() && self.id_at(k) == id
    }

    /// Id of the most recent transition this actor has.
    pub fn last_id(&self) -> Option<u64> {
        (!self.is_empty()).then(|| self.id_at(self.len() - 1))
    }

    /// Bytes held by the stored data.
    pub fn memory_bytes(&self) -> usize {
        16 * self.runs.capacity() + 4 * self.latents.capacity()
    }

    /// Releases spare capacity (for measuring memory).
    pub fn shrink_to_fit(&mut self) {
        self.runs.shrink_to_fit();
        self.latents.shrink_to_fit();
    }
}

/// Replay memory of `actors` actors with reward sharing (every actor stores every step) against
/// one plain SAC buffer of the same capacity, after `2 * capacity` steps (the ring has wrapped
/// and the stores have been pruned).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplayMemory {
    /// Bytes of one SAC buffer (the shared ring alone).
    pub one_buffer: usize,
    /// Bytes of the shared ring plus every actor's latent store.
    pub shared: usize,
}

impl ReplayMemory {
    /// `shared / one_buffer`.
    pub fn ratio(&self) -> f64 {
        self.shared as f64 / self.one_buffer as f64
    }
}

/// Fills the stores and measures them; see [`ReplayMemory`].
pub fn replay_memory(obs: usize, act: usize, actors: usize, capacity: usize) -> ReplayMemory {
    let mut replay = SharedReplay::new(obs, act, capacity);
    let mut stores: Vec<LatentStore> = (0..actors)
        .map(|i| {
            if i == 0 {
                LatentStore::actions(act)
            } else {
                LatentStore::new(act)
            }
        })
        .collect();
    let t = Transition {
        obs: vec![0.0; obs],
        action: vec![0.0; act],
        reward: 0.0,
        next_obs: vec![0.0; obs],
        terminated: false,
        truncated: false,
    };
    for _ in 0..2 * capacity {
        let Ok(id) = replay.push(&t) else { break };
        let oldest = replay.oldest_id();
        for store in &mut stores {
            let _ = store.push(id, &t.action, oldest);
        }
    }
    replay.shrink_to_fit();
    stores.iter_mut().for_each(LatentStore::shrink_to_fit);
    let one_buffer = replay.memory_bytes();
    ReplayMemory {
        one_buffer,
        shared: one_buffer + stores.iter().map(LatentStore::memory_bytes).sum::<usize>(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn step(i: usize) -> Transition {
        Transition {
            obs: vec![i as f32, 0.0],
            action: vec![0.5],
            reward: i as f32,
            next_obs: vec![i as f32 + 1.0, 0.0],
            terminated: i.is_multiple_of(2),
            truncated: false,
        }
    }

    #[test]
    fn push_overwrites_oldest_when_full() {
        let mut r = SharedReplay::new(2, 1, 3);
        for i in 0..5 {
            r.push(&step(i)).unwrap();
        }
        assert_eq!(r.len(), 3);
        assert_eq!(r.oldest_id(), 2);
        assert!(r.get(1).is_none());
        assert_eq!(r.get(4).unwrap().reward, 4.0);
        assert_eq!(r.get(2).unwrap().obs, vec![2.0, 0.0]);
    }

    #[test]
    fn latent_store_forgets_overwritten_transitions() {
        let mut r = SharedReplay::new(2, 1, 3);
        let mut s = LatentStore::new(1);
        for i in 0..6 {
            let id = r.push(&step(i)).unwrap();
            if i % 2 == 0 {
                s.push(id, &[i as f32], r.oldest_id()).unwrap();
            }
        }
        // ids 0, 2, 4 pushed; the ring holds 3..=5, so only 4 is live. Sampling never returns
        // the stale 2 (whose slot now holds 5), even before the store is pruned.
        let b = r.sample(&s, 50, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        assert!(b.reward.iter().all(|&x| x == 4.0), "{:?}", b.reward);
        assert_eq!(b.action, vec![4.0; 50]);
        s.prune(r.oldest_id());
        assert_eq!(s.len(), 1);
        assert_eq!(s.latent(4), Some(vec![4.0]));
        assert_eq!(s.latent(0), None);
    }

    #[test]
    fn sample_pairs_shared_data_with_the_actors_latent() {
        let mut r = SharedReplay::new(2, 1, 100);
        let mut s = LatentStore::new(1);
        for i in 0..10 {
            let id = r.push(&step(i)).unwrap();
            s.push(id, &[10.0 * i as f32], r.oldest_id()).unwrap();
        }
        let b = r.sample(&s, 32, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
        assert_eq!(b.len, 32);
        for k in 0..32 {
            let i = b.reward[k];
            assert_eq!(b.obs[2 * k], i);
            assert_eq!(b.next_obs[2 * k], i + 1.0);
            assert_eq!(b.action[k], 10.0 * i);
            assert_eq!(b.terminated[k], (i as usize).is_multiple_of(2));
        }
    }

    #[test]
    fn bad_transitions_are_refused_with_the_field_named() {
        let mut r = SharedReplay::new(2, 1, 10);
        let mut t = step(0);
        t.obs = vec![1.0];
        assert_eq!(
            r.push(&t),
            Err(ReplayError::Shape {
                field: "obs",
                got: 1,
                expected: 2
            })
        );
        let mut t = step(0);
        t.reward = f32::NAN;
        assert_eq!(r.push(&t), Err(ReplayError::NonFinite { field: "reward" }));
        assert!(r.is_empty());
    }

    #[test]
    fn n_priors_and_the_prior_free_actor_cost_at_most_1_plus_0_1_n_buffers() {
        // FrankaKitchen sizes: obs 59, act 9; every actor stores every step; the ring wraps.
        for priors in [1usize, 2, 4] {
            let m = replay_memory(59, 9, priors + 1, 3000);
            let bound = 1.0 + 0.1 * priors as f64;
            assert!(
                m.ratio() <= bound,
                "{priors} priors: {m:?} is {}x one buffer (bound {bound}x)",
                m.ratio()
            );
        }
    }

    #[test]
    fn ids_with_gaps_are_found_pruned_and_sampled_right() {
        let mut r = SharedReplay::new(2, 1, 10);
        let mut store = LatentStore::new(1);
        let mut held = Vec::new();
        for i in 0..25u64 {
            let id = r.push(&step(i as usize)).unwrap();
            // The actor misses every step whose id is a multiple of 3 or 7.
            if !id.is_multiple_of(3) && !id.is_multiple_of(7) {
                store.push(id, &[id as f32], r.oldest_id()).unwrap();
                held.push(id);
            }
        }
        let live: Vec<u64> = held.into_iter().filter(|&id| id >= r.oldest_id()).collect();
        assert_eq!(store.len(), live.len());
        for id in 0..25u64 {
            assert_eq!(store.contains(id), live.contains(&id), "id {id}");
            assert_eq!(
                store.latent(id),
                live.contains(&id).then(|| vec![id as f32])
            );
        }
        assert_eq!(store.last_id(), live.last().copied());
        let b = r
            .sample(&store, 200, &mut ChaCha8Rng::seed_from_u64(1))
            .unwrap();
        for k in 0..b.len {
            // step(i) has obs [i, 0]; the latent is the id: each row must be a held step.
            let id = b.obs[2 * k] as u64;
            assert!(live.contains(&id), "sampled id {id}");
            assert_eq!(b.action[k], id as f32);
            assert_eq!(b.reward[k], id as f32);
        }
    }

    #[test]
    fn an_action_store_samples_the_executed_actions() {
        let mut r = SharedReplay::new(2, 1, 8);
        let mut store = LatentStore::actions(1);
        for i in 0..5 {
            let mut t = step(i);
            t.action = vec![i as f32 * 0.1];
            let id = r.push(&t).unwrap();
            store.push(id, &t.action, r.oldest_id()).unwrap();
        }
        assert_eq!(store.latent(3), None);
        assert!(store.contains(3));
        let b = r
            .sample(&store, 50, &mut ChaCha8Rng::seed_from_u64(2))
            .unwrap();
        for k in 0..b.len {
            assert!((b.action[k] - b.obs[2 * k] * 0.1).abs() < 1e-6);
        }
    }

    #[test]
    fn replay_memory_figure_counts_the_prior_free_actor_as_free() {
        let one = replay_memory(59, 9, 1, 500);
        let two = replay_memory(59, 9, 2, 500);
        // The prior-free actor alone stores one run of ids: a few bytes, not a few per step.
        assert!(one.shared - one.one_buffer < 64, "{one:?}");
        // One prior adds its 9 latents per step (36 bytes) and a few bytes of id runs.
        let per_step = (two.shared - two.one_buffer) as f64 / 500.0;
        assert!(
            (36.0..37.0).contains(&per_step),
            "{per_step} bytes per step"
        );
        assert!(two.ratio() <= 1.1, "{}", two.ratio());
    }
}
