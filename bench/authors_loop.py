"""A stand-in of the APC authors' training loop (frietz58/apc-rl online-apc.py), for target 4 of
docs/PERFORMANCE.md ("the authors' regime"): environment steps per second of APC on N PointMaze simulators stepped
as one synchronous vector, one update round (every actor updated once) per vector step.

What it keeps from their loop, so that its speed is theirs:
- N simulators stepped one after another in this process (gymnasium's SyncVectorEnv), here the
  bridge's own PointMaze (gymnasium-robotics PointMaze dense v3 on the paper's layout, 400-step
  episodes), reset in the same step when an episode ends;
- every actor acts on the whole vector at once (a batch of N observations): its latent, its
  min(Q1, Q2), its flow's forward; a softmax over the Q values / eta draws an actor per
  simulator; every flow's inverse maps the executed actions back (reward sharing);
- one numpy replay buffer per actor, N rows added per vector step, batches of 256 turned into
  tensors per update;
- per vector step after the warm-up, every actor's SAC update once, one after another; torch's
  default intra-op threads (2 here);
- [512, 256] tanh SAC (gamma 0.995, tau 0.005, alpha 0.1, their PointMaze settings) and their
  flow: 10 affine couplings, one conditioner per coupling with two hidden layers of 256 (ReLU)
  giving (s, t), s = w * tanh(raw) with a learnable per-dimension w, and a dimension flip
  after each; latent -> action evaluates each conditioner twice (the step, then its log-det),
  as theirs does.

The SAC networks and update are bench/torch_apc.py's (apc_rl's design, which matches theirs).
The warm-up acts at random (as theirs does) and is not timed. Prints one JSON object.

    .venv/bin/python bench/authors_loop.py --envs 5 --actors 2 --warmup 200 --steps 300
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch
from torch import nn

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "bridge"))

from torch_apc import Sac, mlp  # noqa: E402

from apc_bridge.envs.pointmaze import PointMaze  # noqa: E402


class JointCoupling(nn.Module):
    """One affine coupling with the authors' conditioner: one net -> (s, t), s = w tanh(raw)."""

    def __init__(self, dim: int, obs: int, hidden: list[int]):
        super().__init__()
        self.d, self.dim = dim // 2, dim
        self.net = mlp(self.d + obs, hidden, 2 * (dim - self.d), nn.ReLU)
        self.w = nn.Parameter(torch.ones(dim - self.d))

    def _st(self, x1, s):
        out = self.net(torch.cat([x1, s], 1))
        raw, t = out[:, : self.dim - self.d], out[:, self.dim - self.d :]
        return self.w * torch.tanh(raw), t

    def to_latent(self, x, s):
        """action side -> latent side, with its log-det"""
        x1, x2 = x[:, : self.d], x[:, self.d :]
        sc, t = self._st(x1, s)
        return torch.cat([x1, x2 * sc.exp() + t], 1).flip(1), sc.sum(1)

    def to_action(self, z, s):
        """latent side -> action side, then its log-det from a second conditioner pass"""
        z = z.flip(1)
        z1, z2 = z[:, : self.d], z[:, self.d :]
        sc, t = self._st(z1, s)
        x = torch.cat([z1, (z2 - t) * (-sc).exp()], 1)
        log_det = self._st(x[:, : self.d], s)[0].sum(1)
        return x, log_det


class AuthorsFlow(nn.Module):
    def __init__(self, dim: int, obs: int, couplings: int = 10, hidden: list[int] | None = None):
        super().__init__()
        self.layers = nn.ModuleList(
            JointCoupling(dim, obs, hidden or [256, 256]) for _ in range(couplings)
        )

    def latent_to_real(self, z, s):
        log_det = torch.zeros(z.shape[0])
        for c in reversed(self.layers):
            z, ld = c.to_action(z, s)
            log_det = log_det + ld
        return z, log_det

    def real_to_latent(self, a, s):
        log_det = torch.zeros(a.shape[0])
        for c in self.layers:
            a, ld = c.to_latent(a, s)
            log_det = log_det - ld
        return a, log_det


