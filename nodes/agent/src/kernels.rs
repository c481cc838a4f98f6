//! The DQN's arithmetic for one agent of a stack, in plain Rust: forward
//! passes, the TD target, the Huber or squared loss and its gradient by hand-written
//! backpropagation.
//!
//! Why not libtorch: a team update at batch 32 is a few hundred thousand
//! multiply-adds per agent, small enough that libtorch's per-call dispatch
//! (some 40 calls per update) costs more than the arithmetic, and libtorch
//! and MKL pick kernels by CPU, so their bits differ between an AVX2 and an
//! AVX-512 machine. Here every sum runs in one fixed order (ascending over
//! its terms, bias first), loops are vectorised only across independent
//! outputs, and no multiply-add is fused, so the baseline x86-64 build and
//! the AVX2 build ([`crate::cpu::simd_level`]) give the same bits on any
//! CPU. The forward pass is, term for term, [`crate::policy::Policy`]'s (tested there).
//!
//! Layout: the stacked flat buffer of [`crate::network::TeamWeights`]:
//! layer by layer, every agent's weight `[in, out]` row-major, then every
//! agent's bias `[out]`.

use crate::network::{LayerSpec, NUM_ACTIONS, STATE_DIM};

const ACTIONS: usize = NUM_ACTIONS as usize;
const STATE: usize = STATE_DIM as usize;

/// Where each layer of each agent sits in a stack's flat buffer.
#[derive(Debug, Clone)]
pub struct StackShape {
    /// `(fan_in, fan_out)` per layer: hidden layers, the advantage head,
    /// then (dueling) the value head.
    layers: Vec<(usize, usize)>,
    /// Offset of layer `l`'s weights of agent 0.
    weight_starts: Vec<usize>,
    /// Offset of layer `l`'s biases of agent 0.
    bias_starts: Vec<usize>,
    hidden: usize,
    dueling: bool,
    agents: usize,
}

impl StackShape {
    /// The shape of a stack of `agents` networks of `specs`.
    pub fn new(specs: &[LayerSpec], hidden: usize, dueling: bool, agents: usize) -> Self {
        let mut layers = Vec::with_capacity(specs.len());
        let (mut weight_starts, mut bias_starts) = (Vec::new(), Vec::new());
        let mut offset = 0;
        for spec in specs {
            let (fi, fo) = (spec.fan_in as usize, spec.fan_out as usize);
            layers.push((fi, fo));
            weight_starts.push(offset);
            offset += agents * fi * fo;
            bias_starts.push(offset);
            offset += agents * fo;
        }
        Self {
            layers,
            weight_starts,
            bias_starts,
            hidden,
            dueling,
            agents,
        }
    }

    fn weight(&self, layer: usize, agent: usize) -> std::ops::Range<usize> {
        let (fi, fo) = self.layers[layer];
        let start = self.weight_starts[layer] + agent * fi * fo;
        start..start + fi * fo
    }

    fn bias(&self, layer: usize, agent: usize) -> std::ops::Range<usize> {
        let fo = self.layers[layer].1;
        let start = self.bias_starts[layer] + agent * fo;
        start..start + fo
    }

    /// Agents in the stack.
    pub fn agents(&self) -> usize {
        self.agents
    }
}

/// The per-update buffers of one agent's pass, reused between agents.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    /// Inputs then each hidden layer's outputs, `[rows, width]`.
    activations: Vec<Vec<f32>>,
    head_weight: Vec<f32>,
    head_bias: Vec<f32>,
    /// The padded head layer's outputs, `[rows, 8]`.
    head: Vec<f32>,
    q: Vec<f32>,
    /// Gradient with respect to a layer's pre-activation outputs.
    grad_out: Vec<f32>,
    /// Gradient with respect to a layer's inputs.
    grad_in: Vec<f32>,
    transposed: Vec<f32>,
    grad_value: Vec<f32>,
    /// Per row: the dueling head's mean advantage, then the loss's share
    /// of each advantage (dQ / 6). Each in a pass of its own, so the
    /// rows' divisions overlap instead of waiting on each other.
    row_means: Vec<f32>,
    /// Per row: the TD target, then the loss's gradient at Q(s, a).
    td: Vec<f32>,
    grad_q: Vec<f32>,
    taken: Vec<usize>,
}

/// One agent's minibatch: `rows` transitions.
#[derive(Debug, Clone, Copy)]
pub struct AgentBatch<'a> {
    /// `[rows, 9]` states.
    pub states: &'a [f32],
    /// `[rows, 9]` next states.
    pub next_states: &'a [f32],
    /// `[rows]` the agent's own actions.
    pub actions: &'a [i64],
    /// `[rows]` team rewards.
    pub rewards: &'a [f32],
    /// `[rows]` 0 where the episode ended at the goal, else 1.
    pub continues: &'a [f32],
}

/// Columns per block where a product has 16 or more: two AVX2 registers.
const WIDE_COLS: usize = 16;
/// Columns per block otherwise: one AVX2 register, two SSE ones.
const NARROW_COLS: usize = 8;

