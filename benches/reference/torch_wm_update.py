#!/usr/bin/env python3
"""PyTorch reference for one whole DREAMer-VXS world-model update, timed like `vxs bench train`.

Same model as trainer/src/wm/ (docs/tensor-names.md): circular-conv encoder -> embedding;
RSSM with a GRU cell (PyTorch gate order), posterior MLP on [h; e], prior MLP on h, both
std = softplus + 0.1, reparameterised z; decoder linear -> ELU -> [C, L] -> convs with
nearest x2 upsampling -> sigmoid; reward and continue heads (2 x hidden ELU) on [h; z].
Loss: recon (squared error summed over beams, mean) + 1.5 * mean(max(1, KL)) + reward MSE
(target r + 0.5 * KL) + continue BCE; backward; global-norm clip at 100; Adam (lr 3e-4).

Run by hand, not in CI (needs torch in a virtualenv outside the repo):

    /work/venv-torch/bin/python benches/reference/torch_wm_update.py --preset paper [--reps 2]

Prints one line per shape and a last line `torch-wm: wm_50x50_s=A wm_16x32_s=B behaviour_s=C`,
where C is one behaviour update as `vxs bench train` times it (trainer/src/agent/behaviour.rs):
imagination of H = 15 steps from 2500 start states with a tanh-Gaussian actor (std =
softplus + 0.1) through the GRU and prior, reward and continue heads, lambda-returns
(lambda 0.95, gamma 0.99 x continue) bootstrapped on a slow critic, actor loss through the
dynamics with return scaling and entropy 1e-3, critic regression on the stopped returns,
two backward passes, clipped Adam steps for actor and critic (lr 8e-5). As in ours, the world
model and the slow critic take part with `requires_grad` off, so backward computes no
gradients for their weights (neither is stepped by this update).
"""
import argparse
import math
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

ARCH = {
    # enc_channels, kernels, strides, embed, deter, stoch, latent_hidden, head_hidden
    "paper": ([32, 64, 128], [5, 5, 3], [2, 2, 1], 256, 256, 32, 256, 256),
    "cpu": ([32, 64, 128], [5, 5, 3], [2, 2, 1], 256, 256, 32, 256, 256),
    "quick": ([16, 32, 32], [5, 5, 3], [2, 2, 1], 128, 128, 16, 128, 128),
}
BEAMS, ACTION, HEAD_LAYERS = 360, 2, 2


