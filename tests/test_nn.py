import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dpiu_jax.nn import Addresser, Generator, IntentionNet, SocialEncoder, STEncoder, cosine


def test_st_encoder_any_length_and_leading_dims():
    enc = STEncoder(8, 4)
    for t in (1, 4, 6, 8):
        x = jnp.ones((3, 2, t, 2))
        p = enc.init(jax.random.key(0), x)
        assert enc.apply(p, x).shape == (3, 2, 8)


def test_social_encoder_padding_and_permutation_invariance():
    rng = np.random.default_rng(0)
    enc = SocialEncoder(8, 4, rounds=2)
    past = jnp.asarray(rng.normal(size=(2, 8, 2)), jnp.float32)
    nbr = jnp.asarray(rng.normal(size=(2, 3, 8, 2)), jnp.float32)
    mask = jnp.ones((2, 3), bool)
    p = enc.init(jax.random.key(1), past, nbr, mask)
    ref = enc.apply(p, past, nbr, mask)
    # Padding: extra masked neighbours holding garbage change nothing.
    junk = jnp.asarray(rng.normal(0, 100, size=(2, 4, 8, 2)), jnp.float32)
    padded = enc.apply(p, past, jnp.concatenate([nbr, junk], 1),
                       jnp.concatenate([mask, jnp.zeros((2, 4), bool)], 1))
    np.testing.assert_allclose(padded, ref, rtol=1e-5, atol=1e-5)
    # Neighbour order does not matter.
    perm = enc.apply(p, past, nbr[:, ::-1], mask)
    np.testing.assert_allclose(perm, ref, rtol=1e-5, atol=1e-5)
    # ... but a real neighbour does.
    moved = enc.apply(p, past, nbr.at[:, 0].add(3.0), mask)
    assert not np.allclose(moved, ref)


def test_intention_net_shapes_and_decode_broadcast():
    net = IntentionNet(window=6, feat_dim=8, conv_channels=4, mlp_hidden=(16,))
    args = (jnp.ones((2, 6, 2)), jnp.ones((2, 3, 6, 2)), jnp.ones((2, 3), bool), jnp.ones((2, 2, 2)))
    p = net.init(jax.random.key(0), *args)
    dest, recon, key, value = net.apply(p, *args)
    assert dest.shape == (2, 2) and recon.shape == (2, 6, 2) and key.shape == (2, 16) and value.shape == (2, 8)
    d2, r2 = net.apply(p, jnp.broadcast_to(key[:, None], (2, 5, 16)), jnp.broadcast_to(value[:, None], (2, 5, 8)),
                       jnp.broadcast_to(args[0][:, None], (2, 5, 6, 2)), method=IntentionNet.decode)
    np.testing.assert_allclose(d2[:, 3], dest, rtol=1e-5, atol=1e-6)


def test_generator_ends_at_intention():
    g = Generator(t_pred=12, past_dim=16, noise_dim=4, hidden=8, dest_embed=4)
    f, y, z = jnp.ones((2, 3, 16)), jnp.asarray(np.random.default_rng(0).normal(size=(2, 3, 2)), jnp.float32), jnp.zeros((2, 3, 4))
    p = g.init(jax.random.key(0), f, y, z)
    traj = g.apply(p, f, y, z)
    assert traj.shape == (2, 3, 12, 2)
    np.testing.assert_array_equal(traj[..., -1, :], y)


def _numpy_gru(p, xs, h):
    """flax GRUCell's equations in NumPy, xs: [T, M, C] -> states [M, T, H]."""
    p = {k: {n: np.asarray(a, np.float64) for n, a in v.items()} for k, v in p.items()}
    sig = lambda a: 1.0 / (1.0 + np.exp(-a))
    out = []
    for x in xs:
        r = sig(x @ p["ir"]["kernel"] + p["ir"]["bias"] + h @ p["hr"]["kernel"])
        z = sig(x @ p["iz"]["kernel"] + p["iz"]["bias"] + h @ p["hz"]["kernel"])
        n = np.tanh(x @ p["in"]["kernel"] + p["in"]["bias"] + r * (h @ p["hn"]["kernel"] + p["hn"]["bias"]))
        h = (1.0 - z) * n + z * h
        out.append(h)
    return np.stack(out, 1)


