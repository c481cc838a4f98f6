"""Peer for `boxpush bench update`: the same team of independent DQN agents
written the ordinary way, as one PyTorch module, optimiser and replay sample
per agent in a Python loop. One "team update" is one gradient step of every
agent: sample its minibatch, TD target under no_grad from its target
network, gather, Huber loss, Adam step. Prints team updates/s per repeat and
the median. CPU, one thread.

Run by scripts/bench-update with the venv's torch (the same libtorch tch uses).
"""

import argparse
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
    rates = [measure(args, seed) for seed in range(args.repeats)]
    for repeat, rate in enumerate(rates):
        print(f"pytorch per-agent modules, repeat {repeat}: {rate:,.1f} team updates/s")
    print(f"pytorch per-agent modules, median: {statistics.median(rates):,.1f} team updates/s")


if __name__ == "__main__":
    main()