/// Where the matrix kernels run: each level compiles [`gemm_rows_blocked`]
/// and [`gemm_tn_blocked`] as functions of their own, so that the register
/// allocator sees only the block's loop (inlined into the whole update it
/// spilled the block's row pointers to the stack on every term).
trait Level {
    fn gemm_rows<const C: usize>(
        x: &[f32],
        rows: usize,
        kdim: usize,
        w: &[f32],
        init: Option<&[f32]>,
        out: &mut [f32],
    );
    fn gemm_tn<const C: usize>(
        x: &[f32],
        rows: usize,
        m: usize,
        d: &[f32],
        n: usize,
        out: &mut [f32],
    );
}

/// Baseline x86-64 (SSE2), or any other target.
struct Baseline;

impl Level for Baseline {
    #[inline(never)]
    fn gemm_rows<const C: usize>(
        x: &[f32],
        rows: usize,
        kdim: usize,
        w: &[f32],
        init: Option<&[f32]>,
        out: &mut [f32],
    ) {
        gemm_rows_blocked::<C>(x, rows, kdim, w, init, out);
    }

    #[inline(never)]
    fn gemm_tn<const C: usize>(
        x: &[f32],
        rows: usize,
        m: usize,
        d: &[f32],
        n: usize,
        out: &mut [f32],
    ) {
        gemm_tn_blocked::<C>(x, rows, m, d, n, out);
    }
}

/// AVX2. Only [`multiversion!`]'s AVX2 path names it, and that path runs
/// only when [`crate::cpu::simd_level`] reports AVX2.
#[cfg(target_arch = "x86_64")]
struct Avx2;

#[cfg(target_arch = "x86_64")]
impl Level for Avx2 {
    #[inline(always)]
    fn gemm_rows<const C: usize>(
        x: &[f32],
        rows: usize,
        kdim: usize,
        w: &[f32],
        init: Option<&[f32]>,
        out: &mut [f32],
    ) {
        #[target_feature(enable = "avx2")]
        #[inline(never)]
        fn avx2<const C: usize>(
            x: &[f32],
            rows: usize,
            kdim: usize,
            w: &[f32],
            init: Option<&[f32]>,
            out: &mut [f32],
        ) {
            gemm_rows_blocked::<C>(x, rows, kdim, w, init, out);
        }
        // SAFETY: Avx2 is used only where simd_level reported AVX2.
        #[allow(unsafe_code)]
        unsafe {
            avx2::<C>(x, rows, kdim, w, init, out)
        }
    }

    #[inline(always)]
    fn gemm_tn<const C: usize>(
        x: &[f32],
        rows: usize,
        m: usize,
        d: &[f32],
        n: usize,
        out: &mut [f32],
    ) {
        #[target_feature(enable = "avx2")]
        #[inline(never)]
        fn avx2<const C: usize>(
            x: &[f32],
            rows: usize,
            m: usize,
            d: &[f32],
            n: usize,
            out: &mut [f32],
        ) {
            gemm_tn_blocked::<C>(x, rows, m, d, n, out);
        }
        // SAFETY: Avx2 is used only where simd_level reported AVX2.
        #[allow(unsafe_code)]
        unsafe {
            avx2::<C>(x, rows, m, d, n, out)
        }
    }
}

/// [`gemm_rows_blocked`] with the widest column block that `out`'s width
/// fills (the block changes which sums run side by side, never their order).
#[inline(always)]
fn gemm_rows<L: Level>(
    x: &[f32],
    rows: usize,
    kdim: usize,
    w: &[f32],
    init: Option<&[f32]>,
    out: &mut [f32],
) {
    if out.len() / rows.max(1) >= WIDE_COLS {
        L::gemm_rows::<WIDE_COLS>(x, rows, kdim, w, init, out);
    } else {
        L::gemm_rows::<NARROW_COLS>(x, rows, kdim, w, init, out);
    }
}

/// [`gemm_tn_blocked`] with the widest column block that `n` fills.
#[inline(always)]
fn gemm_tn<L: Level>(x: &[f32], rows: usize, m: usize, d: &[f32], n: usize, out: &mut [f32]) {
    if n >= WIDE_COLS {
        L::gemm_tn::<WIDE_COLS>(x, rows, m, d, n, out);
    } else {
        L::gemm_tn::<NARROW_COLS>(x, rows, m, d, n, out);
    }
}

/// `out[i][j] = init[j] + sum_k x[i][k] w[k][j]` for `x` `[rows, kdim]`, `w`
/// `[kdim, n]`, `init` `[n]` (or zero), summed in the order init, then k
/// ascending: Policy's order.
#[inline(always)]
fn gemm_rows_blocked<const C: usize>(
    x: &[f32],
    rows: usize,
    kdim: usize,
    w: &[f32],
    init: Option<&[f32]>,
    out: &mut [f32],
) {
    let n = out.len() / rows.max(1);
    strided_product::<C>(
        Strided {
            a: x,
            a_row: kdim,
            a_term: 1,
            b: w,
            b_term: n,
            rows,
            cols: n,
            terms: kdim,
            init,
        },
        out,
    );
}

