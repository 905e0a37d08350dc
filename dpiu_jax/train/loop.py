"""The resumable multi-stage training loop (the impure shell around `stages`).

Every stage selects its best state on the validation split. The whole run state is saved
with orbax every `ckpt_every_steps` steps and at every epoch end; re-running the same command
continues from the last checkpoint, and because data order (seed, epoch) and step keys
(fold_in(seed, step)) are pure functions, it ends with the same result as an uninterrupted run.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import sys
import time
from pathlib import Path
from typing import Callable

import jax
import numpy as np
from tqdm import tqdm

from dpiu_jax import config as config_lib
from dpiu_jax import models
from dpiu_jax import memory, model
from dpiu_jax.config import ChainRun, Config, Stopping
from dpiu_jax.data import iterate_batches, load_split
from dpiu_jax.data.batching import batch_from_samples, epoch_batches, num_batches, padded_rows
from dpiu_jax.data.samples import concatenate
from dpiu_jax import checkpoint, evaluation
from dpiu_jax.train import lock, parallel, stages

def load_training_data(cfg: Config, data_root, val_max: int = 0):
    """(train, val) samples; train with `data.augment_reverse`'s copies, val cut to
    `val_subset(val, val_max)`."""
    train = load_split(cfg.data.dataset, "train", data_root, cfg.data)
    if cfg.data.augment_reverse:
        train = concatenate([train, train.reversed()])
    val = load_split(cfg.data.dataset, "val", data_root, cfg.data)
    return train, val_subset(val, val_max)


def val_subset(val, n: int):
    """At most `n` validation samples, an even, fixed subset (`Stopping.val_max`; 0: all)."""
    if n and len(val) > n:
        val = val.subset(np.linspace(0, len(val) - 1, n).astype(int))
    return val


@dataclasses.dataclass(frozen=True)
class Stage:
    """One entry of the training recipe's stage table (`Trainer.table`): its name (the key of
    its time, best score and best epoch in the run's metadata), the function that runs it,
    its validation and early stopping (None: not validated) and its kind (`stages.STAGES`)."""
    name: str
    run: Callable[[], None]
    stopping: Stopping | None
    kind: str


BANK_AUGMENTS = ("reverse", "mirror")
CHAIN_SELECT = ("minfde", "nll")


def bank_samples(samples, augment: tuple[str, ...] = ()):
    """The samples a memory bank is built from: `samples` plus, for each kind in `augment`
    ('reverse': `Samples.reversed`, 'mirror': `Samples.mirrored`), a transformed copy of
    everything so far (each kind doubles the set)."""
    for kind in augment:
        if kind not in BANK_AUGMENTS:
            raise ValueError(f"unknown bank augmentation {kind!r}; expected one of {BANK_AUGMENTS}")
        samples = concatenate([samples, samples.reversed() if kind == "reverse" else samples.mirrored()])
    return samples


def fresh_run(cfg: Config, steps_per_epoch: int = 0) -> dict:
    """The whole resumable state as one pytree. With ``train.lr_schedule == 'cosine'`` the
    autoencoder and cGAN learning rates decay over their stage (`steps_per_epoch` x epochs)."""
    t = cfg.train
    p = model.init_params(jax.random.key(t.seed), cfg)
    if t.lr_schedule not in ("constant", "cosine"):
        raise ValueError(f"train.lr_schedule must be 'constant' or 'cosine', not {t.lr_schedule!r}")
    cos = t.lr_schedule == "cosine"
    ae_steps = steps_per_epoch * t.ae_epochs if cos else 0
    gan_steps = steps_per_epoch * t.gan_epochs if cos else 0
    joint = {k: p[k] for k in ("ae", "addr", "gen")}
    return {
        "ae": stages.make_state(p["ae"], t.ae_lr, t.clip, ae_steps), "ae_best": p["ae"],
        "addr": stages.make_state(p["addr"], t.addr_warm_lr, t.clip), "addr_best": p["addr"],
        "gen": stages.make_state(p["gen"], t.gen_lr, t.clip, gan_steps), "gen_best": p["gen"],
        "disc": stages.make_state(p["disc"], t.disc_lr, t.clip, gan_steps),
        "banks": model.empty_banks(cfg),
        # the joint stage: the autoencoders, addressers and generator in one state, the
        # discriminator in its own, both at train.joint_lr
        "joint": stages.make_state(joint, t.joint_lr, t.clip), "joint_best": joint,
        "joint_disc": stages.make_state(p["disc"], t.joint_lr, t.clip),
    }


def best_params(run: dict) -> dict:
    return {"ae": run["ae_best"], "addr": run["addr_best"], "gen": run["gen_best"],
            "disc": run["disc"].params}


def map_rows(samples, batch_size, fn) -> list[np.ndarray]:
    """Apply a jitted per-row fn(batch, batch_index) (returning one array or a tuple) over all
    batches of `samples`; return the per-row values of each output, padding rows dropped."""
    out = []
    for i, b in enumerate(iterate_batches(samples, batch_size)):
        vals = fn(b, i)
        vals = vals if isinstance(vals, tuple) else (vals,)
        out.append([np.asarray(v)[np.asarray(b.mask)] for v in vals])
    return [np.concatenate(c) for c in zip(*out)]


def build_banks(cfg: Config, ae_params, samples, bank_features=None,
                capacity: int | None = None, sources: list | None = None) -> tuple[tuple, list[str]]:
    """The memory banks of every scale (eq. 9) from the autoencoders `ae_params` over
    `samples` (`cfg.memory` thresholds; `capacity` defaults to `cfg.memory.capacity`).
    `bank_features`: the jitted `stages.bank_features` if the caller has one.
    `sources`: a list that receives, per scale, the sample row of every bank item ([n] int).
    Returns (banks, one "scale w: n -> kept" message per scale)."""
    bf = bank_features or jax.jit(functools.partial(stages.bank_features, cfg=cfg))
    feats = map_rows(samples, cfg.train.batch_size,
                     lambda b, i: tuple(x for scale in bf(ae_params, b) for x in scale))
    mc, banks, msgs = cfg.memory, [], []
    for r, w in enumerate(cfg.model.windows):
        k, v, s, d = feats[4 * r: 4 * r + 4]
        rows = memory.bank_rows(s, d, mc.theta_his, mc.theta_des, capacity or mc.capacity)
        bank = memory.bank_from_rows(k, v, s, d, rows, capacity or mc.capacity)
        if sources is not None:
            sources.append(rows)
        banks.append(bank)
        msgs.append(f"scale {w}: {len(k)} -> {int(np.asarray(bank.valid).sum())}")
    return tuple(banks), msgs


def export_banks(cfg: Config, ae_params, train, banks: tuple | None, bank_features=None,
                 sources: list | None = None) -> tuple[tuple, list[str]]:
    """The banks an exported model ships: the training-time `banks` themselves, or, when
    `cfg.memory.export_augment` is set (or `banks` is None), banks rebuilt from
    `bank_samples(train, augment)` at `cfg.memory.export_capacity` (MemoryConfig).
    `sources`: as in `build_banks` (rows of `bank_samples(train, augment)`; rebuilds always)."""
    mc = cfg.memory
    if not mc.export_augment and banks is not None and sources is None:
        return banks, []
    return build_banks(cfg, ae_params, bank_samples(train, mc.export_augment), bank_features,
                       capacity=mc.export_capacity or mc.capacity, sources=sources)


def track_groups(samples) -> np.ndarray:
    """One int per sample naming the track it was cut from ((scene, agent id); time-reversed
    and mirrored copies keep their track): [S] int32, for leave-one-out retrieval."""
    pairs = np.stack([np.asarray(samples.scene, np.float64), np.asarray(samples.agent_id)], 1)
    return np.unique(pairs, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int32)


HOLDOUTS = ("track", "scene_time")


def holdout_groups(samples, t_window: int, mode: str = "track") -> np.ndarray:
    """Per sample, the groups that held-out retrieval (`memory.retrieve(groups=...)`) keeps
    apart: [S, G] int32. "track": `track_groups` (G = 1). "scene_time": also two time-block ids
    per scene (G = 3), blocks 2 W long offset by W (W = `t_window` steps of the scene's frame
    step, the smallest gap between its distinct window starts), so that two samples of one
    scene whose windows overlap in time (|start difference| < W) share a block."""
    if mode not in HOLDOUTS:
        raise ValueError(f"train.chain_holdout must be one of {HOLDOUTS}, not {mode!r}")
    cols = [track_groups(samples)]
    if mode == "scene_time":
        scene = np.asarray(samples.scene, np.int64)
        start = np.asarray(samples.start_frame, np.float64)
        width = np.ones(len(start))
        for sc in np.unique(scene):
            gaps = np.diff(np.unique(start[scene == sc]))
            width[scene == sc] = t_window * (gaps.min() if gaps.size else 1.0)
        for offset in (0.0, 1.0):
            block = np.floor(start / (2 * width) + offset / 2)
            pairs = np.stack([scene.astype(np.float64), block], 1)
            cols.append(np.unique(pairs, axis=0, return_inverse=True)[1].reshape(-1))
    return np.stack(cols, 1).astype(np.int32)


class Trainer:
    def __init__(self, cfg: Config, workdir: str | Path, data_root=None, log: Callable = print,
                 progress: bool = True, mesh=None, tensorboard: bool = False,
                 init_from: str | None = None):
        self.cfg, self.workdir, self.log, self.progress = cfg, Path(workdir), log, progress
        self.tb = None
        # mesh: optional `parallel.make_mesh(n)`; batches are sharded over it, states replicated.
        self.mesh, self.main = mesh, parallel.is_main_process()
        if not self.main:                       # only process 0 writes logs and files
            self.log, self.progress = (lambda *a, **k: None), False
        if mesh is not None and cfg.train.batch_size % mesh.size:
            raise ValueError(f"train.batch_size {cfg.train.batch_size} is not divisible by the "
                             f"{mesh.size} devices; use a multiple of {mesh.size}")
        self.workdir.mkdir(parents=True, exist_ok=True)
        if self.main:                           # one training process per workdir
            lock.acquire(self.workdir)
        self.train, self.val_all = load_training_data(cfg, data_root)
        self.val = self.val_all          # the running stage's (`Stopping.val_max`)
        self.log(f"[data] {cfg.data.dataset}: {len(self.train)} train samples, "
                 f"{len(self.val_all)} validation samples ({self.train.units})")
        if self.main:
            (self.workdir / "config.json").write_text(json.dumps(config_lib.to_dict(cfg), indent=2))
        if tensorboard and self.main:
            try:
                from tensorboardX import SummaryWriter
            except ImportError:
                raise ValueError("--tensorboard needs tensorboardX: pip install -e '.[tensorboard]'") from None
            self.tb = SummaryWriter(str(self.workdir / "tensorboard"))
        self.mngr = checkpoint.Manager(self.workdir / "ckpt")
        self.run = fresh_run(cfg, num_batches(len(self.train), cfg.train.batch_size))
        self.meta = {"stage": 0, "epoch": 0, "batch": 0, "step": 0, "save": 0, "best": {}, "best_epoch": {},
                     "seconds": {}, "config": config_lib.to_dict(cfg),
                     "versions": checkpoint.versions(), "data": self.train.identity}
        if self.mngr.latest() is not None:
            self.run, meta = self.mngr.restore(self.run)
            # the same recipe, whatever version of the code wrote it (`config.upgrade`)
            if config_lib.from_dict(meta.get("config", {})) != cfg:
                raise checkpoint.CheckpointError(
                    f"{self.workdir}/ckpt holds a run with another config; use a new --workdir")
            self.meta = dict(meta, config=config_lib.to_dict(cfg))
            init_from = None
            self.log(f"[resume] stage {self.table[min(meta['stage'], len(self.table) - 1)].name}"
                     f" epoch {meta['epoch']} batch {meta['batch']} (step {meta['step']})")
        self.key = jax.random.key(cfg.train.seed)
        self._frozen = self._chain = self._chain_banks = self._tracks = None
        self._clock = None      # when the running stage's time was last added to meta["seconds"]
        self._jit()
        if init_from is not None:
            self._init_from(init_from)

    def _init_from(self, path: str):
        """Start from a trained model (a name, model dir or workdir): its networks become the
        best states of the stages before `train.init_stage` (parameters the config adds, e.g.
        an addresser's learned scale, keep their fresh values; a network that only that
        stage and later ones train keeps its fresh values too), the training banks are rebuilt
        from its autoencoders (eq. 9), the training times of its stages are carried over (from
        a stage before "chain": of those before it), and the run goes on at
        `train.init_stage`."""
        start = self.cfg.train.init_stage
        if start not in stages.STAGES[2:]:
            raise ValueError(f"train.init_stage must be one of {stages.STAGES[2:]}, not {start!r}")
        si = stages.STAGES.index(start)
        _, loaded, _, source = models.load_checkpoint(path)
        # the model's training time includes the stages it inherits: all of them when it goes
        # on from the whole model, those before `start` when it trains networks afresh
        seconds = source.get("seconds", {})
        self.meta["seconds"] = (dict(seconds) if si >= stages.STAGES.index("chain") else
                                {k: v for k, v in seconds.items() if k in stages.STAGES[:si]})
        fresh = best_params(self.run)
        # the networks whose first training stage comes at or after `start` start fresh
        first = {"ae": "ae", "addr": "addr_warm", "gen": "gan", "disc": "gan"}
        loaded = {k: loaded.get(k, fresh[k]) if stages.STAGES.index(first[k]) < si else fresh[k]
                  for k in fresh}
        got = dict(jax.tree_util.tree_flatten_with_path(loaded)[0])
        leaves, tree = jax.tree_util.tree_flatten_with_path(fresh)
        out = []
        for kp, x in leaves:
            y = got.get(kp)
            name = jax.tree_util.keystr(kp)
            if y is not None and y.shape == x.shape:
                out.append(jax.numpy.asarray(y, x.dtype))
            elif name.startswith(("['addr']", "['disc']")):
                out.append(x)
            else:
                raise ValueError(f"{path}: its parameter {name} does not fit this config "
                                 f"({None if y is None else y.shape} against {x.shape})")
        p = jax.tree_util.tree_unflatten(tree, out)
        self.run.update(ae_best=p["ae"], addr_best=p["addr"], gen_best=p["gen"])
        self.run["disc"] = self.run["disc"].replace(params=p["disc"])
        self.run["banks"], msgs = build_banks(self.cfg, p["ae"], self.train, self.bank_features)
        self.meta["stage"] = next(i for i, st in enumerate(self.table)
                                  if stages.STAGES.index(st.kind) >= si)
        self.meta["init_from"] = str(path)
        self.log(f"[init] networks from {path}; training banks rebuilt: " + ", ".join(msgs))

    # ------------------------------------------------------------------ jitted functions
    def _jit(self):
        cfg = self.cfg
        self.ae_step = jax.jit(functools.partial(stages.ae_step, cfg=cfg))
        self.ae_eval = jax.jit(functools.partial(stages.ae_eval, cfg=cfg))
        self.bank_features = jax.jit(functools.partial(stages.bank_features, cfg=cfg))
        self.frozen_features = jax.jit(functools.partial(stages.frozen_features, cfg=cfg))
        self.addr_steps = {w: jax.jit(functools.partial(stages.addr_step, cfg=cfg, warm=w))
                           for w in (True, False)}
        self.int_eval = jax.jit(functools.partial(stages.intention_eval, cfg=cfg, k=cfg.intent.num_intentions))
        self.gan_step = jax.jit(functools.partial(stages.gan_step, cfg=cfg))
        self.pred_eval = jax.jit(functools.partial(stages.predict_eval, cfg=cfg, k=cfg.intent.num_intentions))
        self.chain_features = jax.jit(functools.partial(stages.chain_features, cfg=cfg))
        self._chain_steps: dict = {}          # one jitted chain step per ChainRun.weights
        self.chain_nearest = jax.jit(functools.partial(stages.chain_nearest, cfg=cfg))
        self.joint_step = jax.jit(functools.partial(stages.joint_step, cfg=cfg))
        if self.mesh is not None:
            self.run = parallel.replicate(self.run, self.mesh)
            dp = functools.partial(parallel.data_parallel, mesh=self.mesh)
            self.ae_step, self.gan_step = dp(self.ae_step), dp(self.gan_step)
            self.joint_step = dp(self.joint_step)
            self.addr_steps = {w: dp(f) for w, f in self.addr_steps.items()}
            (self.ae_eval, self.bank_features, self.frozen_features, self.int_eval,
             self.pred_eval) = (dp(f, gather=True) for f in (
                self.ae_eval, self.bank_features, self.frozen_features, self.int_eval,
                self.pred_eval))

    def chain_step(self, weights: tuple[float, ...]) -> Callable:
        """`stages.chain_step` jitted for one run's loss weights (data-parallel on a mesh)."""
        if weights not in self._chain_steps:
            fn = jax.jit(functools.partial(stages.chain_step, cfg=self.cfg, weights=weights))
            if self.mesh is not None:
                fn = parallel.data_parallel(fn, mesh=self.mesh)
            self._chain_steps[weights] = fn
        return self._chain_steps[weights]

    def _log_metrics(self, rec: dict):
        if not self.main:
            return
        rec = dict(rec, time=time.time())
        with open(self.workdir / "metrics.jsonl", "a") as f:
            f.write(json.dumps(rec) + "\n")
        if self.tb is not None:
            for k, v in rec.items():
                if isinstance(v, float) and k != "time":
                    self.tb.add_scalar(f"{rec['stage']}/{k}", v, self.meta["step"])
            self.tb.flush()

    def _account_time(self):
        """Add the wall time since the last call to the running stage's meta["seconds"], so a
        checkpoint carries the time spent up to it and a resumed stage reports its whole time."""
        now = time.time()
        if self._clock is not None and self.meta["stage"] < len(self.table):
            name = self.table[self.meta["stage"]].name
            self.meta["seconds"][name] = self.meta["seconds"].get(name, 0.0) + now - self._clock
        self._clock = now

    def save(self):
        self._account_time()
        # With several processes every one joins orbax's collective save (it needs all of
        # them); orbax's primary host, process 0, writes the files of replicated arrays.
        if self.mesh is not None:
            self.run = parallel.replicate(self.run, self.mesh)
        self.meta["save"] += 1
        self.mngr.save(self.meta["save"], self.run, self.meta)

    # ------------------------------------------------------------------------ the stages
    def run_all(self, only: str | None = None) -> dict:
        try:
            return self._run_all(only)
        finally:
            lock.release(self.workdir)

    @functools.cached_property
    def table(self) -> tuple[Stage, ...]:
        """The recipe's stages in order, each with its own early stopping: the autoencoders,
        the banks, the addresser's warm-up and training, the cGAN, each run of the chain stage
        (`train.chain`: "chain", "chain2", ...) and the joint fine-tune (a no-op at
        `train.joint_epochs` 0)."""
        t = self.cfg.train
        table = [Stage("ae", self.stage_ae, t.stopping, "ae"),
                 Stage("bank", self.stage_bank, None, "bank"),
                 Stage("addr_warm", self.stage_addr_warm, None, "addr_warm"),
                 Stage("addr", self.stage_addr, t.stopping, "addr"),
                 Stage("gan", self.stage_gan, t.stopping, "gan")]
        for i, run in enumerate(t.chain):
            name = "chain" if i == 0 else f"chain{i + 1}"
            table.append(Stage(name, functools.partial(self.stage_chain, name, run),
                               run.stopping, "chain"))
        table.append(Stage("joint", self.stage_joint, t.stopping, "joint"))
        return tuple(table)

    def _run_all(self, only: str | None) -> dict:
        for si, st in enumerate(self.table):
            if si < self.meta["stage"]:
                continue
            if only is not None and st.kind != only:
                self.log(f"[stage] {st.name}: not run (--stage {only})")
                break
            self._clock = time.time()
            self.val = val_subset(self.val_all, st.stopping.val_max if st.stopping else 0)
            st.run()
            self._account_time()
            self._clock = None
            self.meta.update(stage=si + 1, epoch=0, batch=0)
            self.save()
        if self.meta["stage"] >= len(self.table):
            self.export()
        self.mngr.close()
        return self.meta

    def _epochs(self, name: str, n_epochs: int, step: Callable, validate: Callable | None,
                best_key: str | None, lower_is_better: bool = True, batch_size: int = 0):
        cfg, bs = self.cfg, batch_size or self.cfg.train.batch_size
        nb = num_batches(len(self.train), bs)
        si = next(i for i, st in enumerate(self.table) if st.name == name)
        stop = self.table[si].stopping or Stopping()
        stage_salt = si * 100_003
        patience = stop.patience if validate is not None else 0
        best_epoch = self.meta.setdefault("best_epoch", {})
        while self.meta["epoch"] < n_epochs:
            if patience and self.meta["epoch"] - best_epoch.get(name, 0) >= patience:
                self.log(f"[{name}] stopped after epoch {self.meta['epoch']}: no better validation "
                         f"score for {patience} epochs (best at epoch {best_epoch.get(name, 0)})")
                break
            ep = self.meta["epoch"]
            bar = tqdm(total=nb, initial=self.meta["batch"], desc=f"{name} {ep + 1}/{n_epochs}",
                       disable=not self.progress, file=sys.stdout, leave=False, dynamic_ncols=True)
            loss_sum, loss_n = 0.0, 0
            losses = []
            for bi, idx in enumerate(epoch_batches(len(self.train), bs, shuffle=True,
                                                   seed=cfg.train.seed, epoch=ep + stage_salt)):
                if bi < self.meta["batch"]:
                    continue
                rows, _ = padded_rows(idx, bs)
                key = jax.random.fold_in(self.key, self.meta["step"])
                losses.append(step(batch_from_samples(self.train, idx, bs), rows, key))
                self.meta["step"] += 1
                self.meta["batch"] = bi + 1
                bar.update(1)
                if len(losses) >= 20:
                    vals = [float(x) for x in losses]
                    loss_sum, loss_n = loss_sum + sum(vals), loss_n + len(vals)
                    losses = []
                    bar.set_postfix(loss=f"{loss_sum / loss_n:.4f}")
                if self.meta["step"] % cfg.train.ckpt_every_steps == 0:
                    self.save()
            vals = [float(x) for x in losses]
            loss_sum, loss_n = loss_sum + sum(vals), loss_n + len(vals)
            bar.close()
            rec = {"stage": name, "epoch": ep + 1, "train_loss": loss_sum / max(loss_n, 1)}
            if validate is not None and ((ep + 1) % stop.eval_every == 0 or ep + 1 == n_epochs):
                val = validate()
                rec.update(val)
                score = val["val_score"]
                best = self.meta["best"].get(name)
                better = best is None or (score < best if lower_is_better else score > best)
                if better:
                    self.meta["best"][name] = score
                    best_epoch[name] = ep + 1
                    self.run[best_key] = self._current(name)
                rec["best"] = self.meta["best"][name]
            elif best_key is not None:
                self.run[best_key] = self._current(name)
            self.log(" ".join([f"[{name}] epoch {ep + 1}/{n_epochs}"] +
                              [f"{k}={v:.4f}" if isinstance(v, float) else f"{k}={v}"
                               for k, v in rec.items() if k not in ("stage", "epoch")]))
            self._log_metrics(rec)
            self.meta["epoch"] = ep + 1
            self.meta["batch"] = 0
            self.save()

    def _current(self, name: str):
        kind = next(st.kind for st in self.table if st.name == name)
        return {"ae": lambda: self.run["ae"].params, "addr_warm": lambda: self.run["addr"].params,
                "addr": lambda: self.run["addr"].params, "gan": lambda: self.run["gen"].params,
                "chain": lambda: self.run["addr"].params,
                "joint": lambda: self.run["joint"].params}[kind]()

    def stage_ae(self):
        def step(batch, rows, key):
            self.run["ae"], loss = self.ae_step(self.run["ae"], batch, key)
            return loss

        def validate():
            (err,) = map_rows(self.val, self.cfg.train.batch_size,
                              lambda b, i: self.ae_eval(self.run["ae"].params, b))
            return {"val_ae_fde": float(err.mean()), "val_score": float(err.mean())}

        self._epochs("ae", self.cfg.train.ae_epochs, step, validate, "ae_best")

    def stage_bank(self):
        banks, msgs = build_banks(self.cfg, self.run["ae_best"], self.train,
                                  self.bank_features)
        for r, bank in enumerate(banks):
            n_valid, need = int(np.asarray(bank.valid).sum()), self.cfg.intent.prefilter[r]
            if n_valid < need:
                raise ValueError(f"memory bank of scale {r} holds {n_valid} items, fewer than the "
                                 f"{need} candidates intent.prefilter asks for; lower it or the thresholds")
        self.run["banks"] = banks
        self.log("[bank] items kept after the eq. 9 filter: " + ", ".join(msgs))
        self._log_metrics({"stage": "bank", "sizes": msgs})

    def _int_validate(self, banks=None):
        params = {"ae": self.run["ae_best"], "addr": self.run["addr"].params}
        key = jax.random.key(self.cfg.train.eval_seed)
        banks = self.run["banks"] if banks is None else banks
        (err,) = map_rows(self.val, self.cfg.train.batch_size,
                          lambda b, i: self.int_eval(params, banks, b, jax.random.fold_in(key, i)))
        return {"val_intent_minFDE": float(err.mean()), "val_score": float(err.mean())}

    def frozen(self, rows: np.ndarray, full_scale_query: bool = False):
        """The `stages.Frozen` rows of training samples `rows` ([B] indices; with
        `full_scale_query` only the cGAN's f_past, `query[0]`). The whole split's is computed
        once per process, after the bank stage (it depends only on `ae_best` and the banks,
        which no later stage changes)."""
        if self._frozen is None:
            t0 = time.time()
            out = map_rows(self.train, self.cfg.train.batch_size,
                           lambda b, i: tuple(jax.tree.leaves(self.frozen_features(
                               self.run["ae_best"], self.run["banks"], b))))
            n = len(self.cfg.model.windows)
            self._frozen = stages.Frozen(tuple(out[:n]), tuple(out[n:]))
            self.log(f"[frozen] queries and candidates of {len(self.train)} training samples "
                     f"in {time.time() - t0:.1f} s")
        if full_scale_query:
            return stages.Frozen((self._frozen.query[0][rows],), ())
        return jax.tree.map(lambda a: a[rows], self._frozen)

    def stage_addr_warm(self):
        def step(batch, rows, key):
            self.run["addr"], loss = self.addr_steps[True](self.run["addr"], self.run["ae_best"],
                                                           self.run["banks"], batch, key,
                                                           self.frozen(rows))
            return loss
        self._epochs("addr_warm", self.cfg.train.addr_warm_epochs, step, None, "addr_best",
                     batch_size=self.cfg.train.addr_batch_size)

    def stage_addr(self):
        if self.meta["epoch"] == 0 and self.meta["batch"] == 0:   # fine-tune with its own lr
            t = self.cfg.train
            self.run["addr"] = stages.make_state(self.run["addr_best"], t.addr_lr, t.clip)

        def step(batch, rows, key):
            self.run["addr"], loss = self.addr_steps[False](self.run["addr"], self.run["ae_best"],
                                                            self.run["banks"], batch, key,
                                                            self.frozen(rows))
            return loss
        self._epochs("addr", self.cfg.train.addr_epochs, step, self._int_validate, "addr_best",
                     batch_size=self.cfg.train.addr_batch_size)

    def stage_gan(self):
        def step(batch, rows, key):
            fr = self.frozen(rows, full_scale_query=True)
            self.run["gen"], self.run["disc"], logs = self.gan_step(
                self.run["gen"], self.run["disc"], self.run["ae_best"], batch, key, fr)
            return logs["traj_loss"]

        def validate():
            return self._pred_validate(dict(best_params(self.run), gen=self.run["gen"].params),
                                       self.run["banks"])

        self._epochs("gan", self.cfg.train.gan_epochs, step, validate, "gen_best")

    def _pred_validate(self, params, banks):
        """The whole pipeline on the validation split at K = intent.num_intentions; the score
        is minADE + minFDE."""
        key = jax.random.key(self.cfg.train.eval_seed)
        ade, fde, afde = map_rows(self.val, self.cfg.train.batch_size,
                                  lambda b, i: self.pred_eval(params, banks, b,
                                                              jax.random.fold_in(key, i)))
        k = self.cfg.intent.num_intentions
        return {f"val_minADE_{k}": float(ade.mean()), f"val_minFDE_{k}": float(fde.mean()),
                f"val_ADE_at_minFDE_{k}": float(afde.mean()),
                "val_score": float(ade.mean() + fde.mean())}

    def _chain_bank(self):
        """The bank the chain and joint stages train on, once per process: the bank the model
        ships with (`export_banks`, with `memory.export_augment` built from copies of the
        training samples, in its stored precision, `checkpoint.as_stored`), every row carrying the track of the sample it was built from
        (`track_groups`; copies keep theirs), for leave-one-out retrieval. Sets
        `_chain_banks` and `_tracks` = (the training samples' tracks [N], per scale the bank
        rows' [M]); returns export_banks' messages."""
        cfg = self.cfg
        tracks = holdout_groups(bank_samples(self.train, cfg.memory.export_augment),
                                cfg.data.t_obs + cfg.data.t_pred, cfg.train.chain_holdout)
        sources: list = []
        banks, msgs = export_banks(cfg, self.run["ae_best"], self.train, None,
                                   self.bank_features, sources=sources)
        banks = checkpoint.as_stored(banks, cfg.memory.store_dtype)   # what the model will ship
        bank_groups = []
        for src, bank in zip(sources, banks):
            g = np.full((bank.valid.shape[0], tracks.shape[1]), -1, np.int32)
            g[:len(src)] = tracks[src]
            bank_groups.append(g)
        # bank_samples puts the originals first
        self._tracks = (tracks[:len(self.train)], jax.device_put(tuple(bank_groups)))
        self._chain_banks = banks
        return msgs

    def _validate_start(self, name: str, validate: Callable):
        """Epoch 0 of a fine-tuning stage: its starting point is validated and competes for
        the stage's best state."""
        self.meta.setdefault("best_epoch", {})[name] = 0
        val = validate()
        self.meta["best"][name] = val["val_score"]
        self._log_metrics({"stage": name, "epoch": 0, **val})
        self.log(f"[{name}] epoch 0 " + " ".join(f"{k}={v:.4f}" for k, v in val.items()))

    def _build_chain(self):
        """The chain stage's data, once per process: the whole split's leave-one-out
        candidates on `_chain_bank`, decoded by the frozen autoencoders. Sets `_chain`."""
        t0, cfg, bs = time.time(), self.cfg, self.cfg.train.batch_size
        msgs = self._chain_bank()
        banks, (groups, bank_groups) = self._chain_banks, self._tracks
        out, nearest = [], []
        for idx in epoch_batches(len(self.train), bs, shuffle=False):
            rows, mask = padded_rows(idx, bs)
            batch = batch_from_samples(self.train, idx, bs)
            data = self.chain_features(self.run["ae_best"], banks, bank_groups, batch, groups[rows])
            out.append([np.asarray(v)[mask] for v in jax.tree.leaves(data)])
            nearest.append(np.asarray(self.chain_nearest(data, batch))[mask])
        out = [np.concatenate(c) for c in zip(*out)]
        n = len(cfg.model.windows)
        self._chain = stages.ChainData(tuple(out[:n]), tuple(out[n:2 * n]), tuple(out[2 * n:]))
        self.log(f"[chain] bank: {', '.join(msgs)}; candidates of {len(self.train)} training "
                 f"samples held out by {cfg.train.chain_holdout}, decoded in "
                 f"{time.time() - t0:.1f} s; truth to nearest candidate "
                 f"{np.mean(np.concatenate(nearest)):.4f} {self.train.units}")

    def stage_chain(self, name: str, run: ChainRun):
        """One run of the chain stage (`ChainRun`), from the best addressers so far."""
        t = self.cfg.train
        if run.epochs <= 0:
            return
        if run.select not in CHAIN_SELECT:
            raise ValueError(f"train.chain[].select must be one of {CHAIN_SELECT}, not {run.select!r}")
        if self._chain is None:
            self._build_chain()
        validate = functools.partial(self._chain_validate, run.select)
        if self.meta["epoch"] == 0 and self.meta["batch"] == 0:   # its own optimizer state
            self.run["addr"] = stages.make_state(self.run["addr_best"], run.lr, t.clip)
            self.meta.pop("chain_nll_width", None)
            self._validate_start(name, validate)
        weights = tuple(run.weights)

        def step(batch, rows, key):
            data = jax.tree.map(lambda a: a[rows], self._chain)
            self.run["addr"], loss, _ = self.chain_step(weights)(
                self.run["addr"], self._chain_banks, batch, data, key)
            return loss
        self._epochs(name, run.epochs, step, validate, "addr_best",
                     batch_size=t.addr_batch_size)

    def _chain_validate(self, select: str) -> dict:
        """The chain stage's validation: minFDE_K of the intentions and, with `select` "nll",
        the true endpoint's NLL under the inclination and under uniform weights (nats per
        agent) at one kernel width, fitted to uniform weights at the stage's start and kept in
        the run's metadata, so that a resumed stage scores its epochs alike."""
        val = self._int_validate(self._chain_banks)
        if select == "minfde":
            return val
        params = {"ae": self.run["ae_best"], "addr": self.run["addr"].params}
        h = self.meta.get("chain_nll_width")
        if h is None:                       # the stage's start: fit the width on the grid
            out = evaluation.calibration(self.cfg, params, self._chain_banks, self.val,
                                         evaluation.bandwidth_grid(self.val))
            h = self.meta["chain_nll_width"] = evaluation.fitted_width(out)
        else:
            out = evaluation.calibration(self.cfg, params, self._chain_banks, self.val, [h])
        i = int(np.argmin(np.abs(out["bandwidths"] - h)))
        nll = float(out["nll_inclination"][i])
        return {**val, "val_nll": nll, "val_nll_uniform": float(out["nll_uniform"][i]),
                "val_score": nll}

    def stage_joint(self):
        """All modules fine-tuned together (Section IV-B, `stages.joint_step`) on the chain
        stage's bank, which stays as the starting autoencoders built it (at the small learning
        rate of this stage their features move little); each validation, and the export,
        rebuild the shipped bank with the current autoencoders."""
        t = self.cfg.train
        if t.joint_epochs <= 0:
            return
        if self._tracks is None:
            msg = self._chain_bank()
            self.log("[joint] bank: " + ", ".join(msg))

        def validate():
            p = self.run["joint"].params
            banks, _ = export_banks(self.cfg, p["ae"], self.train, None, self.bank_features)
            banks = checkpoint.as_stored(banks, self.cfg.memory.store_dtype)
            return self._pred_validate(dict(p, disc=self.run["joint_disc"].params), banks)

        if self.meta["epoch"] == 0 and self.meta["batch"] == 0:   # start from the best states
            start = {k: self.run[f"{k}_best"] for k in ("ae", "addr", "gen")}
            self.run["joint"] = stages.make_state(start, t.joint_lr, t.clip)
            self.run["joint_disc"] = stages.make_state(self.run["disc"].params, t.joint_lr, t.clip)
            self.run["joint_best"] = start
            self._validate_start("joint", validate)

        def step(batch, rows, key):
            self.run["joint"], self.run["joint_disc"], logs = self.joint_step(
                self.run["joint"], self.run["joint_disc"], self._chain_banks, self._tracks[1],
                batch, stages.Tracks(self._tracks[0][rows]), key)
            return logs["loss"]
        self._epochs("joint", t.joint_epochs, step, validate, "joint_best")
        best = self.run["joint_best"]
        self.run.update(ae_best=best["ae"], addr_best=best["addr"], gen_best=best["gen"])
        self.run["disc"] = self.run["disc"].replace(params=self.run["joint_disc"].params)
        # the autoencoders changed: the training banks follow them, and export rebuilds its own
        self.run["banks"], _ = build_banks(self.cfg, best["ae"], self.train, self.bank_features)
        self._chain_banks = None

    def export(self):
        meta = {k: self.meta[k] for k in ("versions", "data", "best", "seconds", "step")}
        meta["config"] = config_lib.to_dict(self.cfg)   # in today's form (`config.upgrade`)
        if self._chain_banks is not None:    # the chain stage built the exported banks already
            banks, msgs = self._chain_banks, []
        else:
            banks, msgs = export_banks(self.cfg, self.run["ae_best"], self.train,
                                       self.run["banks"], self.bank_features)
        if msgs:
            self.log("[export] bank of the exported model: " + ", ".join(msgs))
        checkpoint.save_model(self.workdir, best_params(self.run), banks, meta,
                              self.cfg.memory.store_dtype)
        self.log(f"[export] model written to {checkpoint.model_dir_for_write(self.workdir)}")


def train_and_evaluate(cfg: Config, workdir, data_root=None, stage: str | None = None,
                       log: Callable = print, progress: bool = True, mesh=None,
                       tensorboard: bool = False, init_from: str | None = None) -> dict:
    """Train every stage (or only `stage`, if the earlier ones are done) and export the model.
    `mesh` (optional, `parallel.make_mesh`): data-parallel over its devices. `init_from`: a
    trained model whose networks the run starts from (`Trainer._init_from`)."""
    return Trainer(cfg, workdir, data_root, log, progress, mesh=mesh,
                   tensorboard=tensorboard, init_from=init_from).run_all(only=stage)
