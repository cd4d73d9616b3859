"""PyTorch reference of apc_rl's learning core, for `apc bench compare`.

The same design as the APC-RL authors run it: one process, torch's default intra-op threads, the
n + 1 SAC learners updated one after another every environment step. Networks and updates match
apc_rl's (core/src/sac, core/src/flow, core/src/apc):

- SAC actor: obs -> 512 -> 256 -> 2 * act (tanh), mean and a tanh-bounded log std in [-5, 2],
  tanh-squashed sample; twin critics (obs + act) -> 512 -> 256 -> 1 (tanh) with Polyak targets
  (tau 0.01); fixed alpha 0.1; Adam (policy lr 3e-4, q lr 1e-3); batch 256; CleanRL's update
  order (critics, then the actor against the updated critics, then the targets).
- Prior: state-conditional RealNVP, 10 affine couplings split d = D // 2, scale and shift nets
  (d + obs) -> 256 -> D - d (ReLU), log-scale soft-clamped c * tanh(v / c) with c = 5, dimensions
  reversed between couplings.
- One APC step: every actor proposes a latent and scores it with min(Q1, Q2); the arbitrator
  draws softmax(Q / eta); the chosen latent goes through its flow; the step is stored once and
  every prior actor's latent T~(a; s) is computed (reward sharing); then every actor updates.
- Flow pretraining: batch 64, NLL + inverse-consistency + forward-smoothness penalties
  (lambda 1e-3 each, noise 0.01), gradient clipping at 1, Adam lr 1e-4.

The environment is synthetic (normal observations and rewards) on both sides, so the figures
are the learning core's cost alone. Prints one JSON object.

    python bench/torch_apc.py --actors 2 --steps 300
"""

from __future__ import annotations

import argparse
import json
import math
import time

import torch
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


def mlp(inp: int, hidden: list[int], out: int, act: type[nn.Module]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(inp, h), act()]
        inp = h
    layers.append(nn.Linear(inp, out))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    def __init__(self, obs: int, act: int, hidden: list[int]):
        super().__init__()
        self.act = act
        self.net = mlp(obs, hidden, 2 * act, nn.Tanh)

    def forward(self, s):
        out = self.net(s)
        mean, raw = out[:, : self.act], out[:, self.act :]
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1)
        return mean, log_std

    def sample(self, s):
        mean, log_std = self(s)
        eps = torch.randn_like(mean)
        u = mean + log_std.exp() * eps
        y = torch.tanh(u)
        log_prob = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)
        log_prob = log_prob - torch.log(1 - y.pow(2) + 1e-6)
        return y, log_prob.sum(1, keepdim=True)


class Twin(nn.Module):
    def __init__(self, obs: int, act: int, hidden: list[int]):
        super().__init__()
        self.q1 = mlp(obs + act, hidden, 1, nn.Tanh)
        self.q2 = mlp(obs + act, hidden, 1, nn.Tanh)

    def forward(self, s, a):
        x = torch.cat([s, a], 1)
        return self.q1(x), self.q2(x)


class Sac:
    def __init__(self, obs: int, act: int, hidden: list[int]):
        self.actor = Actor(obs, act, hidden)
        self.critic = Twin(obs, act, hidden)
        self.target = Twin(obs, act, hidden)
        self.target.load_state_dict(self.critic.state_dict())
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=3e-4)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=1e-3)
        self.alpha, self.gamma, self.tau = 0.1, 0.99, 0.01

    def update(self, s, a, r, s2, done):
        with torch.no_grad():
            a2, logp2 = self.actor.sample(s2)
            q1t, q2t = self.target(s2, a2)
            target = r + self.gamma * (1 - done) * (torch.min(q1t, q2t) - self.alpha * logp2)
        q1, q2 = self.critic(s, a)
        q_loss = (q1 - target).pow(2).mean() + (q2 - target).pow(2).mean()
        self.critic_opt.zero_grad()
        q_loss.backward()
        self.critic_opt.step()

        pi, logp = self.actor.sample(s)
        q1p, q2p = self.critic(s, pi)
        actor_loss = (self.alpha * logp - torch.min(q1p, q2p)).mean()
        self.actor_opt.zero_grad()
        actor_loss.backward()
        self.actor_opt.step()

        with torch.no_grad():
            for t, o in zip(self.target.parameters(), self.critic.parameters()):
                t.mul_(1 - self.tau).add_(o, alpha=self.tau)