/// `out[k][j] = sum_i x[i][k] d[i][j]` for `x` `[rows, m]`, `d` `[rows, n]`:
/// a weight gradient, summed over i ascending from zero.
#[inline(always)]
fn gemm_tn_blocked<const C: usize>(
    x: &[f32],
    rows: usize,
    m: usize,
    d: &[f32],
    n: usize,
    out: &mut [f32],
) {
    strided_product::<C>(
        Strided {
            a: x,
            a_row: 1,
            a_term: m,
            b: d,
            b_term: n,
            rows: m,
            cols: n,
            terms: rows,
            init: None,
        },
        out,
    );
}

/// A product `out[r][c] = init[c] + sum_t a[r a_row + t a_term] b[t b_term +
/// c]`, `out` `[rows, cols]` row-major, each sum in the order init (or
/// zero), then t ascending.
#[derive(Clone, Copy)]
struct Strided<'a> {
    a: &'a [f32],
    a_row: usize,
    a_term: usize,
    b: &'a [f32],
    b_term: usize,
    rows: usize,
    cols: usize,
    terms: usize,
    init: Option<&'a [f32]>,
}

/// [`Strided`] in blocks of `64 / C` rows by `C` columns, whose sums stay
/// in eight vector registers (at AVX2) for all their terms. Blocking only
/// changes which sums run side by side, never the order of any one sum;
/// rows past the blocks run one at a time, and columns past them one sum
/// at a time, in the same order.
#[inline(always)]
fn strided_product<const C: usize>(p: Strided<'_>, out: &mut [f32]) {
    let (rows, cols, terms) = (p.rows, p.cols, p.terms);
    if rows == 0 || cols == 0 {
        return;
    }
    // Every index the blocks read or write, checked once here so that the
    // blocks' loops carry no checks (and no spilled slice lengths).
    assert!(out.len() >= rows * cols, "product output too short");
    assert!(
        p.init.is_none_or(|b| b.len() >= cols),
        "product init too short"
    );
    if terms > 0 {
        assert!(
            (rows - 1) * p.a_row + (terms - 1) * p.a_term < p.a.len(),
            "product left operand too short"
        );
        assert!(
            (terms - 1) * p.b_term + cols - 1 < p.b.len(),
            "product right operand too short"
        );
    }
    let full_cols = cols - cols % C;
    let block_rows = (64 / C).max(1);
    let full_rows = rows - rows % block_rows;
    for i in (0..full_rows).step_by(block_rows) {
        for j in (0..full_cols).step_by(C) {
            if block_rows == 8 {
                block::<8, C>(p, i, j, out);
            } else if block_rows == 4 {
                block::<4, C>(p, i, j, out);
            } else {
                for r in 0..block_rows {
                    block::<1, C>(p, i + r, j, out);
                }
            }
        }
    }
    for i in full_rows..rows {
        for j in (0..full_cols).step_by(C) {
            block::<1, C>(p, i, j, out);
        }
    }
    for i in 0..rows {
        for j in full_cols..cols {
            let mut sum = p.init.map_or(0.0, |b| b[j]);
            for t in 0..terms {
                sum += p.a[i * p.a_row + t * p.a_term] * p.b[t * p.b_term + j];
            }
            out[i * cols + j] = sum;
        }
    }
}

/// Rows `i..i + R`, columns `j..j + C` of `p` into `out`.
#[inline(always)]
fn block<const R: usize, const C: usize>(p: Strided<'_>, i: usize, j: usize, out: &mut [f32]) {
    let mut acc = [[0.0f32; C]; R];
    if let Some(b) = p.init {
        for row in &mut acc {
            row.copy_from_slice(&b[j..j + C]);
        }
    }
    // SAFETY: strided_product checked that every index below is in its
    // slice: rows i..i + R < p.rows, columns j..j + C <= p.cols, terms <
    // p.terms.
    #[allow(unsafe_code)]
    unsafe {
        let mut a = p.a.as_ptr().add(i * p.a_row);
        let mut b = p.b.as_ptr().add(j);
        for _ in 0..p.terms {
            let mut bt = [0.0f32; C];
            for (c, v) in bt.iter_mut().enumerate() {
                *v = *b.add(c);
            }
            for (r, row) in acc.iter_mut().enumerate() {
                let x = *a.add(r * p.a_row);
                for (sum, &v) in row.iter_mut().zip(&bt) {
                    *sum += x * v;
                }
            }
            a = a.add(p.a_term);
            b = b.add(p.b_term);
        }
    }
    for (r, row) in acc.iter().enumerate() {
        out[(i + r) * p.cols + j..(i + r) * p.cols + j + C].copy_from_slice(row);
    }
}

/// `out[i] = bias + x[i] W` for `rows` inputs of `fi` values (see
/// [`gemm_rows`]).
#[inline(always)]
fn affine<L: Level>(x: &[f32], rows: usize, fi: usize, w: &[f32], b: &[f32], out: &mut [f32]) {
    gemm_rows::<L>(x, rows, fi, w, Some(b), out);
}

