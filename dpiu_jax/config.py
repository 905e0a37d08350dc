"""Frozen, hashable configuration dataclasses.

Every knob of the method lives here; `configs/<dataset>.py` files build a `Config` with
`get_config()`. Configs are frozen (hashable), so they can be passed to `jax.jit` as static
arguments. `to_dict` / `from_dict` give the JSON form written into every checkpoint.
"""
from __future__ import annotations

import ast
import dataclasses
import json
from typing import Any, Iterable


@dataclasses.dataclass(frozen=True)
class ScaleConfig:
    """ETH-style speed-scale handling (method-notes §1.2).

    Attributes:
      kind: 'none' | 'divide' | 'minus' | 'constant'.
      threshold: scales below this stay 1 ('divide' / 'minus').
      value: the divisor ('divide'), the subtrahend ('minus') or the constant ('constant').

    Inputs and targets are both divided by the scale and predictions multiplied by it once
    (MemoNet divides the inputs only and multiplies its predictions, docs/paper-readings.md).
    """
    kind: str = "none"
    threshold: float = 0.0
    value: float = 1.0


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """What a sample is and how it is normalised.

    Attributes:
      dataset: one of eth, hotel, univ, zara1, zara2, sdd, apolloscape, synthetic.
      t_obs, t_pred: observed / predicted steps (8/12; ApolloScape 6/6).
      max_neighbors: N, neighbours kept per target (nearest at the last observed step); padded.
      rotate: rotate each sample so its first observed point lies on +x (method-notes §1.2).
      scale: the speed-scale rule.
      augment_reverse: add time-reversed copies of the training samples (MemoNet SDD).
      sdd_dist_thresh: PECNet/MemoNet grouping distance in pixels.
      synthetic_*: size of the built-in synthetic dataset.
      tracks_fps: > 0: the data are your own track files (`data.tracks`, docs/own-data.md)
        at this frame rate, in the folder given as the data root, resampled to the time step
        of `dataset` (`data.STEP_SECONDS`), whose units the model works in; 0: the benchmark.
      tracks_units: what the track files' x, y are in: 'm' or 'px'.
      tracks_px_per_m: pixels per meter, for px files and a meter model (or the reverse);
        0: none given.
    """
    dataset: str = "synthetic"
    t_obs: int = 8
    t_pred: int = 12
    max_neighbors: int = 8
    rotate: bool = False
    scale: ScaleConfig = ScaleConfig()
    augment_reverse: bool = False
    sdd_dist_thresh: float = 100.0
    synthetic_scenes: int = 120
    synthetic_agents: int = 6
    tracks_fps: float = 0.0
    tracks_units: str = "m"
    tracks_px_per_m: float = 0.0


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Network sizes (method-notes §2, A1-A3, A11).

    Attributes:
      windows: past window lengths per scale (full, quar, half); each ends at the last observed point.
      feat_dim: width of the trajectory / social / intention features (MemoNet: 64).
      conv_channels: Conv1d channels before each GRU (MemoNet: 16).
      mlp_hidden: hidden sizes of the intent decoders (MemoNet: 1024, 512, 1024).
      social_rounds: message-passing rounds after the initial edge (eq. 5-6).
      addresser_hidden: hidden sizes of the two addresser MLPs (eq. 10).
      addresser: the score of eq. 10 (`nn.addresser.KINDS`): 'cosine' (MemoNet, in [-1, 1]),
        'scaled' (the cosine times a learned inverse temperature) or 'attention' (the scaled
        cosine plus an additive-attention MLP over the query and the item's key and value,
        which can rank the items before they are decoded).
      candidate_hidden: hidden sizes of the addresser's candidate head, an MLP over the query
        and each decoded coarse intention added to the inclination's logits (() = none).
      noise_dim, gen_hidden, dest_embed, disc_hidden: the cGAN (eq. 22-26).
      kinematic_weight: w in [0, 1]; each predicted trajectory is (1 - w) x the generator's
        plus w x the constant-acceleration path from the last observed velocity to its
        intention (`model.kinematic_path`); 0 = the generator alone (the paper). The
        endpoints, hence FDE, do not change.
      nbr_fraction: the social encoder runs its trajectory encoder on at
        most ceil(nbr_fraction x B x N) valid neighbours of a batch, packed (a batch with more
        takes the dense path; the same outputs either way); 0 = on every neighbour slot.

    The intent decoder always has MemoNet's residual second decoding stage
    (`nn.intention.IntentionNet`).
    """
    windows: tuple[int, ...] = (8, 6, 4)
    feat_dim: int = 32
    conv_channels: int = 16
    mlp_hidden: tuple[int, ...] = (128, 128)
    social_rounds: int = 1
    addresser_hidden: tuple[int, ...] = (128, 128)
    addresser: str = "cosine"
    candidate_hidden: tuple[int, ...] = ()
    noise_dim: int = 8
    gen_hidden: int = 64
    dest_embed: int = 16
    disc_hidden: int = 64
    kinematic_weight: float = 0.0
    nbr_fraction: float = 0.0

    def __post_init__(self):
        if not 0.0 <= self.kinematic_weight <= 1.0:
            raise ValueError(f"model.kinematic_weight must lie in [0, 1], not {self.kinematic_weight!r}")


@dataclasses.dataclass(frozen=True)
class MemoryConfig:
    """Memory bank construction (eq. 9, method-notes A5).

    Attributes:
      theta_his, theta_des: redundancy thresholds on start / destination (data units).
      capacity: fixed bank size per scale; after filtering, a deterministic even subsample
        keeps at most this many items (keeps shipped checkpoints small).
      store_dtype: dtype of the banks inside model checkpoints: 'float16', 'float32', or 'int8'
        (keys and values as int8 with a float16 scale per row, `checkpoint.encode_banks`).
      export_augment: copies added to the training samples for the bank of the *exported*
        model only: 'reverse' (time reversal), 'mirror' (y -> -y); each doubles the set
        (`train.loop.bank_samples`). The addresser and cGAN stages train and select with the
        plain bank; `scripts/export_banks.py` applies this to an already trained model.
      export_capacity: bank size per scale of the exported model (0: `capacity`).
    """
    theta_his: float = 1.0
    theta_des: float = 1.0
    capacity: int = 8192
    store_dtype: str = "float16"
    export_augment: tuple[str, ...] = ()
    export_capacity: int = 0


@dataclasses.dataclass(frozen=True)
class IntentConfig:
    """The eq. 10-21 chain (method-notes A4-A10). Defaults are the recommended readings.

    Attributes:
      num_retrieved: L^r, coarse intentions per scale (SDD 120/180/240).
      prefilter: raw-cosine candidates per scale before the addresser re-ranks (A4).
      keep_frac: coarse-intention dropout, keep the top floor(keep_frac * L^r) by score (A6).
      omega: per-scale weights ω^r (0.8, 0.7, 0.6), applied to the scores in the merge of eq. 12
        (A7: coarse intentions of identical coordinates become one, their scores summed) and
        to the cluster masses of the prior (eq. 18).
      beta: temperature of the spatial soft-argmax (eq. 14, A8).
      num_intentions: K_e, intentions before the final top-K_p.
      num_clusters: K_c^r per scale for the prior (eq. 17).
      kmeans_iters: fixed Lloyd iterations.
      kde_bandwidth: h of the spatial prior (A9) in data units (normalised coordinates).
      zeta, eta: tempering exponents of p_int and p_pri (A10): p_final ∝ p_int^zeta p_pri^eta.
      Ablation switches, the rows of the paper's Table VI (all True in the full model):
        use_multiscale: the three scales of eq. 12 (False: the longest window alone).
        use_inclination: eq. 13's softmax of the scores (False: uniform weights).
        use_dropout: A6's dropout of the lowest-scored coarse intentions (False: keep all L^r).
        use_prior: the eq. 17-21 KDE prior (False: the probabilities are p_int alone).
      selection: how eq. 15-16 picks the K_e - 1 centres (`selection.METHODS`): 'kmeans' (the
        paper) or 'facility' (aimed at the expected nearest distance, minFDE).
      selection_restarts: k-means++ seeds 'kmeans' tries, the lowest objective kept.
      temperature: the inclination softmax of eq. 13 runs on scores / temperature.
      cover_rank_k: when K_p <= this (and K_p < K_e), the K_p of the K_e intentions are chosen
        for coverage instead of by probability: greedily, each the one that lowers the
        p-weighted candidates' expected distance to their nearest chosen intention most
        (`selection.greedy_cover`), then ordered by probability (0: never).
    """
    num_retrieved: tuple[int, ...] = (120, 180, 240)
    prefilter: tuple[int, ...] = (200, 225, 300)
    keep_frac: float = 0.8
    omega: tuple[float, ...] = (0.8, 0.7, 0.6)
    beta: float = 1.0
    num_intentions: int = 20
    num_clusters: tuple[int, ...] = (20, 25, 30)
    kmeans_iters: int = 10
    kde_bandwidth: float = 15.0
    zeta: float = 0.8
    eta: float = 0.75
    use_multiscale: bool = True
    use_inclination: bool = True
    use_dropout: bool = True
    use_prior: bool = True
    selection: str = "kmeans"
    selection_restarts: int = 1
    temperature: float = 1.0
    cover_rank_k: int = 0

    def check_k(self, k: int) -> None:
        """Refuse a number of futures the model cannot give, in a user's words."""
        if not 1 <= int(k) <= self.num_intentions:
            raise ValueError(f"k = {k} futures asked for, but this model gives 1 to "
                             f"{self.num_intentions} per agent (its intent.num_intentions)")


