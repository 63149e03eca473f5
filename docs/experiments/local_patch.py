"""Scratch experiment for issue 6: does a local view of the map help on unseen maps?

Trains the paper's CAE-code + LSTM (residual, 1 output) closed loop on data/general_cpu
(200 varied-generator maps x 100 anywhere pairs, 32 nodes), with or without a P x P patch of
the network image around the previous node as an extra input, same budget; evaluates
network-only success on 20 unseen maps of the paper generator (anywhere and Cs -> Cg queries).
The product has the idea since session 6 (``PathLSTMConfig.patch_size``, all engines); this
script stays as the record of the measurement that chose it.

    scripts/with_env.sh env OPENBLAS_NUM_THREADS=1 PYTHONPATH=src/lstm_planner_core \
        python docs/experiments/local_patch.py P EPOCHS OUT.json      (P = 0: no patch)

Needs ``data/general_cpu/dataset`` and ``runs/general_cpu/cae/model.pt`` (made by
``scripts/train_general.sh`` with MAPS=200 PAIRS=100 FILTER=resample NODES=32
WORK=runs/general_cpu DATA=data/general_cpu). An experiment, not part of the product: the
network here is written out in torch only (no numpy or C engine), to learn whether the idea
is worth building in.

Result (session 5, 2 CPU cores, 30 epochs each, one torch thread, ~37 min per run):

    patch   unseen, anywhere (mean / median / min)   unseen, Cs -> Cg (mean / median / min)
    none    45.8 / 45.5 / 23.3 %                      14.9 / 0.0 / 0.0 %
    9 x 9   65.8 / 68.8 / 37.7 %                      32.4 / 19.2 / 0.0 %
    15 x 15 70.8 / 71.7 / 44.0 %                      42.3 / 34.0 / 0.0 %
(15 x 15 ran alone on a core: 10 min.)
"""
import json
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from lstm_planner_core.checkpoint import load_cae
from lstm_planner_core.dataset import load_dataset
from lstm_planner_core.evaluate import (
    anywhere_queries,
    paths_free_world,
    random_queries,
    unseen_environments,
)
from lstm_planner_core.frames import NetworkFrame
from lstm_planner_core.training import _collision_term, clearance_field

P, EPOCHS, OUT = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
torch.manual_seed(0)
torch.set_num_threads(1)
CELL = 2.0 / 100


class Net(nn.Module):
    def __init__(self, patch: int, h: int = 120):
        super().__init__()
        self.patch = patch
        self.code = nn.Linear(108, 120)
        self.path = nn.Linear(4, 120)
        extra = 0
        if patch:
            self.patch_branch = nn.Linear(patch * patch, 64)
            extra = 64
            k = torch.arange(patch, dtype=torch.float32) - patch // 2
            gy, gx = torch.meshgrid(k, k, indexing="ij")
            self.register_buffer("offsets", torch.stack([gx, gy], -1).reshape(-1, 2) * CELL)
        self.l0 = nn.LSTMCell(240 + extra, h)
        self.l1 = nn.LSTMCell(h, h)
        self.head = nn.Linear(h, 2)

    def patches(self, images, prev):
        grid = (prev[:, None, :] + self.offsets[None]).reshape(prev.shape[0], 1, -1, 2)
        out = F.grid_sample(images, grid, mode="nearest", padding_mode="border",
                            align_corners=False)
        return out.reshape(prev.shape[0], -1)

    def rollout(self, codes, images, starts, goals, steps, teacher=None, tf=0.0, noise=0.0):
        b = starts.shape[0]
        cf = torch.tanh(self.code(codes))
        s0 = (starts.new_zeros(b, 120), starts.new_zeros(b, 120))
        s1 = (starts.new_zeros(b, 120), starts.new_zeros(b, 120))
        prev, out = starts, []
        for k in range(steps):
            parts = [torch.tanh(self.path(torch.cat([prev, goals], 1))), cf]
            if self.patch:
                parts.append(torch.tanh(self.patch_branch(self.patches(images, prev))))
            s0 = self.l0(torch.cat(parts, 1), s0)
            s1 = self.l1(s0[0], s1)
            node = prev + self.head(s1[0])
            out.append(node)
            prev = node
            if teacher is not None:
                if tf > 0:
                    m = (torch.rand(b, 1) < tf).float()
                    prev = m * teacher[:, k] + (1 - m) * prev
                if noise > 0:
                    prev = prev + noise * torch.randn_like(prev)
        return torch.stack(out, 1)