#[inline(always)]
fn relu(values: &mut [f32]) {
    for v in values {
        *v = v.max(0.0);
    }
}

/// Q-values `[rows, 6]` of `agent` in `params` for `states`, keeping every
/// layer's outputs in `ws` for a backward pass.
#[inline(always)]
fn forward<L: Level>(
    shape: &StackShape,
    params: &[f32],
    agent: usize,
    states: &[f32],
    rows: usize,
    ws: &mut Workspace,
) {
    let layers = shape.hidden + 1 + usize::from(shape.dueling);
    ws.activations.resize_with(shape.hidden + 1, Vec::new);
    ws.activations[0].clear();
    ws.activations[0].extend_from_slice(&states[..rows * STATE]);
    for l in 0..shape.hidden {
        let (fi, fo) = shape.layers[l];
        let (before, after) = ws.activations.split_at_mut(l + 1);
        let out = &mut after[0];
        out.resize(rows * fo, 0.0);
        affine::<L>(
            &before[l],
            rows,
            fi,
            &params[shape.weight(l, agent)],
            &params[shape.bias(l, agent)],
            out,
        );
        relu(out);
    }
    // Both heads as one layer of 8 outputs (6 advantages, the value, a
    // zero column), so its sums run in vector registers like the others'.
    let (fi, _) = shape.layers[shape.hidden];
    pad_heads(shape, params, agent, &mut ws.head_weight, &mut ws.head_bias);
    ws.head.resize(rows * HEAD, 0.0);
    gemm_rows::<L>(
        &ws.activations[shape.hidden],
        rows,
        fi,
        &ws.head_weight,
        Some(&ws.head_bias),
        &mut ws.head,
    );
    ws.q.clear();
    ws.q.resize(rows * ACTIONS, 0.0);
    if layers > shape.hidden + 1 {
        // Q = V + (A - mean A), the mean summed in action order.
        let head = &ws.head;
        ws.row_means.clear();
        ws.row_means
            .extend((0..rows).map(|i| head[i * HEAD..i * HEAD + ACTIONS].iter().sum::<f32>()));
        for mean in &mut ws.row_means {
            *mean /= ACTIONS as f32;
        }
        for (i, q) in ws.q.chunks_exact_mut(ACTIONS).enumerate() {
            let row = &head[i * HEAD..(i + 1) * HEAD];
            let (value, mean) = (row[ACTIONS], ws.row_means[i]);
            for (q, &a) in q.iter_mut().zip(&row[..ACTIONS]) {
                *q = value + (a - mean);
            }
        }
    } else {
        for (i, q) in ws.q.chunks_exact_mut(ACTIONS).enumerate() {
            q.copy_from_slice(&ws.head[i * HEAD..i * HEAD + ACTIONS]);
        }
    }
}

/// Columns of the padded head layer.
const HEAD: usize = 8;

/// `agent`'s heads as one `[fi, 8]` weight and `[8]` bias: advantage
/// columns 0..6, the value (dueling) in column 6, zeros elsewhere.
#[inline(always)]
fn pad_heads(
    shape: &StackShape,
    params: &[f32],
    agent: usize,
    weight: &mut Vec<f32>,
    bias: &mut Vec<f32>,
) {
    let head = shape.hidden;
    let (fi, _) = shape.layers[head];
    weight.clear();
    weight.resize(fi * HEAD, 0.0);
    bias.clear();
    bias.resize(HEAD, 0.0);
    let a = &params[shape.weight(head, agent)];
    for k in 0..fi {
        weight[k * HEAD..k * HEAD + ACTIONS].copy_from_slice(&a[k * ACTIONS..(k + 1) * ACTIONS]);
    }
    bias[..ACTIONS].copy_from_slice(&params[shape.bias(head, agent)]);
    if shape.dueling {
        let v = &params[shape.weight(head + 1, agent)];
        for k in 0..fi {
            weight[k * HEAD + ACTIONS] = v[k];
        }
        bias[ACTIONS] = params[shape.bias(head + 1, agent)][0];
    }
}

/// The Q-values of `agent` in one state.
pub fn q_values(
    shape: &StackShape,
    params: &[f32],
    agent: usize,
    state: &[f32],
    ws: &mut Workspace,
) -> [f32; ACTIONS] {
    forward_dispatch(shape, params, agent, &state[..STATE], 1, ws);
    let mut q = [0.0f32; ACTIONS];
    q.copy_from_slice(&ws.q[..ACTIONS]);
    q
}

/// Greedy actions `[rows]` of `agent` for `states` (the lowest action wins
/// a tie).
pub fn greedy_actions(
    shape: &StackShape,
    params: &[f32],
    agent: usize,
    states: &[f32],
    ws: &mut Workspace,
    out: &mut Vec<i64>,
) {
    let rows = states.len() / STATE;
    forward_dispatch(shape, params, agent, states, rows, ws);
    for i in 0..rows {
        let q = &ws.q[i * ACTIONS..(i + 1) * ACTIONS];
        let mut best = 0;
        for (j, v) in q.iter().enumerate() {
            if *v > q[best] {
                best = j;
            }
        }
        out.push(best as i64);
    }
}

