#!/usr/bin/env python3
"""PyTorch reference for the conv-VAE forward+backward timed in benches/train_ops.rs.

Same layers as trainer/src/ops/conv_vae.rs (circular convs, ELU, nearest x2 upsampling,
sigmoid, MSE). Run by hand, not in CI:

    /work/venv-torch/bin/python benches/reference/torch_conv_vae.py [--threads 2] [--reps 3]

Prints one line per batch size and a last line `torch-conv-vae: b2500_s=A b512_s=B`.
"""
import argparse
import math
import time

import torch
import torch.nn as nn


def conv(c_in, c_out, k, stride):
    return nn.Conv1d(c_in, c_out, k, stride=stride, padding=k // 2, padding_mode="circular")


class ConvVae(nn.Module):
    def __init__(self):
        super().__init__()
        self.enc = nn.Sequential(
            conv(1, 32, 5, 2), nn.ELU(),
            conv(32, 64, 5, 2), nn.ELU(),
            conv(64, 128, 3, 1), nn.ELU(),
            nn.Flatten(), nn.Linear(11520, 256),
        )
        self.dec_lin = nn.Sequential(nn.Linear(256, 11520), nn.ELU())
        self.dec = nn.Sequential(
            conv(128, 64, 3, 1), nn.ELU(),
            nn.Upsample(scale_factor=2, mode="nearest"), conv(64, 32, 5, 1), nn.ELU(),
            nn.Upsample(scale_factor=2, mode="nearest"), conv(32, 1, 5, 1),
            nn.Sigmoid(),
        )

    def forward(self, obs):
        e = self.enc(obs)
        d = self.dec_lin(e).view(-1, 128, 90)
        return self.dec(d)


def scans(n, gen):
    u = torch.rand(n, 3, generator=gen) * 2 - 1
    t = torch.arange(360, dtype=torch.float32) * math.pi / 180
    f = 1 + (u[:, 2:3] + 1) * 2
    x = 0.5 + 0.3 * u[:, 0:1] * torch.sin(f * t + u[:, 1:2] * 3.1)
    return x.clamp(0, 1).unsqueeze(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--batches", type=int, nargs="+", default=[2500, 512])
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(1)
    model = ConvVae()
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}")
    result = {}
    for n in args.batches:
        obs = scans(n, gen)
        times = []
        for rep in range(args.reps + 1):  # first run is a warm-up
            model.zero_grad(set_to_none=True)
            t0 = time.perf_counter()
            loss = ((model(obs) - obs) ** 2).mean()
            loss.backward()
            dt = time.perf_counter() - t0
            if rep > 0:
                times.append(dt)
        best = min(times)
        result[n] = best
        print(f"batch {n}: forward+backward best {best:.3f} s, runs {[round(t, 3) for t in times]}, loss {loss.item():.5f}")
    print("torch-conv-vae: " + " ".join(f"b{n}_s={result[n]:.3f}" for n in args.batches))


if __name__ == "__main__":
    main()