class Buffer:
    """numpy replay rows, as the authors' (CleanRL-style) buffer keeps them."""

    def __init__(self, cap: int, obs: int, act: int):
        self.s, self.s2 = np.zeros((cap, obs), np.float32), np.zeros((cap, obs), np.float32)
        self.a = np.zeros((cap, act), np.float32)
        self.r, self.d = np.zeros((cap, 1), np.float32), np.zeros((cap, 1), np.float32)
        self.n, self.cap = 0, cap

    def add(self, s, s2, a, r, d):
        k = len(s)
        idx = np.arange(self.n, self.n + k) % self.cap
        self.s[idx], self.s2[idx], self.a[idx] = s, s2, a
        self.r[idx, 0], self.d[idx, 0] = r, d
        self.n += k

    def sample(self, batch: int):
        idx = np.random.randint(0, min(self.n, self.cap), size=batch)
        t = torch.from_numpy
        return t(self.s[idx]), t(self.a[idx]), t(self.r[idx]), t(self.s2[idx]), t(self.d[idx])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=5, help="simulators in the vector")
    ap.add_argument("--actors", type=int, default=2, help="prior-free actor + (actors - 1) flows")
    ap.add_argument("--warmup", type=int, default=200, help="untimed random vector steps first")
    ap.add_argument("--steps", type=int, default=300, help="timed vector steps")
    ap.add_argument("--hidden", type=int, nargs="+", default=[512, 256])
    ap.add_argument("--eta", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    n = args.envs
    envs = [PointMaze(goal="top_left", seed=args.seed + i, max_episode_steps=400) for i in range(n)]
    for e in envs:
        e.reset()
    obs_dim, act_dim = 4, 2
    learners = []
    for _ in range(args.actors):
        learner = Sac(obs_dim, act_dim, args.hidden)
        learner.gamma, learner.tau = 0.995, 0.005
        learners.append(learner)
    flows = [None] + [AuthorsFlow(act_dim, obs_dim).eval() for _ in range(args.actors - 1)]
    for f in flows[1:]:
        f.requires_grad_(False)
    cap = (args.warmup + args.steps + 1) * n
    buffers = [Buffer(cap, obs_dim, act_dim) for _ in learners]
    clock = {"env": 0.0, "act": 0.0, "store": 0.0, "update": 0.0}

    def act(s, random_):
        with torch.no_grad():
            if random_:
                a = torch.rand(n, act_dim) * 2 - 1
            else:
                zs, qs, acts = [], [], []
                for learner, flow in zip(learners, flows):
                    z, _ = learner.actor.sample(s)
                    q1, q2 = learner.critic(s, z)
                    qs.append(torch.min(q1, q2))
                    acts.append(z if flow is None else flow.latent_to_real(z, s)[0])
                pick = torch.distributions.Categorical(
                    logits=(torch.stack(qs) / args.eta).squeeze(-1).T
                ).sample()
                a = torch.stack(acts)[pick, torch.arange(n)]
            latents = [a if f is None else f.real_to_latent(a, s)[0] for f in flows]
        return a, latents

    t0 = None
    for step in range(args.warmup + args.steps):
        timed = step >= args.warmup
        if step == args.warmup:
            t0 = time.perf_counter()
            clock = {k: 0.0 for k in clock}
        s_np = np.stack([e.observation_vector() for e in envs]).astype(np.float32)
        s = torch.from_numpy(s_np)
        t = time.perf_counter()
        a, latents = act(s, random_=not timed)
        clock["act"] += time.perf_counter() - t
        t = time.perf_counter()
        a_np = a.numpy()
        s2 = np.zeros_like(s_np)
        r, d = np.zeros(n, np.float32), np.zeros(n, np.float32)
        for i, e in enumerate(envs):
            out = e.step(a_np[i])
            s2[i] = e.observation_vector()
            r[i], d[i] = out.reward, float(out.terminated)
            if out.terminated or out.truncated:
                e.reset()
        clock["env"] += time.perf_counter() - t
        t = time.perf_counter()
        for buf, z in zip(buffers, latents):
            buf.add(s_np, s2, z.numpy(), r, d)
        clock["store"] += time.perf_counter() - t
        if timed:
            t = time.perf_counter()
            for learner, buf in zip(learners, buffers):
                learner.update(*buf.sample(256))
            clock["update"] += time.perf_counter() - t
    elapsed = time.perf_counter() - t0
    per = lambda x: 1e3 * x / args.steps  # noqa: E731
    print(
        json.dumps(
            {
                "torch": torch.__version__,
                "threads": torch.get_num_threads(),
                "envs": n,
                "actors": args.actors,
                "env_steps_per_s": args.steps * n / elapsed,
                "ms_per_vector_step": {k: per(v) for k, v in clock.items()},
            }
        )
    )


if __name__ == "__main__":
    main()
