//! A 2-D point mass pushed by a bounded force towards a goal: PointMaze without the maze.
//! Observation `(x, y, vx, vy)`, action a force in `[-1, 1]^2`, reward `exp(-distance) - 1`
//! per step, success (termination) within `success_radius` of the goal, truncation after
//! `max_steps`.

use super::{Env, EnvError, StepInfo, StepResult};
use crate::flow::DemoSet;
use crate::rng::{normal_vec, stream};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Settings of the point-mass task.
#[derive(Clone, Debug, PartialEq)]
pub struct PointMassConfig {
    /// Goal position.
    pub goal: [f32; 2],
    /// Starts are uniform in `[-start_spread, start_spread]^2`.
    pub start_spread: f32,
    /// The arena is `[-half_size, half_size]^2`, walled.
    pub half_size: f32,
    /// Integration step in seconds.
    pub dt: f32,
    /// Acceleration per unit of action.
    pub force_gain: f32,
    /// Fraction of velocity kept per step.
    pub damping: f32,
    /// Speed limit.
    pub max_speed: f32,
    /// Success radius around the goal.
    pub success_radius: f32,
    /// Episode length limit.
    pub max_steps: usize,
}

impl PointMassConfig {
    /// The task's interface as an agent is built for it: 4 observations (position, velocity),
    /// 2 actions in `[-1, 1]`, episodes of `max_steps`.
    pub fn task(&self) -> crate::task::TaskConfig {
        crate::task::TaskConfig {
            name: "point_mass".into(),
            obs_dim: 4,
            action_dim: 2,
            action_bound: 1.0,
            max_episode_steps: self.max_steps,
        }
    }
}

impl Default for PointMassConfig {
    fn default() -> Self {
        Self {
            goal: [3.0, 3.0],
            start_spread: 0.5,
            half_size: 4.0,
            dt: 0.1,
            force_gain: 10.0,
            damping: 0.9,
            max_speed: 2.0,
            success_radius: 0.5,
            max_steps: 100,
        }
    }
}

/// The point-mass environment.
#[derive(Clone, Debug)]
pub struct PointMass {
    /// Its settings.
    pub config: PointMassConfig,
    pos: [f32; 2],
    vel: [f32; 2],
    steps: usize,
    rng: ChaCha8Rng,
}

impl PointMass {
    /// A new environment whose starts are drawn from `rng`.
    pub fn new(config: PointMassConfig, rng: ChaCha8Rng) -> Self {
        Self {
            config,
            pos: [0.0; 2],
            vel: [0.0; 2],
            steps: 0,
            rng,
        }
    }

    fn obs(&self) -> Vec<f32> {
        vec![self.pos[0], self.pos[1], self.vel[0], self.vel[1]]
    }

    fn distance(&self) -> f32 {
        (self.pos[0] - self.config.goal[0]).hypot(self.pos[1] - self.config.goal[1])
    }

    /// Demonstrations of the scripted expert with Gaussian action noise (std 0.1): the
    /// (state, action) pairs of `episodes` episodes, as a prior or IL would be fitted on.
    pub fn expert_demonstrations(config: &PointMassConfig, episodes: usize, seed: u64) -> DemoSet {
        let mut env = PointMass::new(config.clone(), stream(seed, "demo-env"));
        let mut noise_rng = stream(seed, "demo-noise");
        let mut demos = DemoSet::new(4, 2);
        for _ in 0..episodes {
            let mut obs = env.reset_state();
            loop {
                let noise = normal_vec(&mut noise_rng, 2);
                let a: Vec<f32> = Self::expert_action(config, &obs)
                    .iter()
                    .zip(noise)
                    .map(|(a, n)| (a + 0.1 * n).clamp(-1.0, 1.0))
                    .collect();
                demos.push(&obs, &a);
                let r = env.advance(&a);
                obs = r.obs;
                if r.terminated || r.truncated {
                    break;
                }
            }
        }
        demos
    }

    /// A scripted expert: a saturated PD controller towards the goal.
    pub fn expert_action(config: &PointMassConfig, obs: &[f32]) -> Vec<f32> {
        (0..2)
            .map(|i| (2.0 * (config.goal[i] - obs[i]) - 0.8 * obs[2 + i]).clamp(-1.0, 1.0))
            .collect()
    }
}

impl Env for PointMass {
    fn obs_dim(&self) -> usize {
        4
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn reset(&mut self) -> Result<Vec<f32>, EnvError> {
        Ok(self.reset_state())
    }

    fn step(&mut self, action: &[f32]) -> Result<StepResult, EnvError> {
        if action.len() != 2 || action.iter().any(|a| !a.is_finite()) {
            return Err(EnvError::InvalidAction(format!(
                "expected 2 finite values, got {action:?}"
            )));
        }
        Ok(self.advance(action))
    }
}

impl PointMass {
    fn reset_state(&mut self) -> Vec<f32> {
        let s = self.config.start_spread;
        self.pos = [self.rng.random_range(-s..=s), self.rng.random_range(-s..=s)];
        self.vel = [0.0; 2];
        self.steps = 0;
        self.obs()
    }

    /// One step with a checked action.
    fn advance(&mut self, action: &[f32]) -> StepResult {
        let c = &self.config;
        for (i, a) in action.iter().enumerate() {
            let a = a.clamp(-1.0, 1.0);
            self.vel[i] = (c.damping * self.vel[i] + c.dt * c.force_gain * a)
                .clamp(-c.max_speed, c.max_speed);
            self.pos[i] += c.dt * self.vel[i];
            if self.pos[i].abs() > c.half_size {
                self.pos[i] = self.pos[i].clamp(-c.half_size, c.half_size);
                self.vel[i] = 0.0;
            }
        }
        self.steps += 1;
        let d = self.distance();
        let success = d < self.config.success_radius;
        StepResult {
            obs: self.obs(),
            reward: (-d).exp() - 1.0,
            terminated: success,
            truncated: !success && self.steps >= self.config.max_steps,
            info: StepInfo { success },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(
        env: &mut PointMass,
        policy: impl Fn(&[f32], &mut ChaCha8Rng) -> Vec<f32>,
    ) -> (f32, bool, usize) {
        let mut rng = stream(9, "policy");
        let mut obs = env.reset().unwrap();
        let (mut ret, mut n) = (0.0, 0);
        loop {
            let r = env.step(&policy(&obs, &mut rng)).unwrap();
            ret += r.reward;
            n += 1;
            obs = r.obs;
            if r.terminated || r.truncated {
                return (ret, r.info.success, n);
            }
        }
    }

    #[test]
    fn expert_reaches_the_goal_and_random_does_not() {
        let cfg = PointMassConfig::default();
        let mut env = PointMass::new(cfg.clone(), stream(0, "env"));
        let (_, success, steps) = run(&mut env, |o, _| PointMass::expert_action(&cfg, o));
        assert!(success && steps < 50, "expert took {steps} steps");
        let mut successes = 0;
        for _ in 0..20 {
            let (ret, success, steps) = run(&mut env, |_, r| {
                vec![r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)]
            });
            successes += usize::from(success);
            if !success {
                assert_eq!(steps, cfg.max_steps);
                assert!(ret < -50.0);
            }
        }
        assert!(successes <= 1);
    }

    #[test]
    fn bad_actions_are_refused() {
        let mut env = PointMass::new(PointMassConfig::default(), stream(0, "env"));
        env.reset().unwrap();
        assert!(env.step(&[f32::NAN, 0.0]).is_err());
        assert!(env.step(&[0.0]).is_err());
    }
}