/// The gradient of `agent`'s mean TD loss (see [`agent_gradient`]): the TD targets, the
/// online forward pass, the loss's gradient at Q(s, a), then backpropagation through
/// the heads and the hidden layers.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn agent_gradient_body<L: Level>(
    shape: &StackShape,
    online: &[f32],
    target: &[f32],
    agent: usize,
    batch: AgentBatch<'_>,
    gamma: f32,
    loss_fn: LossFn,
    ws: &mut Workspace,
    grads: &mut [f32],
) -> f32 {
    let rows = batch.rewards.len();
    td_targets::<L>(shape, target, agent, &batch, gamma, ws);
    forward::<L>(shape, online, agent, batch.states, rows, ws);
    let loss = loss_at_taken(&batch, rows, loss_fn, ws);
    head_gradients::<L>(shape, online, agent, rows, ws, grads);
    hidden_gradients::<L>(shape, online, agent, rows, ws, grads);
    loss
}

/// `ws.td`: the TD target `r + max_a' Q_target(s', a') * continue * gamma` of each row,
/// from the target network.
#[inline(always)]
fn td_targets<L: Level>(
    shape: &StackShape,
    target: &[f32],
    agent: usize,
    batch: &AgentBatch<'_>,
    gamma: f32,
    ws: &mut Workspace,
) {
    let rows = batch.rewards.len();
    forward::<L>(shape, target, agent, batch.next_states, rows, ws);
    ws.td.clear();
    ws.td
        .extend(ws.q.chunks_exact(ACTIONS).enumerate().map(|(i, q)| {
            let best = q.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            batch.rewards[i] + best * batch.continues[i] * gamma
        }));
}

/// The mean loss over the rows of the online Q-values in `ws.q` against `ws.td`, and
/// its gradient at Q(s, a) of the action taken (`ws.grad_q`, `ws.taken`).
#[inline(always)]
fn loss_at_taken(batch: &AgentBatch<'_>, rows: usize, loss_fn: LossFn, ws: &mut Workspace) -> f32 {
    let scale = 1.0 / rows as f32;
    let mut loss = 0.0f32;
    ws.taken.clear();
    ws.taken.extend(
        batch.actions[..rows]
            .iter()
            .map(|&a| a.clamp(0, ACTIONS as i64 - 1) as usize),
    );
    ws.grad_q.clear();
    ws.grad_q.resize(rows, 0.0);
    for i in 0..rows {
        let d = ws.q[i * ACTIONS + ws.taken[i]] - ws.td[i];
        match loss_fn {
            LossFn::Huber { delta } => {
                loss += if d.abs() < delta {
                    0.5 * d * d
                } else {
                    delta * (d.abs() - 0.5 * delta)
                };
                ws.grad_q[i] = scale * d.clamp(-delta, delta);
            }
            LossFn::MseAllActions => {
                loss += d * d / ACTIONS as f32;
                ws.grad_q[i] = scale * (2.0 * d / ACTIONS as f32);
            }
        }
    }
    loss * scale
}

/// The heads' weight and bias gradients into `grads`, and the gradient at the last
/// hidden layer's outputs into `ws.grad_in`.
#[inline(always)]
fn head_gradients<L: Level>(
    shape: &StackShape,
    online: &[f32],
    agent: usize,
    rows: usize,
    ws: &mut Workspace,
    grads: &mut [f32],
) {
    // Heads: dQ is one-hot at the action taken. Dueling: dA_j = dQ_j -
    // mean(dQ), dV = sum(dQ). As in the forward pass, the heads are one
    // padded layer: [dA | dV | 0] against [W_A | W_V | 0].
    let head = shape.hidden;
    let (fi, _) = shape.layers[head];
    ws.row_means.clear();
    ws.row_means
        .extend(ws.grad_q.iter().map(|&g| g / ACTIONS as f32));
    ws.grad_out.clear();
    ws.grad_out.resize(rows * HEAD, 0.0);
    for (i, out) in ws.grad_out.chunks_exact_mut(HEAD).enumerate() {
        let (g, taken) = (ws.grad_q[i], ws.taken[i]);
        if shape.dueling {
            let share = ws.row_means[i];
            for (j, out) in out[..ACTIONS].iter_mut().enumerate() {
                let hot = if j == taken { g } else { 0.0 };
                *out = hot - share;
            }
            out[ACTIONS] = g;
        } else {
            out[taken] = g;
        }
    }
    ws.grad_value.clear();
    ws.grad_value.resize(fi * HEAD, 0.0);
    gemm_tn::<L>(
        &ws.activations[head],
        rows,
        fi,
        &ws.grad_out,
        HEAD,
        &mut ws.grad_value,
    );
    let mut bias_grad = [0.0f32; HEAD];
    for i in 0..rows {
        add_block(&mut bias_grad, &ws.grad_out[i * HEAD..]);
    }
    {
        let dw = &mut grads[shape.weight(head, agent)];
        for k in 0..fi {
            dw[k * ACTIONS..(k + 1) * ACTIONS]
                .copy_from_slice(&ws.grad_value[k * HEAD..k * HEAD + ACTIONS]);
        }
        grads[shape.bias(head, agent)].copy_from_slice(&bias_grad[..ACTIONS]);
    }
    if shape.dueling {
        let dw = &mut grads[shape.weight(head + 1, agent)];
        for (k, d) in dw.iter_mut().enumerate() {
            *d = ws.grad_value[k * HEAD + ACTIONS];
        }
        grads[shape.bias(head + 1, agent)][0] = bias_grad[ACTIONS];
    }
    // dH = [dA | dV | 0] [W_A | W_V | 0]^T, the terms in output order.
    pad_heads(shape, online, agent, &mut ws.head_weight, &mut ws.head_bias);
    transpose(&ws.head_weight, fi, HEAD, &mut ws.transposed);
    ws.grad_in.clear();
    ws.grad_in.resize(rows * fi, 0.0);
    gemm_rows::<L>(
        &ws.grad_out,
        rows,
        HEAD,
        &ws.transposed,
        None,
        &mut ws.grad_in,
    );
}

