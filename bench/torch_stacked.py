"""PyTorch peer of apc_rl's learning core as a speed-minded PyTorch user writes it, for
`apc bench compare --peer-python`.

The same work per environment step as bench/torch_apc.py (its docstring gives the networks, the
updates and the synthetic environment), with the three things such a user reaches for: the n
actors' networks stacked into one set of batched products (every layer a `[n, in, out]` weight
run with `torch.baddbmm`, so n actors cost one product per layer instead of n), the losses and
their backward under `torch.compile`, and fused Adam (`torch.optim.Adam(fused=True)`). Stacked
actors are independent: each one's loss depends only on its own slice, so the summed loss gives
each slice its own gradient and the element-wise Adam treats each as its own optimiser.
torch's default intra-op threads. Prints one JSON object like torch_apc.py.

    python bench/torch_stacked.py --actors 1 2 5 --steps 200
"""

from __future__ import annotations

import argparse
import json
import math
import time

import torch
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
ALPHA, GAMMA, TAU, ETA, BATCH = 0.1, 0.99, 0.01, 1.0, 256


class Stacked(nn.Module):
    """`n` MLPs of the same shape as one: `x` is `[n, rows, in]`."""

    def __init__(self, n: int, sizes: list[int], act):
        super().__init__()
        self.act = act
        self.w = nn.ParameterList()
        self.b = nn.ParameterList()
        for i, o in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(i)
            self.w.append(nn.Parameter(torch.empty(n, i, o).uniform_(-bound, bound)))
            self.b.append(nn.Parameter(torch.empty(n, 1, o).uniform_(-bound, bound)))

    def forward(self, x):
        last = len(self.w) - 1
        for j, (w, b) in enumerate(zip(self.w, self.b)):
            x = torch.baddbmm(b, x, w)
            if j < last:
                x = self.act(x)
        return x


class Learners(nn.Module):
    """n SAC learners stacked: actor, twin critics and their Polyak targets."""

    def __init__(self, n: int, obs: int, act: int, hidden: list[int]):
        super().__init__()
        self.act_dim = act
        self.actor = Stacked(n, [obs, *hidden, 2 * act], torch.tanh)
        self.q1 = Stacked(n, [obs + act, *hidden, 1], torch.tanh)
        self.q2 = Stacked(n, [obs + act, *hidden, 1], torch.tanh)
        self.t1 = Stacked(n, [obs + act, *hidden, 1], torch.tanh)
        self.t2 = Stacked(n, [obs + act, *hidden, 1], torch.tanh)
        self.t1.load_state_dict(self.q1.state_dict())
        self.t2.load_state_dict(self.q2.state_dict())
        for p in [*self.t1.parameters(), *self.t2.parameters()]:
            p.requires_grad_(False)

    def sample(self, s):
        out = self.actor(s)
        mean, raw = out[..., : self.act_dim], out[..., self.act_dim :]
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1)
        eps = torch.randn_like(mean)
        y = torch.tanh(mean + log_std.exp() * eps)
        log_prob = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)
        log_prob = log_prob - torch.log(1 - y.pow(2) + 1e-6)
        return y, log_prob.sum(-1, keepdim=True)


def critic_loss(m: Learners, s, a, r, s2):
    with torch.no_grad():
        a2, logp2 = m.sample(s2)
        x2 = torch.cat([s2, a2], -1)
        y = r + GAMMA * (torch.min(m.t1(x2), m.t2(x2)) - ALPHA * logp2)
    x = torch.cat([s, a], -1)
    # summed over actors, so each actor's slice gets its own mean loss's gradient
    return ((m.q1(x) - y).pow(2).mean(1) + (m.q2(x) - y).pow(2).mean(1)).sum()


def actor_loss(m: Learners, s):
    pi, logp = m.sample(s)
    x = torch.cat([s, pi], -1)
    return (ALPHA * logp - torch.min(m.q1(x), m.q2(x))).mean(1).sum()