def conv(c_in, c_out, k, stride=1):
    return nn.Conv1d(c_in, c_out, k, stride=stride, padding=k // 2, padding_mode="circular")


def mlp(d_in, width, layers, d_out):
    mods, d = [], d_in
    for _ in range(layers):
        mods += [nn.Linear(d, width), nn.ELU()]
        d = width
    mods.append(nn.Linear(d, d_out))
    return nn.Sequential(*mods)


class WorldModel(nn.Module):
    def __init__(self, arch):
        super().__init__()
        ch, ks, ss, embed, deter, stoch, lh, hh = arch
        lens = [BEAMS]
        for s in ss:
            lens.append(math.ceil(lens[-1] / s))
        self.lens, self.ch = lens, ch
        c_in = [1] + ch[:-1]
        enc = []
        for i in range(3):
            enc += [conv(c_in[i], ch[i], ks[i], ss[i]), nn.ELU()]
        enc += [nn.Flatten(), nn.Linear(ch[-1] * lens[-1], embed), nn.ELU()]
        self.enc = nn.Sequential(*enc)
        self.deter, self.stoch = deter, stoch
        self.gru = nn.GRUCell(stoch + ACTION, deter)
        self.post = mlp(deter + embed, lh, 1, 2 * stoch)
        self.prior = mlp(deter, lh, 1, 2 * stoch)
        state = deter + stoch
        self.dec_fc = nn.Linear(state, ch[-1] * lens[-1])
        self.dec_convs = nn.ModuleList(
            [conv(ch[i], c_in[i], ks[i], 1) for i in reversed(range(3))]
        )
        self.dec_lens = [lens[i] for i in reversed(range(3))]
        self.reward = mlp(state, hh, HEAD_LAYERS, 1)
        self.cont = mlp(state, hh, HEAD_LAYERS, 1)

    def dist(self, out):
        mean, pre = out.chunk(2, -1)
        return mean, F.softplus(pre) + 0.1

    def loss(self, obs, prev_action, reward, cont, is_first, eps):
        b, t, _ = obs.shape
        e = self.enc(obs.reshape(b * t, 1, BEAMS)).reshape(b, t, -1)
        h = obs.new_zeros(b, self.deter)
        z = obs.new_zeros(b, self.stoch)
        keep = 1.0 - is_first
        hs, zs, qm, qs, pm, ps = [], [], [], [], [], []
        for i in range(t):
            k = keep[:, i : i + 1]
            h = self.gru(torch.cat([z * k, prev_action[:, i] * k], -1), h * k) * k
            pmean, pstd = self.dist(self.prior(h))
            qmean, qstd = self.dist(self.post(torch.cat([h, e[:, i]], -1)))
            z = qmean + qstd * eps[:, i]
            hs.append(h), zs.append(z), qm.append(qmean), qs.append(qstd)
            pm.append(pmean), ps.append(pstd)
        st = lambda v: torch.stack(v, 1)
        feat = torch.cat([st(hs), st(zs)], -1)
        qm, qs, pm, ps = st(qm), st(qs), st(pm), st(ps)
        x = F.elu(self.dec_fc(feat.reshape(b * t, -1))).reshape(b * t, self.ch[-1], self.lens[-1])
        for j, (c, ln) in enumerate(zip(self.dec_convs, self.dec_lens)):
            if x.shape[-1] != ln:
                x = F.interpolate(x, size=ln, mode="nearest")
            x = c(x)
            if j + 1 < len(self.dec_convs):
                x = F.elu(x)
        recon = torch.sigmoid(x).reshape(b, t, BEAMS)
        recon_loss = (recon - obs).pow(2).sum(-1).mean()
        kl = (torch.log(ps / qs) + (qs.pow(2) + (qm - pm).pow(2)) / (2 * ps.pow(2)) - 0.5).sum(-1)
        kl_free = kl.clamp(min=1.0).mean()
        target = reward + 0.5 * kl.detach()
        reward_loss = (self.reward(feat).squeeze(-1) - target).pow(2).mean()
        cont_loss = F.binary_cross_entropy_with_logits(self.cont(feat).squeeze(-1), cont)
        return recon_loss + 1.5 * kl_free + reward_loss + cont_loss


class Behaviour(nn.Module):
    def __init__(self, arch):
        super().__init__()
        state, hh = arch[4] + arch[5], arch[7]
        self.actor = mlp(state, hh, HEAD_LAYERS, 2 * ACTION)
        self.critic = mlp(state, hh, HEAD_LAYERS, 1)
        self.slow = mlp(state, hh, HEAD_LAYERS, 1)
        self.slow.load_state_dict(self.critic.state_dict())

    def losses(self, wm, h, z, horizon=15, lam=0.95, gamma=0.99, eta=1e-3, scale=1.0):
        feats, logps = [torch.cat([h, z], -1)], []
        for _ in range(horizon):
            mean, pre = self.actor(feats[-1].detach()).chunk(2, -1)
            std = F.softplus(pre) + 0.1
            eps = torch.randn_like(mean)
            u = mean + std * eps
            a = torch.tanh(u)
            logp = (-0.5 * eps.pow(2) - std.log() - 0.5 * math.log(2 * math.pi)).sum(-1)
            logp = logp - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(-1)
            h = wm.gru(torch.cat([z, a], -1), h)
            pm, ps = wm.dist(wm.prior(h))
            z = pm + ps * torch.randn_like(pm)
            feats.append(torch.cat([h, z], -1))
            logps.append(logp)
        feat = torch.stack(feats, 0)
        after = feat[1:]
        reward = wm.reward(after).squeeze(-1)
        disc = torch.sigmoid(wm.cont(after).squeeze(-1)) * gamma
        value = self.slow(feat).squeeze(-1)
        nxt, rets = value[horizon], []
        for k in reversed(range(horizon)):
            nxt = reward[k] + disc[k] * (value[k + 1] * (1 - lam) + nxt * lam)
            rets.append(nxt)
        ret = torch.stack(rets[::-1], 0)
        w = torch.cumprod(torch.cat([torch.ones_like(disc[:1]), disc[:-1].detach()], 0), 0)
        ent = -torch.stack(logps, 0)
        actor = -(w * ret).mean() / scale - eta * (w * ent).mean()
        v = self.critic(feat[:-1].detach()).squeeze(-1)
        critic = 0.5 * (w * (v - ret.detach()).pow(2)).mean()
        return actor, critic


def behaviour_update(wm, beh, opts, h, z):
    actor, critic = beh.losses(wm, h, z)
    for o in opts:
        o.zero_grad(set_to_none=True)
    actor.backward()
    critic.backward()
    torch.nn.utils.clip_grad_norm_(beh.actor.parameters(), 100.0)
    torch.nn.utils.clip_grad_norm_(beh.critic.parameters(), 100.0)
    for o in opts:
        o.step()
    with torch.no_grad():
        for ps, pc in zip(beh.slow.parameters(), beh.critic.parameters()):
            ps.mul_(0.98).add_(0.02 * pc)


def batch(b, t, stoch, gen):
    u = torch.rand(b * t, 3, generator=gen) * 2 - 1
    ang = torch.arange(BEAMS, dtype=torch.float32) * math.pi / 180
    f = 1 + (u[:, 2:3] + 1) * 2
    obs = (0.5 + 0.3 * u[:, 0:1] * torch.sin(f * ang + u[:, 1:2] * 3.1)).clamp(0, 1)
    is_first = torch.zeros(b, t)
    is_first[:, 0] = 1
    return (
        obs.reshape(b, t, BEAMS),
        torch.rand(b, t, ACTION, generator=gen) * 2 - 1,
        torch.randn(b, t, generator=gen),
        torch.ones(b, t),
        is_first,
        torch.randn(b, t, stoch, generator=gen),
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="paper", choices=sorted(ARCH))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    arch = ARCH[args.preset]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, preset {args.preset}")
    print(f"{'shape':<8} {'fwd_s':>8} {'bwd_s':>8} {'adam_s':>8} {'total_s':>8} {'scans/s':>9}")
    res = {}
    for b, t in [(16, 32), (50, 50)]:
        wm = WorldModel(arch)
        opt = torch.optim.Adam(wm.parameters(), lr=3e-4, eps=1e-8)
        data = batch(b, t, arch[5], gen)
        acc = [0.0, 0.0, 0.0]
        for rep in range(args.reps + 1):
            t0 = time.perf_counter()
            loss = wm.loss(*data)
            t1 = time.perf_counter()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            t2 = time.perf_counter()
            torch.nn.utils.clip_grad_norm_(wm.parameters(), 100.0)
            opt.step()
            t3 = time.perf_counter()
            if rep > 0:
                acc[0] += t1 - t0
                acc[1] += t2 - t1
                acc[2] += t3 - t2
        f, bw, ad = (a / args.reps for a in acc)
        tot = f + bw + ad
        res[(b, t)] = tot
        print(f"{b}x{t:<5} {f:>8.3f} {bw:>8.3f} {ad:>8.3f} {tot:>8.3f} {b * t / tot:>9.0f}")
    wm = WorldModel(arch).requires_grad_(False)
    beh = Behaviour(arch)
    beh.slow.requires_grad_(False)
    opts = [
        torch.optim.Adam(beh.actor.parameters(), lr=8e-5),
        torch.optim.Adam(beh.critic.parameters(), lr=8e-5),
    ]
    n = 50 * 50
    h = torch.randn(n, arch[4], generator=gen).tanh()
    z = torch.randn(n, arch[5], generator=gen)
    tot = 0.0
    for rep in range(args.reps + 1):
        t0 = time.perf_counter()
        behaviour_update(wm, beh, opts, h, z)
        if rep > 0:
            tot += time.perf_counter() - t0
    beh_s = tot / args.reps
    print(f"behaviour update ({n} start states, H 15): {beh_s:.3f} s")
    print(
        f"torch-wm: wm_50x50_s={res[(50, 50)]:.3f} wm_16x32_s={res[(16, 32)]:.3f} behaviour_s={beh_s:.3f}"
    )


if __name__ == "__main__":
    main()