/// The hidden layers' weight and bias gradients into `grads`, last layer first, from
/// the gradient at the last one's outputs in `ws.grad_in`.
#[inline(always)]
fn hidden_gradients<L: Level>(
    shape: &StackShape,
    online: &[f32],
    agent: usize,
    rows: usize,
    ws: &mut Workspace,
    grads: &mut [f32],
) {
    // Hidden layers, last first: through the ReLU, then the affine map.
    for l in (0..shape.hidden).rev() {
        let (fi, fo) = shape.layers[l];
        // Written afresh rather than zeroed in place: the vectoriser turns
        // a conditional store into masked stores, which AMD cores run slowly.
        ws.grad_out.clear();
        ws.grad_out.extend(
            ws.grad_in
                .iter()
                .zip(&ws.activations[l + 1])
                .map(|(&g, &h)| if h <= 0.0 { 0.0 } else { g }),
        );
        weight_gradients::<L>(
            shape,
            agent,
            l,
            &ws.activations[l],
            rows,
            &ws.grad_out,
            grads,
        );
        if l > 0 {
            let w = &online[shape.weight(l, agent)];
            transpose(w, fi, fo, &mut ws.transposed);
            ws.grad_in.clear();
            ws.grad_in.resize(rows * fi, 0.0);
            gemm_rows::<L>(
                &ws.grad_out,
                rows,
                fo,
                &ws.transposed,
                None,
                &mut ws.grad_in,
            );
        }
    }
}

/// `out` `[cols, rows]` = `m` `[rows, cols]` transposed, through an 8 by 8
/// tile on the stack: reading a column of `m` straight into `out` stalled
/// on every element (the two buffers' addresses alias in the store
/// buffer), while rows of 8 are plain vector moves.
#[inline(always)]
fn transpose(m: &[f32], rows: usize, cols: usize, out: &mut Vec<f32>) {
    const TILE: usize = 8;
    let m = &m[..rows * cols];
    out.clear();
    out.resize(rows * cols, 0.0);
    let (full_rows, full_cols) = (rows - rows % TILE, cols - cols % TILE);
    for k0 in (0..full_rows).step_by(TILE) {
        for j0 in (0..full_cols).step_by(TILE) {
            let mut tile = [[0.0f32; TILE]; TILE];
            for (r, row) in tile.iter_mut().enumerate() {
                row.copy_from_slice(&m[(k0 + r) * cols + j0..][..TILE]);
            }
            for c in 0..TILE {
                let column: [f32; TILE] = std::array::from_fn(|r| tile[r][c]);
                out[(j0 + c) * rows + k0..][..TILE].copy_from_slice(&column);
            }
        }
    }
    for k in 0..rows {
        let from = if k < full_rows { full_cols } else { 0 };
        for j in from..cols {
            out[j * rows + k] = m[k * cols + j];
        }
    }
}

/// Layer `l`'s weight and bias gradients of `agent` into `grads`
/// (overwritten), from its inputs and the gradient at its outputs.
#[inline(always)]
fn weight_gradients<L: Level>(
    shape: &StackShape,
    agent: usize,
    l: usize,
    input: &[f32],
    rows: usize,
    grad_out: &[f32],
    grads: &mut [f32],
) {
    let (fi, fo) = shape.layers[l];
    gemm_tn::<L>(
        input,
        rows,
        fi,
        grad_out,
        fo,
        &mut grads[shape.weight(l, agent)],
    );
    // Each bias's sum over rows, from zero, in a register block of its own
    // (summed in place, every row waited on the store of the one before).
    const BLOCK: usize = 8;
    let db = &mut grads[shape.bias(l, agent)];
    let full = fo - fo % BLOCK;
    for first in (0..full).step_by(BLOCK) {
        let mut sums = [0.0f32; BLOCK];
        for i in 0..rows {
            add_block(&mut sums, &grad_out[i * fo + first..]);
        }
        db[first..first + BLOCK].copy_from_slice(&sums);
    }
    for (j, db) in db.iter_mut().enumerate().skip(full) {
        *db = (0..rows).fold(0.0, |sum, i| sum + grad_out[i * fo + j]);
    }
}