@dataclasses.dataclass(frozen=True)
class Stopping:
    """How a validated stage keeps its best state and when it stops early.

    Attributes:
      eval_every: validate every this many epochs (and after the last).
      patience: stop once this many epochs have passed since the best validation score
        (0: always run every epoch). The best state is kept either way.
      val_max: validate on at most this many validation samples, an evenly spaced fixed
        subset (0: the whole split).
    """
    eval_every: int = 1
    patience: int = 0
    val_max: int = 1024


@dataclasses.dataclass(frozen=True)
class ChainRun:
    """One run of the chain stage: the addressers (and the candidate head) trained through
    the intent chain (`train.stages.chain_loss`) with every other network frozen, from the
    best addressers so far, with a fresh Adam state.

    Attributes:
      epochs: its epochs.
      lr: its Adam learning rate.
      weights: (w_nll, w_int, w_best[, w_cover[, w_rank[, w_distill]]]), the weights of its
        terms: the endpoint likelihood under the inclination, the soft-argmax intention's
        distance, the best of the K_e intentions' distance and the expected nearest of K_e
        draws from the inclination (`train.stages.chain_terms`), then the two that train the
        ranking before decoding: the endpoint likelihood under the addresser's scores alone
        and the candidate head's inclination distilled into them (`train.stages.rank_terms`);
        missing trailing weights are 0.
      select: what the run keeps its best epoch by, on validation: "minfde" (the minFDE_K of
        its K intentions, one evaluation key) or "nll" (the true endpoint's likelihood under
        the inclination, `evaluation.calibration` at the one kernel width that fits uniform
        weights best at the run's start: smooth, and free of the keys' noise).
      stopping: its validation and early stopping; epoch 0 (the starting point) competes.
    """
    epochs: int = 6
    lr: float = 1e-3
    weights: tuple[float, ...] = (1.0, 0.0, 0.0)
    select: str = "minfde"
    stopping: Stopping = Stopping(eval_every=1, patience=3, val_max=0)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """The training recipe: the stages in order (method-notes §3), each with its settings.

    Attributes:
      seed: root seed; every stream is derived from it.
      batch_size: agents per step.
      ae_epochs, addr_warm_epochs, addr_epochs, gan_epochs: epochs of the autoencoder, the
        addresser's identity warm-up, the addresser and the cGAN stages.
      ae_lr, addr_warm_lr, addr_lr, gen_lr, disc_lr: their Adam learning rates.
      lr_schedule: 'constant' (MemoNet) or 'cosine': the autoencoder and cGAN rates decay
        to 1/20 over their stage.
      clip: global gradient-norm clip.
      addr_label_thresh: distance of the addresser pseudo-label (SDD 80 px, ETH 1 m).
      dest_noise: std of the noise added to the GT endpoint that conditions the generator.
      adv_weight: weight of the adversarial term in the generator loss.
      addr_batch_size: agents per step of the addresser and chain stages (0: batch_size).
        Larger batches amortise W_m over the whole bank, which every addresser step embeds.
      stopping: validation and early stopping of the autoencoder, addresser, cGAN and joint
        stages (`Stopping`).
      chain: the runs of the chain stage, in order (`ChainRun`; () = no chain stage); each
        starts from the best addressers of the one before.
      chain_holdout: the bank rows held out of a training sample's retrieval in the chain and
        joint stages (`train.loop.holdout_groups`): "track" (the sample's own track and its
        copies) or "scene_time" (also every row of its scene whose window overlaps its own
        in time: the agents walking beside it, which the validation split never has).
      joint_epochs: epochs of the "joint" stage (0: not run), Section IV-B's fine-tuning of
        all modules together (`train.stages.joint_loss`), after the chain stage.
      joint_lr: its Adam learning rate (the paper: 1e-6), for both of its optax states.
      joint_weights: (w_ae, w_chain, w_gen), the weights of the autoencoder loss, the chain
        loss (its terms weighted by the last chain run's weights, or the likelihood alone)
        and the generator's loss.
      init_stage: the stage a run started from a trained model (`--init-from`) goes on at:
        "chain" (the default: every network comes from the model), or an earlier one after
        "bank" ("addr_warm", "addr", "gan"), which trains that stage and every later one
        again; a network that none of the earlier stages trains starts fresh (from
        "addr_warm": the addressers and the cGAN; from "gan": the cGAN). The retrained
        ablations of Table VI use it (`scripts/retrain_ablation.sh`).
      ckpt_every_steps: save a resumable checkpoint every this many steps.
      eval_seed: the fixed evaluation key.
    """
    seed: int = 0
    batch_size: int = 256
    ae_epochs: int = 20
    addr_warm_epochs: int = 2
    addr_epochs: int = 4
    gan_epochs: int = 20
    ae_lr: float = 1e-3
    addr_warm_lr: float = 1e-3
    addr_lr: float = 1e-4
    gen_lr: float = 1e-3
    disc_lr: float = 1e-3
    lr_schedule: str = "constant"
    clip: float = 1.0
    addr_label_thresh: float = 80.0
    dest_noise: float = 5.0
    adv_weight: float = 0.05
    addr_batch_size: int = 0
    stopping: Stopping = Stopping()
    chain: tuple[ChainRun, ...] = dataclasses.field(default=(), metadata={"item": ChainRun})
    chain_holdout: str = "track"
    joint_epochs: int = 0
    joint_lr: float = 1e-6
    joint_weights: tuple[float, ...] = (1.0, 1.0, 1.0)
    init_stage: str = "chain"
    ckpt_every_steps: int = 200
    eval_seed: int = 1234