class Coupling(nn.Module):
    def __init__(self, dim: int, obs: int, hidden: list[int], clamp: float = 5.0):
        super().__init__()
        self.d, self.dim, self.clamp = dim // 2, dim, clamp
        self.scale = mlp(self.d + obs, hidden, dim - self.d, nn.ReLU)
        self.shift = mlp(self.d + obs, hidden, dim - self.d, nn.ReLU)

    def _vq(self, x1, s):
        h = torch.cat([x1, s], 1)
        return self.clamp * torch.tanh(self.scale(h) / self.clamp), self.shift(h)

    def forward(self, x, s):
        x1, x2 = x[:, : self.d], x[:, self.d :]
        v, q = self._vq(x1, s)
        return torch.cat([x1, x2 * v.exp() + q], 1), v.sum(1, keepdim=True)

    def inverse(self, y, s):
        y1, y2 = y[:, : self.d], y[:, self.d :]
        v, q = self._vq(y1, s)
        return torch.cat([y1, (y2 - q) * (-v).exp()], 1), -v.sum(1, keepdim=True)


class RealNvp(nn.Module):
    def __init__(self, dim: int, obs: int, couplings: int = 10, hidden: list[int] | None = None):
        super().__init__()
        self.dim, self.var = dim, 0.2
        self.couplings = nn.ModuleList(Coupling(dim, obs, hidden or [256]) for _ in range(couplings))

    def forward(self, z, s):
        ld = torch.zeros(z.shape[0], 1)
        for c in self.couplings:
            z, l = c(z, s)
            z, ld = z.flip(1), ld + l
        return z, ld

    def inverse(self, a, s):
        ld = torch.zeros(a.shape[0], 1)
        for c in reversed(self.couplings):
            a, l = c.inverse(a.flip(1), s)
            ld = ld + l
        return a, ld

    def base_log_prob(self, z):
        return -z.pow(2).sum(1, keepdim=True) / (2 * self.var) - 0.5 * self.dim * (
            math.log(2 * math.pi) + math.log(self.var)
        )


def ratio(num, den):
    return (num.pow(2).sum(1) / (den.pow(2).sum(1) + 1e-8)).mean()


def apc_act(learners, flows, s):
    """One APC decision for the observation `s` (a [1, obs] tensor): every actor proposes a
    latent and scores it with min(Q1, Q2), the arbitrator draws softmax(Q / eta) with eta = 1,
    the chosen latent goes through its flow."""
    with torch.no_grad():
        zs, qs = [], []
        for learner in learners:
            z, _ = learner.actor.sample(s)
            q1, q2 = learner.critic(s, z)
            zs.append(z)
            qs.append(torch.min(q1, q2).item())
        k = int(torch.multinomial(torch.softmax(torch.tensor(qs), 0), 1))
        a = zs[k] if flows[k] is None else flows[k](zs[k], s)[0]
        return a.clamp(-1, 1)


