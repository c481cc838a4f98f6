"""Peer for `boxpush bench update`: the same team of independent DQN agents
written the ordinary way, as one PyTorch module, optimiser and replay sample
per agent in a Python loop. One "team update" is one gradient step of every
agent: sample its minibatch, TD target under no_grad from its target
network, gather, Huber loss, Adam step. Prints team updates/s per repeat and
the median. CPU, one thread.

It also prints torch.mm's sgemm rate (512x512 float32, one thread) in this
process, whose MKL is not pinned (unless MKL_CBWR is set in the
environment): the native floor, next to the pinned one that
`boxpush bench update` measures. The FLOP count is the same as there: the
matrix products only, 2 per multiply-add (online and target forward, weight
gradients, input gradients but the first layer's).

Run by scripts/bench-update with the venv's torch (the same libtorch tch uses).
"""

import argparse
import os
import statistics
import time

import torch
from ruamel.yaml import YAML
from torch import nn

STATE_DIM = 9
NUM_ACTIONS = 6


class QNetwork(nn.Module):
    """MLP 9 -> hidden... -> 6 with an optional dueling head (Q = V + A - mean A)."""

    def __init__(self, hidden_sizes, dueling):
        super().__init__()
        layers, width = [], STATE_DIM
        for hidden in hidden_sizes:
            layers += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        self.trunk = nn.Sequential(*layers)
        self.advantage = nn.Linear(width, NUM_ACTIONS)
        self.value = nn.Linear(width, 1) if dueling else None

    def forward(self, states):
        features = self.trunk(states)
        advantage = self.advantage(features)
        if self.value is None:
            return advantage
        return self.value(features) + advantage - advantage.mean(dim=-1, keepdim=True)


def measure(args, seed):
    torch.manual_seed(seed)
    online = [QNetwork(args.hidden, args.dueling) for _ in range(args.team)]
    target = [QNetwork(args.hidden, args.dueling) for _ in range(args.team)]
    for t, o in zip(target, online):
        t.load_state_dict(o.state_dict())
    optimisers = [torch.optim.Adam(net.parameters(), lr=1e-3) for net in online]
    capacity = args.replay
    # A filled replay memory: the shared columns once, an action column per agent.
    states = torch.rand(capacity, STATE_DIM)
    next_states = torch.rand(capacity, STATE_DIM)
    rewards = torch.randn(capacity)
    dones = (torch.rand(capacity) < 0.01).float()
    actions = torch.randint(0, NUM_ACTIONS, (capacity, args.team))

    def team_update():
        for agent in range(args.team):
            index = torch.randint(0, capacity, (args.batch,))
            with torch.no_grad():
                next_q = target[agent](next_states[index]).max(dim=1).values
                td_target = rewards[index] + args.gamma * next_q * (1.0 - dones[index])
            q = online[agent](states[index]).gather(1, actions[index, agent : agent + 1]).squeeze(1)
            loss = nn.functional.huber_loss(q, td_target, delta=1.0)
            optimisers[agent].zero_grad()
            loss.backward()
            optimisers[agent].step()

    for _ in range(20):
        team_update()
    started = time.perf_counter()
    for _ in range(args.updates):
        team_update()
    return args.updates / (time.perf_counter() - started)


GEMM_SIZE = 512
GEMM_CALLS = 16


def sgemm_rates(samples):
    """GFLOP/s of torch.mm on GEMM_SIZE square float32 matrices, per sample."""
    generator = torch.Generator().manual_seed(0)
    a = torch.rand(GEMM_SIZE, GEMM_SIZE, generator=generator)
    b = torch.rand(GEMM_SIZE, GEMM_SIZE, generator=generator)
    torch.mm(a, b)  # warm-up
    rates = []
    for _ in range(samples):
        started = time.perf_counter()
        for _ in range(GEMM_CALLS):
            torch.mm(a, b)
        rates.append(2 * GEMM_SIZE**3 * GEMM_CALLS / (time.perf_counter() - started) / 1e9)
    return rates


def flop_per_agent_update(hidden, dueling, batch):
    """As `boxpush bench update`: matrix products only, 2 FLOP per multiply-add."""
    widths = [STATE_DIM] + list(hidden)
    layers = list(zip(widths[:-1], widths[1:])) + [(widths[-1], NUM_ACTIONS)]
    if dueling:
        layers.append((widths[-1], 1))
    macs = [i * o for i, o in layers]
    return 2 * batch * (3 * sum(macs) + sum(macs[1:]))


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--config", default="config/strong.yaml",
                        help="task config: network sizes, dueling and gamma come from its agent section")
    parser.add_argument("--team", type=int, default=10)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--replay", type=int, default=10_000,
                        help="transitions in the replay memory (as `boxpush bench update`)")
    parser.add_argument("--updates", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with open(args.config) as f:
        dqn = YAML(typ="safe").load(f)["agent"]["ros__parameters"]["dqn"]
    args.hidden, args.dueling, args.gamma = dqn["hidden_sizes"], dqn["dueling"], dqn["gamma"]
    torch.set_num_threads(1)
    print(f"pytorch per-agent modules, {args.team} agents, batch {args.batch}, "
          f"hidden {args.hidden}, dueling {args.dueling}, 1 thread")
    rates = []
    gemm = []
    for seed in range(args.repeats):
        gemm += sgemm_rates(1)
        rates.append(measure(args, seed))
    for repeat, rate in enumerate(rates):
        print(f"pytorch per-agent modules, repeat {repeat}: {rate:,.1f} team updates/s")
    median = statistics.median(rates)
    micros = 1e6 / (median * args.team)
    flop = flop_per_agent_update(args.hidden, args.dueling, args.batch)
    rate = statistics.median(gemm)
    floor = flop / (rate * 1e3)
    print(f"pytorch per-agent modules, median: {median:,.1f} team updates/s "
          f"({median * args.team:,.0f} agent updates/s, {micros:.2f} us per agent update, "
          f"{flop / (micros * 1e3):.2f} GFLOP/s)")
    print(f"torch.mm {GEMM_SIZE}x{GEMM_SIZE} float32, 1 thread, native MKL "
          f"(MKL_CBWR={os.environ.get('MKL_CBWR', 'unset')}, "
          f"ATEN_CPU_CAPABILITY={os.environ.get('ATEN_CPU_CAPABILITY', 'unset')}, "
          f"torch {torch.__version__}, {torch.backends.cpu.get_cpu_capability()}): "
          f"median {rate:.2f} GFLOP/s over {len(gemm)} samples "
          f"(lowest {min(gemm):.2f}, highest {max(gemm):.2f})")
    print(f"native floor: {flop} FLOP / {rate:.2f} GFLOP/s = {floor:.2f} us per agent update; "
          f"pytorch per-agent modules at {micros / floor:.1f}x it")


if __name__ == "__main__":
    main()
