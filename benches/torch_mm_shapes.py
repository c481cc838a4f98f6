"""What libtorch's own `torch.mm` reaches at the matrix shapes of one agent update on the
authors' network (9 -> 16 -> 1 + 6, batch 32), against the 512x512 product that
`boxpush bench update`'s floor is measured with. One thread, the venv's torch (the same
libtorch tch uses); MKL as this process finds it unless MKL_CBWR is set.

Why: the floor assumes the update's 56,320 FLOP could run at the 512x512 rate. At these
shapes a single `mm` call takes longer than that whole floor, so the 2x goal cannot be
reached by libtorch either on this network; see README, "The same bench on the authors'
network". Prints, per shape, the median of 7 repeats of `calls` products.

Usage: .venv/bin/python benches/torch_mm_shapes.py   (e.g. under `taskset -c 1`)
"""

import time

import torch

# (rows, inner, cols, calls): the 512x512 yardstick, then the update's products: the
# forward layers (batch x in x out), the weight gradients (in x batch x out) and the
# input gradient of the head (batch x 8 x 16; both heads padded to 8 columns).
SHAPES = [
    (512, 512, 512, 16),
    (32, 9, 16, 20000),
    (32, 16, 8, 20000),
    (9, 32, 16, 20000),
    (16, 32, 8, 20000),
    (32, 8, 16, 20000),
]


def rate(rows, inner, cols, calls):
    a, b = torch.rand(rows, inner), torch.rand(inner, cols)
    for _ in range(100):
        torch.mm(a, b)
    seconds = []
    for _ in range(7):
        started = time.perf_counter()
        for _ in range(calls):
            torch.mm(a, b)
        seconds.append((time.perf_counter() - started) / calls)
    median = sorted(seconds)[len(seconds) // 2]
    return 2 * rows * inner * cols / median / 1e9, median * 1e6


def main():
    torch.set_num_threads(1)
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, 1 thread, MKL_CBWR={__import__('os').environ.get('MKL_CBWR', 'unset')}")
    for rows, inner, cols, calls in SHAPES:
        gflops, micros = rate(rows, inner, cols, calls)
        print(f"mm [{rows}x{inner}] x [{inner}x{cols}]: {gflops:6.2f} GFLOP/s, {micros:8.2f} us a call")


if __name__ == "__main__":
    main()