def apc_steps(actors: int, steps: int, warmup: int, obs: int, act: int, hidden: list[int]):
    """Env steps/s of APC with `actors` actors (actor 0 + actors - 1 priors)."""
    torch.manual_seed(0)
    learners = [Sac(obs, act, hidden) for _ in range(actors)]
    flows = [None] + [RealNvp(act, obs).eval() for _ in range(actors - 1)]
    for f in flows[1:]:
        f.requires_grad_(False)
    cap = warmup + steps + 1
    S, S2 = torch.zeros(cap, obs), torch.zeros(cap, obs)
    R, D = torch.zeros(cap, 1), torch.zeros(cap, 1)
    Z = [torch.zeros(cap, act) for _ in range(actors)]  # each actor's own (latent) actions
    s = torch.randn(1, obs)

    def store(i, s, a, r, s2):
        S[i], S2[i], R[i] = s[0], s2[0], r
        with torch.no_grad():
            for k in range(actors):
                Z[k][i] = a[0] if flows[k] is None else flows[k].inverse(a, s)[0][0]

    for i in range(warmup):  # random warm-up, not timed
        s2 = torch.randn(1, obs)
        store(i, s, torch.rand(1, act) * 2 - 1, float(torch.randn(())), s2)
        s = s2
    t0 = time.perf_counter()
    for i in range(warmup, warmup + steps):
        a = apc_act(learners, flows, s)
        s2 = torch.randn(1, obs)
        store(i, s, a, float(torch.randn(())), s2)
        s = s2
        n = i + 1
        for k, learner in enumerate(learners):
            idx = torch.randint(0, n, (256,))
            learner.update(S[idx], Z[k][idx], R[idx], S2[idx], D[idx])
    return steps / (time.perf_counter() - t0)


def flow_steps(steps: int, obs: int, act: int):
    """Flow pretraining optimiser steps/s (batch 64, both penalties)."""
    torch.manual_seed(0)
    flow = RealNvp(act, obs)
    opt = torch.optim.Adam(flow.parameters(), lr=1e-4)
    data_s, data_a = torch.randn(4096, obs), torch.rand(4096, act) * 2 - 1

    def step():
        idx = torch.randint(0, 4096, (64,))
        s, a = data_s[idx], data_a[idx]
        eps, delta = 0.01 * torch.randn_like(a), 0.01 * torch.randn_like(a)
        s2 = torch.cat([s, s], 0)
        z_all, ld_all = flow.inverse(torch.cat([a, a + eps], 0), s2)
        z, z_eps = z_all[:64], z_all[64:]
        nll = -(flow.base_log_prob(z) + ld_all[:64]).mean()
        ic = ratio(z_eps - z, eps)
        zd = z.detach()
        a_all, _ = flow(torch.cat([zd, zd + delta], 0), s2)
        fs = ratio(a_all[64:] - a_all[:64], delta)
        loss = nll + 1e-3 * ic + 1e-3 * fs
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(flow.parameters(), 1.0)
        opt.step()

    for _ in range(5):
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return steps / (time.perf_counter() - t0)


def act_latency(actors: int, iters: int, obs: int, act: int, hidden: list[int]):
    """act() for `actors` actors: median and p99 in microseconds."""
    torch.manual_seed(0)
    learners = [Sac(obs, act, hidden) for _ in range(actors)]
    flows = [None] + [RealNvp(act, obs).eval() for _ in range(actors - 1)]
    s = torch.randn(1, obs)
    times = []
    for i in range(iters + 20):
        t0 = time.perf_counter()
        apc_act(learners, flows, s).tolist()
        if i >= 20:
            times.append((time.perf_counter() - t0) * 1e6)
    times.sort()
    return times[len(times) // 2], times[int((len(times) - 1) * 0.99)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--actors", type=int, nargs="+", default=[1, 2, 5])
    ap.add_argument("--steps", type=int, default=200, help="timed APC steps per actor count")
    ap.add_argument("--warmup", type=int, default=300, help="untimed random steps first")
    ap.add_argument("--flow-steps", type=int, default=100)
    ap.add_argument("--act-iters", type=int, default=500)
    ap.add_argument("--obs", type=int, default=59)
    ap.add_argument("--act", type=int, default=9)
    ap.add_argument("--hidden", type=int, nargs="+", default=[512, 256])
    args = ap.parse_args()
    out = {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "apc_steps_per_s": {},
    }
    for k in args.actors:
        out["apc_steps_per_s"][str(k)] = apc_steps(
            k, args.steps, args.warmup, args.obs, args.act, args.hidden
        )
    if args.flow_steps > 0:
        out["flow_steps_per_s"] = flow_steps(args.flow_steps, args.obs, args.act)
    if args.act_iters > 0:
        med, p99 = act_latency(2, args.act_iters, args.obs, args.act, args.hidden)
        out["act_us"] = {"median": med, "p99": p99}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