@dataclasses.dataclass(frozen=True)
class Config:
    name: str = "synthetic"
    data: DataConfig = DataConfig()
    model: ModelConfig = ModelConfig()
    memory: MemoryConfig = MemoryConfig()
    intent: IntentConfig = IntentConfig()
    train: TrainConfig = TrainConfig()


def to_dict(cfg: Any) -> dict:
    """Nested plain-JSON dict of a config dataclass."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


# `RETIRED`'s value for a field whose value never mattered once its switch was gone (or that
# nothing read): a stored config may hold it at any value.
ANY = object()
# Fields a stored config (an older checkpoint's or run's) may hold that the code no longer
# has, each with the one value the code now always behaves as (or `ANY`): `from_dict` drops
# such a field when it holds that value and refuses it otherwise (CHANGELOG.md says what each
# had measured).
RETIRED: dict[str, Any] = {
    "train.chain_bandwidth": 0.0,
    "data.scale.memonet_output": False,
    "data.augment_rotate": False,
    "data.val_fraction": ANY,              # read by nothing (the splits are fixed files)
    "model.two_stage": True,
    "model.pair_fraction": 0.0,
    "intent.omega_in_merge": True,
    "intent.omega_in_prior": True,
    "intent.soft_argmax_mode": "spatial",
    "intent.prior_mode": "spatial",
    "intent.literal_bandwidth": ANY,       # read by the literal prior only
    "intent.temper": True,
    "intent.merge_eps": 0.0,
    "intent.dropout_threshold": 0.0,
    "intent.selection_power": 1.0,
    "intent.soft_argmax_first_k": 0,
    # tried on validation and not adopted (CHANGELOG.md); a run made with them reads back
    "model.attention_hidden": (64, 64),
    "model.generator_path": "straight",
    "intent.decode_frac": 0.0,
    "data.apolloscape_val": "recording",
}
# Older train.* fields that `upgrade` maps into today's `Stopping` and `ChainRun` blocks.
_OLD_STOPPING = ("eval_every", "patience", "val_max")
_OLD_CHAIN = ("chain_epochs", "chain_lr", "chain_weights", "chain_select")


def upgrade(d: dict) -> dict:
    """A stored config dict (`to_dict` of this or an older version) in today's form: the
    older flat train.eval_every / patience / val_max become `train.stopping`, and
    train.chain_epochs / chain_lr / chain_weights / chain_select one `ChainRun` (with that
    same stopping, which the older one-stage-at-a-time runs applied to the chain) or none;
    retired fields (`RETIRED`) are dropped when they hold the value the code now behaves as
    (any value for `ANY`), and any other value raises ValueError naming the field."""
    d = json.loads(json.dumps(d))
    t = d.get("train", {})
    if any(k in t for k in _OLD_STOPPING + _OLD_CHAIN):
        stop = {k: t.pop(k) for k in _OLD_STOPPING if k in t}
        chain = {k: t.pop(k) for k in _OLD_CHAIN if k in t}
        t["stopping"] = {**to_dict(Stopping()), **stop}
        if chain.get("chain_epochs", 0) > 0:
            run = ChainRun()
            t["chain"] = [{"epochs": chain["chain_epochs"], "lr": chain.get("chain_lr", run.lr),
                           "weights": chain.get("chain_weights", list(run.weights)),
                           "select": chain.get("chain_select", run.select),
                           "stopping": t["stopping"]}]
        else:
            t["chain"] = []
    for dotted, value in RETIRED.items():
        *path, name = dotted.split(".")
        node = d
        for p in path:
            node = node.get(p, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict) and name in node:
            got = node.pop(name)
            if value is not ANY and json.loads(json.dumps(got)) != json.loads(json.dumps(value)):
                raise ValueError(f"{dotted} = {got!r}: this setting was retired; the code now "
                                 f"always behaves as {value!r} (see CHANGELOG.md)")
    return d


def from_dict(d: dict, cls: type = Config) -> Any:
    """Inverse of `to_dict` (lists become tuples); a top-level `Config` dict goes through
    `upgrade` first. A field the class does not have raises ValueError naming it."""
    if cls is Config:
        d = upgrade(d)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ValueError(f"{cls.__name__} has no field {unknown[0]!r} (fields: {', '.join(sorted(names))})")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in d:
            continue
        kwargs[f.name] = _field_value(f, d[f.name])
    return cls(**kwargs)


def _field_value(f: dataclasses.Field, v: Any) -> Any:
    """A field's value from its JSON / literal form: a nested dataclass from a dict, a tuple
    of dataclasses (field metadata "item") from a sequence of dicts, other lists as tuples."""
    if dataclasses.is_dataclass(f.default) and isinstance(v, dict):
        return from_dict(v, type(f.default))
    item = f.metadata.get("item")
    if item is not None and isinstance(v, (list, tuple)):
        return tuple(from_dict(x, item) if isinstance(x, dict) else x for x in v)
    if isinstance(v, list):
        return tuple(v)
    return v


def replace(cfg: Any, **updates: Any) -> Any:
    """`dataclasses.replace` with dotted keys: replace(cfg, **{'train.seed': 3}). An unknown
    field, or a string for a field that holds no string, raises ValueError naming the key."""
    nested: dict[str, dict] = {}
    flat = {}
    names = {f.name for f in dataclasses.fields(cfg)}
    where = type(cfg).__name__
    for k, v in updates.items():
        head, _, rest = k.partition(".")
        if head not in names:
            raise ValueError(f"{where} has no field {head!r} (fields: {', '.join(sorted(names))})")
        if rest:
            nested.setdefault(head, {})[rest] = v
            continue
        old = getattr(cfg, head)
        if isinstance(v, str) and old is not None and not isinstance(old, str):
            raise ValueError(f"{where}.{head} holds {type(old).__name__} values "
                             f"(now {old!r}), not the string {v!r}")
        flat[k] = _field_value(next(f for f in dataclasses.fields(cfg) if f.name == head), v)
    for head, sub in nested.items():
        flat[head] = replace(getattr(cfg, head), **sub)
    return dataclasses.replace(cfg, **flat)


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """Command-line overrides ['train.seed=3', "intent.selection='facility'"] -> {dotted key:
    value} for `replace`. Values are Python literals (`ast.literal_eval`); one that is not a
    literal (a bare word such as cosine) is kept as a string, which `replace` accepts only for
    a string field. An item without '=' or with an empty key raises ValueError."""
    out: dict[str, Any] = {}
    for item in items:
        k, sep, v = item.partition("=")
        k, v = k.strip(), v.strip()
        if not sep or not k:
            raise ValueError(f"override {item!r}: expected KEY=VALUE, e.g. train.seed=3")
        try:
            out[k] = ast.literal_eval(v)
        except (ValueError, SyntaxError):
            out[k] = v
    return out