/// `sums[k] += d[k]` for the first 8 of `d`, in a fixed-size block the
/// compiler keeps in one register.
#[inline(always)]
fn add_block(sums: &mut [f32; 8], d: &[f32]) {
    let d: &[f32; 8] = d[..8].try_into().expect("a block of 8");
    for k in 0..8 {
        sums[k] += d[k];
    }
}

/// Defines `$name`, which runs `$body` compiled for the widest vector unit
/// this process may use ([`crate::cpu::simd_level`]): the baseline x86-64
/// build or the AVX2 one. Both compile the same source, whose loops are
/// vectorised only across independent outputs and never fuse a
/// multiply-add, so they compute the same bits.
macro_rules! multiversion {
    ($(#[$doc:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty = $body:ident) => {
        $(#[$doc])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                #[allow(clippy::too_many_arguments)]
                fn wide($($arg: $ty),*) -> $ret {
                    $body::<Avx2>($($arg),*)
                }
                if crate::cpu::simd_level() == crate::cpu::SimdLevel::Avx2 {
                    // SAFETY: simd_level reports AVX2 only when the CPU has it.
                    #[allow(unsafe_code)]
                    return unsafe { wide($($arg),*) };
                }
            }
            $body::<Baseline>($($arg),*)
        }
    };
}

multiversion! {
    /// The Q-values of `agent` for `rows` states, left in `ws.q`.
    fn forward_dispatch(
        shape: &StackShape,
        params: &[f32],
        agent: usize,
        states: &[f32],
        rows: usize,
        ws: &mut Workspace,
    ) -> () = forward
}

/// The Q-values `[rows, 6]` of `agent` for `rows` states, through the learner's batch
/// path (for the frozen policy's equivalence test).
#[cfg(test)]
pub(crate) fn batch_q_values(
    shape: &StackShape,
    params: &[f32],
    agent: usize,
    states: &[f32],
    rows: usize,
) -> Vec<f32> {
    let mut ws = Workspace::default();
    forward_dispatch(shape, params, agent, states, rows, &mut ws);
    ws.q
}

/// The TD loss a gradient is taken of (see [`crate::TdLoss`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LossFn {
    /// Huber at the action taken, mean over the batch.
    Huber {
        /// The transition point, Q units.
        delta: f32,
    },
    /// Squared error over the batch and all actions, the target equal to Q
    /// but at the action taken.
    MseAllActions,
}

impl LossFn {
    /// The loss `config` asks for.
    pub fn of(config: &crate::DqnConfig) -> LossFn {
        match config.loss {
            crate::TdLoss::Huber => LossFn::Huber {
                delta: config.huber_delta as f32,
            },
            crate::TdLoss::Mse => LossFn::MseAllActions,
        }
    }
}

