"""What an autoencoder training step is made of: forward + backward times of its pieces.

    python benchmarks/profile_train.py --json results/profile/train_pieces.json

Random inputs of SDD's shapes (batch 256, 8 neighbours, 12 % of them valid, feature width 32):
the social encoder of each window dense and with packed neighbours (SDD's setting); its
trajectory GRU alone over all nine nodes; the message part alone (the node encoder replaced by a constant); the whole
autoencoder loss of the window with SDD's settings, and the same without the social encoder. Each is `jax.grad` of the summed squared output, jitted, median of 20
calls after one warm-up. Run it with nothing else on the machine.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

B, N, F, C = 256, 8, 32, 16


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", required=True)
    args = ap.parse_args(argv)
    import jax
    import jax.numpy as jnp

    from bench import median_ms

    from dpiu_jax.nn import encoders as E
    from dpiu_jax.nn.layers import gru_scan
    from dpiu_jax.nn.intention import IntentionNet

    key = jax.random.key(0)
    out = {}
    for t in (8, 6, 4):
        past = jax.random.normal(key, (B, t, 2))
        nbr = jax.random.normal(jax.random.key(1), (B, N, t, 2))
        mask = jax.random.bernoulli(jax.random.key(2), 0.12, (B, N))
        p = E.SocialEncoder(F, C, 1).init(key, past, nbr, mask)
        row = {}
        for name, mod in (("fused", E.SocialEncoder(F, C, 1)),
                          ("fused_packed_0.25", E.SocialEncoder(F, C, 1, nbr_fraction=0.25))):
            g = jax.jit(jax.grad(lambda p, m=mod: (m.apply(p, past, nbr, mask) ** 2).sum()))
            row[f"social_{name}_ms"] = median_ms(g, p)
        x = jax.random.normal(key, (B * (N + 1), t, C))
        sw = lambda p: E.SocialEncoder(F, C, 1).apply(p, method=E.SocialEncoder.weights)
        gw = sw(p).node_encoder.gru
        row["node_gru_all_nodes_ms"] = median_ms(jax.jit(jax.grad(lambda gw: (gru_scan(gw, x) ** 2).sum())), gw)
        orig = E.st_encode
        E.st_encode = lambda w, x, fused=False: x[..., 0, :1] * jnp.ones((F,))
        try:
            g = jax.jit(jax.grad(lambda p: (E.social_encode(sw(p), past, nbr, mask) ** 2).sum()))
            row["social_fused_messages_only_ms"] = median_ms(g, p)
        finally:
            E.st_encode = orig
        # the whole autoencoder loss of this window (SDD's encoder settings), then without its
        # social encoder (replaced by zeros): what the rest of the network costs
        net = IntentionNet(window=t, feat_dim=F, conv_channels=C, nbr_fraction=0.25)
        fut = jax.random.normal(jax.random.key(3), (B, 2, 2))
        pn = net.init(key, past, nbr, mask, fut)

        def ae_loss(pn):
            dest, recon, _, _ = net.apply(pn, past, nbr, mask, fut)
            return (dest ** 2).sum() + (recon ** 2).sum()
        row["autoencoder_loss_ms"] = median_ms(jax.jit(jax.grad(ae_loss)), pn)
        orig = E.social_encode
        E.social_encode = lambda pp, past, *a: jnp.zeros((past.shape[0], F))
        try:
            row["autoencoder_loss_without_social_ms"] = median_ms(jax.jit(jax.grad(ae_loss)), pn)
        finally:
            E.social_encode = orig
        out[f"window_{t}"] = row
        print(t, {k: round(v, 1) for k, v in row.items()}, flush=True)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps({"batch": B, "neighbours": N, "valid_fraction": 0.12,
                                           "forward_backward_ms": out,
                                           "jax": jax.__version__}, indent=2) + "\n")


if __name__ == "__main__":
    main()
