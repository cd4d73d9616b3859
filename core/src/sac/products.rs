//! The matrix products one hand-written SAC update makes, by shape and count: the next action
//! and the twin target critics (forward), the twin critics' loss (forward and backward), the
//! actor's loss through the twin critics (forward, backward to the action's columns of their
//! input without the critics' weight gradients, each twin over the rows whose minimum it was,
//! then the actor's backward). `apc bench sac-update` times these shapes for
//! its roofline and counts their floating-point operations; a test holds the list to the
//! products an update really runs (`nn::matmul::flops_on_this_thread`).

/// One product `[m, k] x [k, n]`, `count` times per update; `a_t` / `b_t`: the operand is
/// stored transposed in the update (a backward pass's `x^T · d` and `d · W^T`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Matmul {
    pub m: usize,
    pub k: usize,
    pub n: usize,
    pub a_t: bool,
    pub b_t: bool,
    pub count: usize,
}

impl Matmul {
    /// Floating-point operations of one product (a multiply and an add per term).
    pub fn flops(&self) -> f64 {
        2.0 * (self.m * self.k * self.n) as f64
    }
}

/// The floating-point operations of every product in `list`, counts included.
pub fn total_flops(list: &[Matmul]) -> f64 {
    list.iter().map(|m| m.flops() * m.count as f64).sum()
}

/// The products of one update of an actor `obs -> actor_hidden -> 2 act` and twin critics
/// `obs + act -> critic_hidden -> 1` on `batch` rows, like shapes merged.
pub fn update_matmuls(
    obs: usize,
    act: usize,
    actor_hidden: &[usize],
    critic_hidden: &[usize],
    batch: usize,
) -> Vec<Matmul> {
    let dims = |first: usize, hidden: &[usize], last: usize| -> Vec<usize> {
        std::iter::once(first)
            .chain(hidden.iter().copied())
            .chain(std::iter::once(last))
            .collect()
    };
    let actor = dims(obs, actor_hidden, 2 * act);
    let critic = dims(obs + act, critic_hidden, 1);
    let mut out: Vec<Matmul> = Vec::new();
    type Add<'a> = &'a mut dyn FnMut((usize, usize, usize), (bool, bool), usize);
    let mut add =
        |(m, k, n): (usize, usize, usize), (a_t, b_t): (bool, bool), count: usize| match out
            .iter_mut()
            .find(|x| (x.m, x.k, x.n, x.a_t, x.b_t) == (m, k, n, a_t, b_t))
        {
            Some(x) => x.count += count,
            None => out.push(Matmul {
                m,
                k,
                n,
                a_t,
                b_t,
                count,
            }),
        };
    // forward: [batch, in] x [in, out] per layer
    let forward = |add: Add, d: &[usize], count: usize| {
        for w in d.windows(2) {
            add((batch, w[0], w[1]), (false, false), count);
        }
    };
    forward(&mut add, &actor, 2); // the next action; the actor's loss
    forward(&mut add, &critic, 6); // twin targets, twin critics, twin critics on the new action
    // backward per layer: the weight gradient [in, batch] x [batch, out] when `weights`; the
    // input gradient [batch, out] x [out, in], for the first layer only of the input's columns
    // `from..` when `input` is `Some(from)`
    let backward = |add: Add, d: &[usize], count: usize, weights: bool, input: Option<usize>| {
        for (i, w) in d.windows(2).enumerate() {
            if weights {
                add((w[0], batch, w[1]), (true, false), count);
            }
            match (i, input) {
                (0, None) => {}
                (0, Some(from)) => add((batch, w[1], w[0] - from), (false, true), count),
                _ => add((batch, w[1], w[0]), (false, true), count),
            }
        }
    };
    backward(&mut add, &critic, 2, true, None); // the critics' loss
    // the actor's loss: d Q / d action, each twin over the rows the minimum took it for, one
    // batch's rows in all
    backward(&mut add, &critic, 1, false, Some(obs));
    backward(&mut add, &actor, 1, true, None); // the actor's own weights
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_sized_update_is_about_1_2_gflop_with_one_batch_through_the_twins_for_the_actor() {
        let mm = update_matmuls(59, 9, &[512, 256], &[512, 256], 256);
        let flops = total_flops(&mm);
        assert!((1.15e9..1.25e9).contains(&flops), "{flops}");
        // 6 critic forwards of the first layer; its weight gradient only in the critics' loss.
        // Through a second layer [512, 256]: the twins' loss twice, the actor's d Q / d action
        // once (one batch's rows over the twins), the actor's own backward once.
        assert!(mm.contains(&Matmul {
            m: 256,
            k: 256,
            n: 512,
            a_t: false,
            b_t: true,
            count: 4
        }));
        assert!(mm.contains(&Matmul {
            m: 256,
            k: 68,
            n: 512,
            a_t: false,
            b_t: false,
            count: 6
        }));
        assert!(mm.contains(&Matmul {
            m: 68,
            k: 256,
            n: 512,
            a_t: true,
            b_t: false,
            count: 2
        }));
    }
}