class Flows(nn.Module):
    """The priors' RealNVP flows stacked (torch_apc.py's `RealNvp`): `[n, rows, dim]`."""

    def __init__(self, n: int, dim: int, obs: int, couplings: int = 10):
        super().__init__()
        self.d = dim // 2
        hidden = [self.d + obs, 256, dim - self.d]
        self.scale = nn.ModuleList(Stacked(n, hidden, torch.relu) for _ in range(couplings))
        self.shift = nn.ModuleList(Stacked(n, hidden, torch.relu) for _ in range(couplings))

    def _vq(self, j, x1, s):
        h = torch.cat([x1, s], -1)
        return 5.0 * torch.tanh(self.scale[j](h) / 5.0), self.shift[j](h)

    def forward(self, z, s):
        for j in range(len(self.scale)):
            v, q = self._vq(j, z[..., : self.d], s)
            z = torch.cat([z[..., : self.d], z[..., self.d :] * v.exp() + q], -1).flip(-1)
        return z

    def inverse(self, a, s):
        for j in reversed(range(len(self.scale))):
            a = a.flip(-1)
            v, q = self._vq(j, a[..., : self.d], s)
            a = torch.cat([a[..., : self.d], (a[..., self.d :] - q) * (-v).exp()], -1)
        return a


def apc_steps(actors: int, steps: int, warmup: int, obs: int, act: int, hidden: list[int]):
    """Env steps/s of APC with `actors` actors (actor 0 + actors - 1 priors)."""
    torch.manual_seed(0)
    m = Learners(actors, obs, act, hidden)
    priors = actors - 1
    flows = Flows(priors, act, obs).eval().requires_grad_(False) if priors else None
    critic_opt = torch.optim.Adam([*m.q1.parameters(), *m.q2.parameters()], lr=1e-3, fused=True)
    actor_opt = torch.optim.Adam(m.actor.parameters(), lr=3e-4, fused=True)
    c_loss = torch.compile(critic_loss)
    a_loss = torch.compile(actor_loss)
    targets = [*m.t1.parameters(), *m.t2.parameters()]
    onlines = [*m.q1.parameters(), *m.q2.parameters()]

    cap = warmup + steps + 8
    S, S2, R = torch.randn(cap, obs), torch.randn(cap, obs), torch.randn(cap, 1)
    Z = torch.rand(actors, cap, act) * 2 - 1  # each actor's own (latent) actions
    s = torch.randn(1, obs)

    def step(n: int, s):
        with torch.no_grad():  # act: every actor's latent scored with min(Q1, Q2)
            sn = s.expand(actors, 1, obs)
            z, _ = m.sample(sn)
            x = torch.cat([sn, z], -1)
            q = torch.min(m.q1(x), m.q2(x)).flatten()
            k = int(torch.multinomial(torch.softmax(q / ETA, 0), 1))
            a = z[0] if k == 0 else flows(z[1:], s.expand(priors, 1, obs))[k - 1]
            a = a.clamp(-1, 1)
            s2, r = torch.randn(1, obs), torch.randn(())
            S[n], S2[n], R[n] = s[0], s2[0], r  # store with every prior's latent
            Z[0, n] = a[0]
            if priors:
                Z[1:, n] = flows.inverse(a.expand(priors, 1, act), s.expand(priors, 1, obs))[:, 0]
        idx = torch.randint(0, n + 1, (actors, BATCH))
        bs, bs2, br = S[idx], S2[idx], R[idx]
        ba = torch.gather(Z, 1, idx[..., None].expand(actors, BATCH, act))
        critic_opt.zero_grad(set_to_none=True)
        c_loss(m, bs, ba, br, bs2).backward()
        critic_opt.step()
        actor_opt.zero_grad(set_to_none=True)
        a_loss(m, bs).backward()
        actor_opt.step()
        with torch.no_grad():
            torch._foreach_lerp_(targets, onlines, TAU)
        return s2, a

    n = warmup
    for _ in range(3):  # compile and settle, not timed
        s, a = step(n, s)
        a.tolist()
        n += 1
    t0 = time.perf_counter()
    for _ in range(steps):
        s, a = step(n, s)
        a.tolist()  # the action goes to the environment
        n += 1
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--actors", type=int, nargs="+", default=[1, 2, 5])
    ap.add_argument("--steps", type=int, default=200, help="timed APC steps per actor count")
    ap.add_argument("--warmup", type=int, default=300, help="random steps in the replay first")
    ap.add_argument("--obs", type=int, default=59)
    ap.add_argument("--act", type=int, default=9)
    ap.add_argument("--hidden", type=int, nargs="+", default=[512, 256])
    args = ap.parse_args()
    out = {"torch": torch.__version__, "threads": torch.get_num_threads(), "apc_steps_per_s": {}}
    for k in args.actors:
        out["apc_steps_per_s"][str(k)] = apc_steps(
            k, args.steps, args.warmup, args.obs, args.act, args.hidden
        )
    print(json.dumps(out))


if __name__ == "__main__":
    main()
