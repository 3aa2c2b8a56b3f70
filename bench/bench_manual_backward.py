"""Is autograd's bookkeeping what keeps the update above its floor?  (speed issue, target 1)

Times forward + backward of one SAC twin-Q trunk (mlp-2, 2 members, HalfCheetah-v5 input 23, width
256, batch 256) two ways, interleaved: autograd, and an explicit backward written with the same
matmuls (weight and bias gradients into preallocated buffers, ReLU masks applied in place, no graph).
If the explicit one were much faster, a hand-written trunk backward would be worth its code.

    python bench/bench_manual_backward.py
"""

from __future__ import annotations

import os
import statistics
import time

import torch

from d2rl import runtime


def main() -> None:
    runtime.keep_freed_memory()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    k, b, d_in, w = 2, 256, 23, 256
    x = torch.randn(k, b, d_in)
    ws = [torch.randn(k, d_in, w) * 0.1, torch.randn(k, w, w) * 0.05, torch.randn(k, w, 1) * 0.05]
    bs = [torch.randn(k, 1, w) * 0.1, torch.randn(k, 1, w) * 0.1, torch.randn(k, 1, 1)]
    params = [t.clone().requires_grad_(True) for t in ws + bs]
    grads = [torch.empty_like(t) for t in ws + bs]

    def forward(w1, w2, w3, b1, b2, b3):
        h1 = torch.relu_(torch.baddbmm(b1, x, w1))
        h2 = torch.relu_(torch.baddbmm(b2, h1, w2))
        return h1, h2, torch.baddbmm(b3, h2, w3)

    def with_autograd() -> None:
        forward(*params)[2].sum().backward()
        for p in params:
            p.grad = None

    def explicit() -> None:
        h1, h2, y = forward(*ws, *bs)
        g = torch.ones_like(y)
        for layer, h_in, h_out in ((2, h2, h2), (1, h1, h1), (0, x, None)):
            torch.bmm(h_in.transpose(1, 2), g, out=grads[layer])
            torch.sum(g, 1, keepdim=True, out=grads[3 + layer])
            if h_out is not None:
                g = torch.bmm(g, ws[layer].transpose(1, 2)).mul_(h_out > 0)

    # the explicit backward computes the same gradients
    forward(*params)[2].sum().backward()
    explicit()
    for p, g in zip(params, grads):
        torch.testing.assert_close(p.grad, g, rtol=1e-4, atol=1e-4)
        p.grad = None

    times = {"autograd": [], "explicit": []}
    for f in (with_autograd, explicit):
        for _ in range(5):
            f()
    for _ in range(100):
        for name, f in (("autograd", with_autograd), ("explicit", explicit)):
            t = time.perf_counter()
            f()
            times[name].append(time.perf_counter() - t)
    print(f"mlp-2 twin-Q trunk, forward + backward, 2 members, batch {b}, width {w}, 1 thread, "
          f"torch {torch.__version__}, load {os.getloadavg()[0]:.2f}; medians of 100 interleaved")
    for name, ts in times.items():
        print(f"  {name:<9} {statistics.median(ts) * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