multiversion! {
    /// The gradient of `agent`'s mean TD loss over `batch` with
    /// respect to its online parameters, written into `grads` at the agent's
    /// places in the stack layout; returns the loss. The TD target is
    /// `r + max_a' Q_target(s', a') * continue * gamma`.
    pub fn agent_gradient(
        shape: &StackShape,
        online: &[f32],
        target: &[f32],
        agent: usize,
        batch: AgentBatch<'_>,
        gamma: f32,
        loss_fn: LossFn,
        ws: &mut Workspace,
        grads: &mut [f32],
    ) -> f32 = agent_gradient_body
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::reference::LibtorchTeam;
    use crate::network::{layer_specs, TeamWeights};
    use crate::rng::{stream_rng, team_rngs};
    use crate::test_support::tiny_config;
    use rand::Rng;
    use tch::{Kind, Reduction, Tensor};

    /// The gradient from the hand-written backward pass equals libtorch
    /// autograd's on the same network and batch, to rounding.
    #[test]
    fn the_gradient_is_autograds() {
        for dueling in [true, false] {
            let config = tiny_config(dueling);
            let team = TeamWeights::new_random(&config, &mut team_rngs(3, 2));
            let target = TeamWeights::new_random(&config, &mut team_rngs(4, 2));
            let specs = layer_specs(&config);
            let shape = StackShape::new(&specs, config.hidden_sizes.len(), dueling, 2);
            let rows = 5;
            let mut rng = stream_rng(9, 1);
            let mut draw =
                |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
            let states = draw(2 * rows * STATE);
            let next = draw(2 * rows * STATE);
            let rewards = draw(2 * rows);
            let continues: Vec<f32> = (0..2 * rows).map(|i| f32::from(i % 3 != 0)).collect();
            let actions: Vec<i64> = (0..2 * rows).map(|i| (i * 5 % 6) as i64).collect();
            let gamma = 0.9f32;
            let delta = 0.3f32;

            // libtorch autograd, as the earlier learner computed it.
            let t = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).view(shape);
            let (team_t, target_t) = (LibtorchTeam::of(&team), LibtorchTeam::of(&target));
            let td = tch::no_grad(|| {
                let next_q = target_t
                    .q_values(&t(&next, &[2, rows as i64, 9]))
                    .amax(-1, false);
                t(&rewards, &[2, rows as i64])
                    + next_q * t(&continues, &[2, rows as i64]) * f64::from(gamma)
            });
            let q = team_t
                .q_values(&t(&states, &[2, rows as i64, 9]))
                .gather(
                    -1,
                    &Tensor::from_slice(&actions).view([2, rows as i64, 1]),
                    false,
                )
                .squeeze_dim(-1);
            let losses = q
                .huber_loss(&td, Reduction::None, f64::from(delta))
                .mean_dim(-1, false, Kind::Float);
            let params = team_t.parameters();
            let torch_grads =
                Tensor::run_backward(&[&losses.sum(Kind::Float)], params, false, false);
            let torch_flat: Vec<f32> = torch_grads
                .iter()
                .flat_map(|g| Vec::<f32>::try_from(&g.contiguous().view([-1])).expect("g"))
                .collect();
            let torch_losses = Vec::<f32>::try_from(&losses).expect("losses");

            let mut ws = Workspace::default();
            let mut grads = vec![0.0f32; team.numel() as usize];
            for (agent, torch_loss) in torch_losses.iter().enumerate() {
                let r = agent * rows..(agent + 1) * rows;
                let s = agent * rows * STATE..(agent + 1) * rows * STATE;
                let loss = agent_gradient(
                    &shape,
                    team.flat_slice(),
                    target.flat_slice(),
                    agent,
                    AgentBatch {
                        states: &states[s.clone()],
                        next_states: &next[s],
                        actions: &actions[r.clone()],
                        rewards: &rewards[r.clone()],
                        continues: &continues[r],
                    },
                    gamma,
                    LossFn::Huber { delta },
                    &mut ws,
                    &mut grads,
                );
                assert!((loss - torch_loss).abs() < 1e-5, "{loss}");
            }
            for (a, b) in grads.iter().zip(&torch_flat) {
                assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{a} vs {b}");
            }
            assert!(grads.iter().any(|&g| g != 0.0));
        }
    }

    /// The authors' squared loss, over the batch and all six actions with
    /// the target equal to Q but at the action taken, against libtorch
    /// autograd computing exactly that.
    #[test]
    fn the_squared_loss_gradient_is_autograds() {
        let config = tiny_config(true);
        let team = TeamWeights::new_random(&config, &mut team_rngs(5, 1));
        let target = TeamWeights::new_random(&config, &mut team_rngs(6, 1));
        let specs = layer_specs(&config);
        let shape = StackShape::new(&specs, config.hidden_sizes.len(), true, 1);
        let rows = 7;
        let mut rng = stream_rng(11, 1);
        let mut draw =
            |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let states = draw(rows * STATE);
        let next = draw(rows * STATE);
        let rewards = draw(rows);
        let continues: Vec<f32> = (0..rows).map(|i| f32::from(i % 4 != 0)).collect();
        let actions: Vec<i64> = (0..rows).map(|i| (i * 7 % 6) as i64).collect();
        let gamma = 0.99f32;

        let t = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).view(shape);
        let (team_t, target_t) = (LibtorchTeam::of(&team), LibtorchTeam::of(&target));
        let td = tch::no_grad(|| {
            let next_q = target_t
                .q_values(&t(&next, &[1, rows as i64, 9]))
                .amax(-1, false);
            t(&rewards, &[1, rows as i64])
                + next_q * t(&continues, &[1, rows as i64]) * f64::from(gamma)
        });
        let q = team_t.q_values(&t(&states, &[1, rows as i64, 9]));
        let index = Tensor::from_slice(&actions).view([1, rows as i64, 1]);
        let wanted = q.detach().scatter(-1, &index, &td.unsqueeze(-1));
        let loss = (&q - wanted).square().mean(Kind::Float);
        let params = team_t.parameters();
        let torch_grads = Tensor::run_backward(&[&loss], params, false, false);
        let torch_flat: Vec<f32> = torch_grads
            .iter()
            .flat_map(|g| Vec::<f32>::try_from(&g.contiguous().view([-1])).expect("g"))
            .collect();

        let mut ws = Workspace::default();
        let mut grads = vec![0.0f32; team.numel() as usize];
        let ours = agent_gradient(
            &shape,
            team.flat_slice(),
            target.flat_slice(),
            0,
            AgentBatch {
                states: &states,
                next_states: &next,
                actions: &actions,
                rewards: &rewards,
                continues: &continues,
            },
            gamma,
            LossFn::MseAllActions,
            &mut ws,
            &mut grads,
        );
        let torch_loss = f32::try_from(&loss).expect("loss");
        assert!(
            (ours - torch_loss).abs() < 1e-5 * (1.0 + torch_loss.abs()),
            "{ours} vs {torch_loss}"
        );
        for (a, b) in grads.iter().zip(&torch_flat) {
            assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{a} vs {b}");
        }
        assert!(grads.iter().any(|&g| g != 0.0));
    }
}
