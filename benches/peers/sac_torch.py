#!/usr/bin/env python3
"""The PyTorch peer of `psac bench sac`: a CleanRL-style SAC update at psac's sizes.

    python3 benches/peers/sac_torch.py --batch 500 --hidden 128,256,128 --threads 2 --json

It prints the median rate of `--rounds` rounds of `--updates` updates, after `--warmup`.

One update is what CleanRL's `sac_continuous_action.py` does per gradient step, at the sizes
psac's learner uses (observation 30, action 6, the same hidden widths, twin critics, a 12-wide
actor head split into mean and log-std, log-std squashed into [-5, 2]):

1. sample a minibatch from a replay buffer (tensors in memory, uniform indices);
2. the soft Bellman target under `torch.no_grad()` (a' ~ pi(.|s'), the smaller target critic);
3. one Adam step of both critics on the sum of their MSEs;
4. one Adam step of the actor on E[alpha log pi(a|s) - min Q(s, a)], a reparameterised;
5. one Adam step of log alpha on E[-log alpha (log pi(a|s) + target entropy)];
6. Polyak averaging of the target critics (tau = 0.005).

CleanRL updates the actor twice every second step (policy_frequency = 2); here it is updated
on every step, as psac does, so both sides do the same work per update. The replay buffer
holds random data: the rate does not depend on the values. `psac bench sac --peer` runs this
script with the same sizes and thread count and prints both rates side by side.
"""