samples = load_dataset("data/general_cpu/dataset")
cae = load_cae("runs/general_cpu/cae/model.pt").model.eval()
images, paths, maps = [], [], []
for m, ms in enumerate(samples):
    fr = NetworkFrame.for_map(ms.occupancy)
    images.append(fr.image(ms.occupancy.blocked()))
    paths.append(fr.world_to_net(np.asarray(ms.paths, np.float64)))
    maps.append(np.full(len(ms.paths), m))
images = np.stack(images).astype(np.float32)
with torch.no_grad():
    codes = cae.encode(torch.from_numpy(images)).float()
img_t = torch.from_numpy(images)[:, None]
fields = torch.from_numpy(np.stack([clearance_field(i) for i in images])[:, None])
paths = torch.from_numpy(np.concatenate(paths).astype(np.float32))
maps = torch.from_numpy(np.concatenate(maps))
extra = 2
paths = torch.cat([paths, paths[:, -1:].expand(-1, extra, -1)], 1)
n, t = paths.shape[0], paths.shape[1]
print(f"{len(samples)} maps, {n} paths x {t} nodes, patch {P}", flush=True)

net = Net(P)
opt = torch.optim.Adam(net.parameters(), lr=2e-3)
sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, EPOCHS, eta_min=4e-5)
t0 = time.time()
for epoch in range(EPOCHS):
    net.train()
    tf = max(0.0, 0.5 * (1 - epoch / 5))
    perm = torch.randperm(n)
    tot = 0.0
    for lo in range(0, n, 200):
        idx = perm[lo:lo + 200]
        p = paths[idx]
        mi = maps[idx]
        pred = net.rollout(codes[mi], img_t[mi], p[:, 0], p[:, -1], t - 1, teacher=p[:, 1:],
                           tf=tf, noise=0.005)
        loss = ((pred - p[:, 1:]) ** 2).sum(-1).mean()
        mask = torch.ones(pred.shape[:2], dtype=torch.bool)
        loss = loss + 1.0 * _collision_term(pred, p[:, 0], mask, fields[mi], 0.02, 4)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        tot += float(loss.detach()) * len(idx)
    sched.step()
    print(f"epoch {epoch + 1} loss {tot / n:.5f} {time.time() - t0:.0f}s", flush=True)


def recall(net, code, image, s, g, max_steps=60, thr=0.05):
    with torch.no_grad():
        b = s.shape[0]
        st = torch.from_numpy(s).float()
        go = torch.from_numpy(g).float()
        nodes = net.rollout(code.expand(b, -1), image.expand(b, -1, -1, -1), st, go,
                            max_steps).double().numpy()
    d = np.linalg.norm(nodes - g[:, None], axis=-1)
    hit = d <= thr
    first = np.where(hit.any(1), hit.argmax(1), max_steps - 1)
    out = np.full((b, max_steps + 2, 2), np.nan)
    out[:, 0] = s
    lengths = np.zeros(b, np.int64)
    for i in range(b):
        k = first[i] if hit[i].any() else max_steps   # replace the node within thr by the goal
        out[i, 1:k + 1] = nodes[i, :k]
        out[i, k + 1] = g[i]
        lengths[i] = k + 2
    return out, lengths


net.eval()
res = {"patch": P, "epochs": EPOCHS, "train_s": time.time() - t0}
for kind in ("anywhere", "paper"):
    rates = []
    for i, env in enumerate(unseen_environments(20, 0)):
        occ = env.occupancy
        fr = NetworkFrame.for_map(occ)
        img = fr.image(occ.blocked()).astype(np.float32)
        with torch.no_grad():
            code = cae.encode(torch.from_numpy(img[None])).float()
        if kind == "paper":
            s, g = random_queries(300, 1000 + i)
        else:
            s, g = anywhere_queries(occ, 300, 1000 + i)
        out, lengths = recall(net, code, torch.from_numpy(img)[None, None], fr.world_to_net(s),
                              fr.world_to_net(g))
        world = fr.net_to_world(out)
        world[np.arange(len(s)), 0] = s
        world[np.arange(len(s)), lengths - 1] = g
        rates.append(float(paths_free_world(occ, world, lengths).mean()))
    res[kind] = {"mean": float(np.mean(rates)), "median": float(np.median(rates)),
                 "min": float(np.min(rates))}
    print(kind, res[kind], flush=True)
json.dump(res, open(OUT, "w"), indent=1)