def test_gru_forms_match_numpy_and_flax_rnn():
    """The GRU's three forms (`gru_scan`, the fused `gru_last`, `gru_constant_input`) equal
    flax's `nn.RNN(nn.GRUCell)` and the cell's equations in NumPy, on the same parameters."""
    import flax.linen as nn
    from dpiu_jax.nn.layers import GRU, gru_constant_input, gru_last, gru_scan
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.normal(size=(5, 4, 7)), jnp.float32)
    h0 = jnp.asarray(0.5 * rng.normal(size=(5, 6)), jnp.float32)
    p = GRU(7, 6).init(jax.random.key(1), x)["params"]
    p = jax.tree.map(lambda a: a + 0.1 * rng.normal(size=a.shape).astype(np.float32), p)
    w = GRU(7, 6).apply({"params": p}, method=GRU.weights)
    rnn = nn.RNN(nn.GRUCell(6), return_carry=True)
    numpy_states = lambda xs, h: _numpy_gru(p, np.swapaxes(np.asarray(xs, np.float64), 0, 1), np.asarray(h, np.float64))
    for h in (h0, jnp.zeros_like(h0)):
        want = numpy_states(x, h)[:, -1]
        flax_last = rnn.apply({"params": {"cell": p}}, x, initial_carry=h)[0]
        np.testing.assert_allclose(gru_scan(w, x, h), want, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(gru_scan(w, x, h), flax_last)
    np.testing.assert_allclose(gru_last(w, x), numpy_states(x, jnp.zeros_like(h0))[:, -1], rtol=1e-5, atol=1e-6)
    steps = jnp.broadcast_to(x[:, :1], x.shape)
    got = gru_constant_input(w, x[:, 0], h0, 4)
    np.testing.assert_allclose(got, numpy_states(steps, h0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(got, nn.RNN(nn.GRUCell(6)).apply({"params": {"cell": p}}, steps, initial_carry=h0),
                               rtol=1e-6, atol=1e-7)


def test_layers_are_flax_layers_by_name_init_and_value():
    """`Linear`, `Conv1d`, `GRU` and `MLP` declare the parameter trees of flax's Dense, Conv,
    GRUCell and a stack of Dense, draw the same initial numbers from the same key and compute
    the same values, so checkpoints written with flax's layers load unchanged."""
    import flax.linen as nn
    from dpiu_jax.nn.layers import GRU, MLP, Conv1d, Linear, conv_relu
    rng = np.random.default_rng(4)
    x = jnp.asarray(rng.normal(size=(3, 5, 4)), jnp.float32)
    key = jax.random.key(7)
    same = lambda a, b: jax.tree.map(np.testing.assert_array_equal, a, b)

    class Stack(nn.Module):
        @nn.compact
        def __call__(self, x):
            for h in (8, 6):
                x = nn.relu(nn.Dense(h)(x))
            return nn.Dense(2)(x)

    pairs = [(Linear(4, 3), nn.Dense(3)), (MLP(4, (8, 6), 2), Stack())]
    for ours, theirs in pairs:
        p = theirs.init(key, x)
        same(ours.init(key, x), p)
        np.testing.assert_array_equal(ours.apply(p, x), theirs.apply(p, x))
    conv = nn.Conv(6, (3,), padding="SAME")
    p = conv.init(key, x)
    same(Conv1d(4, 6).init(key, method=Conv1d.weights), p)
    w = Conv1d(4, 6).apply(p, method=Conv1d.weights)
    np.testing.assert_array_equal(conv_relu(w, x), nn.relu(conv.apply(p, x)))
    p = nn.GRUCell(6).init(key, jnp.zeros((3, 6)), x[:, 0])
    same(GRU(4, 6).init(key, x), p)


def test_addresser_cosine_matches_numpy():
    a = Addresser(dim=6, hidden=(8,))
    q, m = jnp.ones((2, 6)), jnp.asarray(np.random.default_rng(0).normal(size=(2, 4, 6)), jnp.float32)
    p = a.init(jax.random.key(0), q, m)
    s = a.apply(p, q, m)
    eq = np.asarray(a.apply(p, q, method=Addresser.embed_query))
    em = np.asarray(a.apply(p, m, method=Addresser.embed_memory))
    ref = (eq[:, None] * em).sum(-1) / np.linalg.norm(eq, axis=-1)[:, None] / np.linalg.norm(em, axis=-1)
    np.testing.assert_allclose(s, ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(cosine(jnp.ones(3), 2 * jnp.ones(3)), 1.0, rtol=1e-6)


def test_fused_decode_dest_matches_module_decode():
    from dpiu_jax.nn import intention
    rng = np.random.default_rng(1)
    net = IntentionNet(window=5, feat_dim=8, conv_channels=4, mlp_hidden=(16, 12))
    b, l, m = 3, 7, 10
    args = (jnp.ones((b, 5, 2)), jnp.ones((b, 2, 5, 2)), jnp.ones((b, 2), bool), jnp.ones((b, 2, 2)))
    p = net.init(jax.random.key(2), *args)
    key = jnp.asarray(rng.normal(size=(b, 16)), jnp.float32)
    bank = jnp.asarray(rng.normal(size=(m, 8)), jnp.float32)
    past = jnp.asarray(rng.normal(size=(b, 5, 2)), jnp.float32)
    idx = jnp.asarray(rng.integers(-1, m, (b, l)))
    want, _ = net.apply(p, jnp.broadcast_to(key[:, None], (b, l, 16)), bank[idx],
                        jnp.broadcast_to(past[:, None], (b, l, 5, 2)), method=IntentionNet.decode)
    for rows in (1, 4096):                 # several agent chunks / one chunk
        old, intention.DECODE_ROWS = intention.DECODE_ROWS, rows
        try:
            got = jax.jit(lambda p, k, v, i, pa: net.apply(
                p, k, v, i, pa, method=IntentionNet.decode_dest))(p, key, bank, idx, past)
        finally:
            intention.DECODE_ROWS = old
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    got = net.apply(p, key[:1], bank, idx[:1, :2], past[:1],                  # B*L <= M
                    method=IntentionNet.decode_dest)
    np.testing.assert_allclose(got, want[:1, :2], rtol=1e-5, atol=1e-5)


@pytest.mark.slow
def test_social_encoder_matches_the_literal_equations():
    """`SocialEncoder` (row-split first layers, target-only last round) equals eq. 3-6 written
    literally (tests/reference_nets.py) on the same parameters, values and gradients, for 0-2
    rounds, with padded neighbours; both build the same parameter tree."""
    from reference_nets import LiteralSocialEncoder
    rng = np.random.default_rng(3)
    past = jnp.asarray(rng.normal(size=(5, 6, 2)), jnp.float32)
    nbr = jnp.asarray(rng.normal(size=(5, 4, 6, 2)), jnp.float32)
    mask = jnp.asarray(rng.random((5, 4)) < 0.6)
    for rounds in (0, 1, 2):
        lit, enc = LiteralSocialEncoder(8, 4, rounds), SocialEncoder(8, 4, rounds)
        p = lit.init(jax.random.key(rounds), past, nbr, mask)
        shapes = lambda t: jax.tree.map(lambda a: a.shape, t)
        assert shapes(p) == shapes(enc.init(jax.random.key(rounds), past, nbr, mask))
        np.testing.assert_allclose(enc.apply(p, past, nbr, mask), lit.apply(p, past, nbr, mask),
                                   rtol=1e-5, atol=1e-6)
        g_lit = jax.grad(lambda p: (lit.apply(p, past, nbr, mask) ** 2).sum())(p)
        g_enc = jax.grad(lambda p: (enc.apply(p, past, nbr, mask) ** 2).sum())(p)
        for a, b in zip(jax.tree.leaves(g_lit), jax.tree.leaves(g_enc)):
            np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-5)


@pytest.mark.slow
def test_packed_neighbours_give_the_literal_social_features():
    """`nbr_fraction` packs the valid neighbours before their trajectory encoder; the output
    equals the literal equations both when they fit (the packed path) and when a batch has
    more valid neighbours than packed rows (the dense fallback), gradients included."""
    from reference_nets import LiteralSocialEncoder
    rng = np.random.default_rng(5)
    past = jnp.asarray(rng.normal(size=(6, 8, 2)), jnp.float32)
    nbr = jnp.asarray(rng.normal(size=(6, 5, 8, 2)), jnp.float32)
    few = jnp.asarray(rng.random((6, 5)) < 0.2)                        # ~6 of 30 valid
    lit = LiteralSocialEncoder(8, 4, 1)
    p = lit.init(jax.random.key(0), past, nbr, few)
    for mask in (few, jnp.ones((6, 5), bool)):                         # packed, then fallback
        ref = lit.apply(p, past, nbr, mask)
        g_ref = jax.grad(lambda p: (lit.apply(p, past, nbr, mask) ** 2).sum())(p)
        for frac in (0.0, 0.4):
            enc = SocialEncoder(8, 4, 1, nbr_fraction=frac)
            np.testing.assert_allclose(enc.apply(p, past, nbr, mask), ref, rtol=1e-5, atol=1e-6)
            g = jax.grad(lambda p: (enc.apply(p, past, nbr, mask) ** 2).sum())(p)
            for a, b in zip(jax.tree.leaves(g_ref), jax.tree.leaves(g)):
                np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-5)


def test_discriminator_continuations_match_whole_sequences():
    """`score_continuations` runs the discriminator's GRU over a shared past once and then over
    each continuation; the logits equal the module's on each whole [X; Y_c], gradients too."""
    from dpiu_jax.nn import Discriminator
    rng = np.random.default_rng(8)
    past = jnp.asarray(rng.normal(size=(5, 8, 2)), jnp.float32)
    futs = jnp.asarray(rng.normal(size=(2, 5, 12, 2)), jnp.float32)
    d = Discriminator(24)
    p = d.init(jax.random.key(2), jnp.concatenate([past, futs[0]], 1))
    whole = lambda p: jnp.stack([d.apply(p, jnp.concatenate([past, f], 1)) for f in futs])
    split = lambda p: d.apply(p, past, futs, method=Discriminator.score_continuations)
    np.testing.assert_allclose(split(p), whole(p), rtol=1e-5, atol=1e-6)
    loss = lambda fn: lambda p: (jnp.sin(fn(p)) ** 2).sum()
    for a, b in zip(jax.tree.leaves(jax.grad(loss(whole))(p)), jax.tree.leaves(jax.grad(loss(split))(p))):
        np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-5)
