"""JAX + optax peer of apc_rl's learning core, for `apc bench compare --jax-python`.

The same work per environment step as bench/torch_apc.py (its docstring gives the networks, the
updates and the synthetic environment), written the way a JAX user who cares about speed would:
the n actors' parameters and Adam states stacked and run with `vmap`, and the whole step under
one `jax.jit` with its buffers donated: every actor proposes a latent and scores it with
min(Q1, Q2), the arbitrator draws softmax(Q / eta), the chosen latent goes through its flow, the
step is stored with every prior actor's latent by its flow's inverse (reward sharing), and every
actor makes one SAC update (CleanRL's order, optax's Adam). The action comes back to the host
every step, as an environment needs it. CPU, XLA's default threads. Prints one JSON object.

    python bench/jax_apc.py --actors 1 2 5 --steps 200
"""

from __future__ import annotations

import argparse
import json
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
ALPHA, GAMMA, TAU, ETA, BATCH = 0.1, 0.99, 0.01, 1.0, 256


def dense_init(key, sizes):
    """PyTorch's nn.Linear initialisation for each layer of `sizes`."""
    params = []
    for k, (i, o) in zip(jax.random.split(key, len(sizes) - 1), zip(sizes[:-1], sizes[1:])):
        kw, kb = jax.random.split(k)
        bound = 1.0 / math.sqrt(i)
        params.append((jax.random.uniform(kw, (i, o), minval=-bound, maxval=bound),
                       jax.random.uniform(kb, (o,), minval=-bound, maxval=bound)))
    return params


def mlp(params, x, act):
    for w, b in params[:-1]:
        x = act(x @ w + b)
    w, b = params[-1]
    return x @ w + b


def actor_sample(actor, s, key, act_dim):
    out = mlp(actor, s, jnp.tanh)
    mean, raw = out[:, :act_dim], out[:, act_dim:]
    log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (jnp.tanh(raw) + 1)
    eps = jax.random.normal(key, mean.shape)
    y = jnp.tanh(mean + jnp.exp(log_std) * eps)
    log_prob = -0.5 * eps**2 - log_std - 0.5 * math.log(2 * math.pi) - jnp.log(1 - y**2 + 1e-6)
    return y, log_prob.sum(1, keepdims=True)


def twin(critic, s, a):
    x = jnp.concatenate([s, a], 1)
    return mlp(critic[0], x, jnp.tanh), mlp(critic[1], x, jnp.tanh)


def coupling(c, x, s, inverse):
    d = x.shape[1] // 2
    x1, x2 = x[:, :d], x[:, d:]
    h = jnp.concatenate([x1, s], 1)
    v = 5.0 * jnp.tanh(mlp(c["scale"], h, jax.nn.relu) / 5.0)
    q = mlp(c["shift"], h, jax.nn.relu)
    y2 = (x2 - q) * jnp.exp(-v) if inverse else x2 * jnp.exp(v) + q
    return jnp.concatenate([x1, y2], 1)


def flow_forward(flow, z, s):
    for c in flow:
        z = coupling(c, z, s, inverse=False)[:, ::-1]
    return z


def flow_inverse(flow, a, s):
    for c in reversed(flow):
        a = coupling(c, a[:, ::-1], s, inverse=True)
    return a


def make(actors, obs, act, hidden, cap, warmup, seed=0):
    """The stacked learners, their optimisers, the flows of the priors and a replay memory
    holding `warmup` random steps."""
    actor_opt, critic_opt = optax.adam(3e-4), optax.adam(1e-3)

    def learner(key):
        ka, k1, k2 = jax.random.split(key, 3)
        actor = dense_init(ka, [obs, *hidden, 2 * act])
        critic = (dense_init(k1, [obs + act, *hidden, 1]), dense_init(k2, [obs + act, *hidden, 1]))
        return {"actor": actor, "critic": critic, "target": jax.tree.map(jnp.copy, critic),
                "actor_opt": actor_opt.init(actor), "critic_opt": critic_opt.init(critic)}

    def flow(key):
        d = act // 2
        return [{"scale": dense_init(k1, [d + obs, 256, act - d]),
                 "shift": dense_init(k2, [d + obs, 256, act - d])}
                for k1, k2 in jax.random.split(key, (10, 2))]

    key = jax.random.PRNGKey(seed)
    kl, kf, kr = jax.random.split(key, 3)
    learners = jax.vmap(learner)(jax.random.split(kl, actors))
    flows = jax.vmap(flow)(jax.random.split(kf, max(actors - 1, 1)))
    r = np.random.default_rng(seed)
    replay = {
        "s": jnp.asarray(r.standard_normal((cap, obs), np.float32)),
        "s2": jnp.asarray(r.standard_normal((cap, obs), np.float32)),
        "r": jnp.asarray(r.standard_normal((cap, 1), np.float32)),
        "z": jnp.asarray(r.uniform(-1, 1, (actors, cap, act)).astype(np.float32)),
    }
    state = {"learners": learners, "replay": replay, "n": jnp.int32(warmup),
             "s": jnp.asarray(r.standard_normal((1, obs), np.float32)), "key": kr}
    return state, flows, actor_opt, critic_opt