import argparse
import json
import sys
import time


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--batch", type=int, default=500)
    p.add_argument("--hidden", default="128,256,128", help="comma-separated widths")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--updates", type=int, default=100, help="timed updates per round")
    p.add_argument("--rounds", type=int, default=3, help="timed rounds (the median is reported)")
    p.add_argument("--warmup", type=int, default=20, help="untimed updates first")
    p.add_argument("--buffer", type=int, default=100_000, help="replay rows")
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument(
        "--serve",
        action="store_true",
        help="after the warm-up print a JSON line {ready, torch, device, threads}, then for "
        "each line N on stdin time N updates and print {updates_per_s} (psac interleaves its "
        "own rounds with these, so that both see the same machine)",
    )
    a = p.parse_args()

    try:
        import torch
        import torch.nn as nn
        import torch.nn.functional as F
    except ImportError:
        print("PyTorch is not installed: pip install torch", file=sys.stderr)
        sys.exit(3)

    if a.threads > 0:
        torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    dev = torch.device(a.device)
    obs_dim, act_dim = 30, 6
    hidden = [int(h) for h in a.hidden.split(",") if h]
    log_std_min, log_std_max = -5.0, 2.0
    gamma, tau, lr_q, lr_pi, lr_alpha = 0.99, 0.005, 3e-4, 3e-4, 3e-4
    target_entropy = -float(act_dim)

    def mlp(inp, out):
        layers, w = [], inp
        for h in hidden:
            layers += [nn.Linear(w, h), nn.ReLU()]
            w = h
        layers.append(nn.Linear(w, out))
        return nn.Sequential(*layers)

    class SoftQ(nn.Module):
        def __init__(self):
            super().__init__()
            self.net = mlp(obs_dim + act_dim, 1)

        def forward(self, x, a):
            return self.net(torch.cat([x, a], 1))

    class Actor(nn.Module):
        def __init__(self):
            super().__init__()
            self.net = mlp(obs_dim, 2 * act_dim)

        def get_action(self, x):
            mean, log_std = self.net(x).chunk(2, dim=-1)
            log_std = torch.tanh(log_std)
            log_std = log_std_min + 0.5 * (log_std_max - log_std_min) * (log_std + 1)
            normal = torch.distributions.Normal(mean, log_std.exp())
            x_t = normal.rsample()
            y_t = torch.tanh(x_t)
            log_prob = normal.log_prob(x_t) - torch.log(1 - y_t.pow(2) + 1e-6)
            return y_t, log_prob.sum(1, keepdim=True)

    actor = Actor().to(dev)
    qf1, qf2 = SoftQ().to(dev), SoftQ().to(dev)
    qf1_t, qf2_t = SoftQ().to(dev), SoftQ().to(dev)
    qf1_t.load_state_dict(qf1.state_dict())
    qf2_t.load_state_dict(qf2.state_dict())
    q_opt = torch.optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=lr_q)
    pi_opt = torch.optim.Adam(actor.parameters(), lr=lr_pi)
    log_alpha = torch.zeros(1, requires_grad=True, device=dev)
    a_opt = torch.optim.Adam([log_alpha], lr=lr_alpha)

    n = a.buffer
    buf_obs = torch.randn(n, obs_dim, device=dev)
    buf_act = torch.rand(n, act_dim, device=dev) * 2 - 1
    buf_rew = torch.randn(n, 1, device=dev)
    buf_next = torch.randn(n, obs_dim, device=dev)
    buf_done = (torch.rand(n, 1, device=dev) < 0.05).float()

    def update():
        idx = torch.randint(0, n, (a.batch,), device=dev)
        obs, act, rew = buf_obs[idx], buf_act[idx], buf_rew[idx]
        nxt, done = buf_next[idx], buf_done[idx]
        alpha = log_alpha.exp().item()
        with torch.no_grad():
            next_a, next_logp = actor.get_action(nxt)
            min_q_next = torch.min(qf1_t(nxt, next_a), qf2_t(nxt, next_a)) - alpha * next_logp
            next_q = rew + (1 - done) * gamma * min_q_next
        qf_loss = F.mse_loss(qf1(obs, act), next_q) + F.mse_loss(qf2(obs, act), next_q)
        q_opt.zero_grad()
        qf_loss.backward()
        q_opt.step()

        pi, logp = actor.get_action(obs)
        min_q_pi = torch.min(qf1(obs, pi), qf2(obs, pi))
        actor_loss = (alpha * logp - min_q_pi).mean()
        pi_opt.zero_grad()
        actor_loss.backward()
        pi_opt.step()

        alpha_loss = (-log_alpha.exp() * (logp.detach() + target_entropy)).mean()
        a_opt.zero_grad()
        alpha_loss.backward()
        a_opt.step()

        with torch.no_grad():
            for net, tgt in ((qf1, qf1_t), (qf2, qf2_t)):
                for p_, tp in zip(net.parameters(), tgt.parameters()):
                    tp.data.copy_(tau * p_.data + (1 - tau) * tp.data)
        return qf_loss

    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize()

    for _ in range(a.warmup):
        update()
    sync()

    def timed(n):
        start = time.perf_counter()
        for _ in range(n):
            loss = update()
        loss.detach().item()  # the statistics on the host, as psac reads them each update
        sync()
        return n / (time.perf_counter() - start)

    info = {
        "peer": "pytorch",
        "torch": torch.__version__,
        "device": str(dev),
        "threads": torch.get_num_threads(),
    }
    if a.serve:
        print(json.dumps(dict(info, ready=True)), flush=True)
        for line in sys.stdin:
            if line.strip():
                print(json.dumps({"updates_per_s": timed(int(line))}), flush=True)
        return
    rates = [timed(a.updates) for _ in range(a.rounds)]
    out = dict(
        info,
        batch=a.batch,
        hidden=hidden,
        updates=a.updates,
        rounds=a.rounds,
        round_updates_per_s=rates,
        updates_per_s=sorted(rates)[len(rates) // 2],
    )
    if a.json:
        print(json.dumps(out))
    else:
        print(
            f"PyTorch {out['torch']} on {out['device']} ({out['threads']} threads): "
            f"{out['updates_per_s']:.1f} SAC updates/s at batch {a.batch}, hidden {hidden}"
        )


if __name__ == "__main__":
    main()
