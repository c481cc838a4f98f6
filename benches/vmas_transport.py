"""Peer for `boxpush bench world`: VMAS's `transport` scenario (agents push a
package), discrete random actions, CPU, one thread. Prints env-steps/s per
repeat and the median, for each number of vectorised environments.

Run by scripts/bench-world, which installs benches/requirements-peer.txt.
"""

import argparse
import statistics
import time

import torch
import vmas


def measure(num_envs: int, steps: int, seed: int) -> float:
    env = vmas.make_env(
        scenario="transport",
        num_envs=num_envs,
        device="cpu",
        continuous_actions=False,
        seed=seed,
        n_agents=4,
    )
    env.reset()
    generator = torch.Generator().manual_seed(seed)
    # Warm-up steps are not timed: the first calls allocate.
    for _ in range(5):
        env.step([torch.randint(0, 5, (num_envs, 1), generator=generator) for _ in env.agents])
    started = time.perf_counter()
    for _ in range(steps):
        actions = [torch.randint(0, 5, (num_envs, 1), generator=generator) for _ in env.agents]
        env.step(actions)
    return num_envs * steps / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 1024])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    for num_envs in args.envs:
        rates = [measure(num_envs, args.steps, args.seed + r) for r in range(args.repeats)]
        for repeat, rate in enumerate(rates):
            print(f"vmas transport, {num_envs} envs, repeat {repeat}: {rate:,.0f} env-steps/s")
        print(f"vmas transport, {num_envs} envs, median: {statistics.median(rates):,.0f} env-steps/s")


if __name__ == "__main__":
    main()