def sac_update(l, s, a, r, s2, key, actor_opt, critic_opt, act):
    k1, k2 = jax.random.split(key)
    a2, logp2 = actor_sample(l["actor"], s2, k1, act)
    q1t, q2t = twin(l["target"], s2, a2)
    y = jax.lax.stop_gradient(r + GAMMA * (jnp.minimum(q1t, q2t) - ALPHA * logp2))

    def critic_loss(c):
        q1, q2 = twin(c, s, a)
        return ((q1 - y) ** 2).mean() + ((q2 - y) ** 2).mean()

    g = jax.grad(critic_loss)(l["critic"])
    upd, critic_state = critic_opt.update(g, l["critic_opt"], l["critic"])
    critic = optax.apply_updates(l["critic"], upd)

    def actor_loss(p):
        pi, logp = actor_sample(p, s, k2, act)
        q1, q2 = twin(critic, s, pi)
        return (ALPHA * logp - jnp.minimum(q1, q2)).mean()

    g = jax.grad(actor_loss)(l["actor"])
    upd, actor_state = actor_opt.update(g, l["actor_opt"], l["actor"])
    actor = optax.apply_updates(l["actor"], upd)
    target = jax.tree.map(lambda t, o: (1 - TAU) * t + TAU * o, l["target"], critic)
    return {"actor": actor, "critic": critic, "target": target,
            "actor_opt": actor_state, "critic_opt": critic_state}


def make_step(actors, obs, act, flows, actor_opt, critic_opt):
    """One environment step of APC with `actors` actors as one jitted function."""

    def step(state):
        learners, replay, n, s = state["learners"], state["replay"], state["n"], state["s"]
        key, k_act, k_pick, k_env, k_idx, k_upd = jax.random.split(state["key"], 6)
        # act: every actor's latent, scored with min(Q1, Q2); the arbitrator's draw
        z, _ = jax.vmap(lambda p, k: actor_sample(p, s, k, act))(
            learners["actor"], jax.random.split(k_act, actors))
        q = jax.vmap(lambda c, zk: jnp.minimum(*twin(c, s, zk))[0, 0])(learners["critic"], z)
        k = jax.random.categorical(k_pick, q / ETA)
        if actors > 1:
            chosen = jax.tree.map(lambda p: p[jnp.maximum(k - 1, 0)], flows)
            a = jnp.where(k == 0, z[0], flow_forward(chosen, z[k], s))
        else:
            a = z[0]
        a = jnp.clip(a, -1.0, 1.0)
        # the environment (synthetic) and the store, every prior's latent by its inverse
        k_s, k_r = jax.random.split(k_env)
        s2 = jax.random.normal(k_s, (1, obs))
        r = jax.random.normal(k_r, (1, 1))
        latents = a[None]
        if actors > 1:
            latents = jnp.concatenate([a[None], jax.vmap(lambda f: flow_inverse(f, a, s))(flows)])
        replay = {"s": replay["s"].at[n].set(s[0]), "s2": replay["s2"].at[n].set(s2[0]),
                  "r": replay["r"].at[n].set(r[0]), "z": replay["z"].at[:, n].set(latents[:, 0])}
        n = n + 1
        # one SAC update of every actor on its own batch of its own latents
        idx = jax.random.randint(k_idx, (actors, BATCH), 0, n)
        learners = jax.vmap(
            lambda l, i, zk, ku: sac_update(l, replay["s"][i], zk[i], replay["r"][i],
                                            replay["s2"][i], ku, actor_opt, critic_opt, act)
        )(learners, idx, replay["z"], jax.random.split(k_upd, actors))
        return {"learners": learners, "replay": replay, "n": n, "s": s2, "key": key}, a

    return jax.jit(step, donate_argnums=0)


def apc_steps(actors, steps, warmup, obs, act, hidden):
    """Env steps/s of APC with `actors` actors (actor 0 + actors - 1 priors)."""
    state, flows, actor_opt, critic_opt = make(actors, obs, act, hidden, warmup + steps + 8, warmup)
    step = make_step(actors, obs, act, flows, actor_opt, critic_opt)
    for _ in range(3):  # compile and settle, not timed
        state, a = step(state)
        np.asarray(a)
    t0 = time.perf_counter()
    for _ in range(steps):
        state, a = step(state)
        np.asarray(a)  # the action goes to the environment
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
    out = {"jax": jax.__version__, "device": str(jax.devices()[0]), "apc_steps_per_s": {}}
    for k in args.actors:
        out["apc_steps_per_s"][str(k)] = apc_steps(
            k, args.steps, args.warmup, args.obs, args.act, args.hidden)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
