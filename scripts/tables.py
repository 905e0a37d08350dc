"""Render the result tables of README.md and docs/*.md from the committed JSON under results/
(nothing is typed in by hand) and write them between their markers.

  python scripts/tables.py            # print every table
  python scripts/tables.py --readme   # rewrite every <!-- table:NAME --> block, in whichever of
                                      # README.md and docs/*.md holds it (alias: --write)
  python scripts/tables.py --readme --docs-only   # the same in docs/*.md alone, README.md untouched

Needs the project's environment (.venv/bin/python): Table IV uses dpiu_jax.metrics and
several tables read configs/.
"""
import functools
import json
import re
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

DATASETS = ["eth", "hotel", "univ", "zara1", "zara2", "sdd", "apolloscape"]
ETH = DATASETS[:5]
PAPER = {  # DPIU paper Tables I-III (K = 20): (ADE, FDE); SDD ADE is FDE-selected, in pixels
    "eth": (0.36, 0.58), "hotel": (0.09, 0.14), "univ": (0.21, 0.41), "zara1": (0.15, 0.30),
    "zara2": (0.14, 0.21), "sdd": (8.29, 12.12), "apolloscape": (0.53, 0.91)}
MEMONET = {"eth": (0.40, 0.61), "hotel": (0.11, 0.17), "univ": (0.24, 0.43), "zara1": (0.18, 0.32),
           "zara2": (0.14, 0.24), "sdd": (8.56, 12.66)}


def load(pattern):
    out = {}
    for p in sorted(Path("results").glob(pattern)):
        r = json.loads(p.read_text())
        out[r["dataset"]] = r
    return out


def headline(r, k=20):
    """The protocol of each benchmark: SDD ADE is FDE-selected (method-notes A12). Over several
    evaluation keys (`evaluate.py --seeds`) the means."""
    ade = r[f"ADE_at_minFDE_{k}"] if r["dataset"] == "sdd" else r[f"minADE_{k}"]
    return ade, r[f"minFDE_{k}"]


def eval_keys(r):
    """The evaluation keys of a record: its eval_seeds (`evaluate.py --seeds`) or its one
    eval_seed, as a tuple."""
    return tuple(r["eval_seeds"]) if "eval_seeds" in r else (r.get("eval_seed"),)


def shipped(d, like=None):
    """A shipped model's test record: results/models/<d>.json (scripts/evaluate_all.sh, keys
    0-4), or, where `like` (a record to set it beside) was evaluated under other keys, the
    record of the same command under like's one key, results/models_key<key>/<d>.json
    (`OUT=results/models_key1234 KEYS= bash scripts/evaluate_all.sh`); None if there is none."""
    paths = [Path(f"results/models/{d}.json")]
    if like is not None and len(eval_keys(like)) == 1:
        paths.append(Path(f"results/models_key{eval_keys(like)[0]}/{d}.json"))
    for p in paths:
        if p.exists():
            r = json.loads(p.read_text())
            if like is None or eval_keys(r) == eval_keys(like):
                return r
    return None


def shipped_like(others):
    """{dataset: `shipped(dataset, like=record)`} for the records of `others` that have one."""
    out = {d: shipped(d, like=r) for d, r in others.items()}
    return {d: r for d, r in out.items() if r is not None}


def headline_per_key(r, k=20):
    """(ADE, FDE) lists of each evaluation key of a multi-key record, None for one key."""
    if f"minFDE_{k}_per_key" not in r:
        return None
    ade = f"ADE_at_minFDE_{k}" if r["dataset"] == "sdd" else f"minADE_{k}"
    return r[f"{ade}_per_key"], r[f"minFDE_{k}_per_key"]


def _sd(xs):
    return statistics.stdev(xs) if len(xs) > 1 else 0.0


def spread(mean, std=None):
    """ "mean ± std" (3 decimals) of a metric over evaluation keys, or the value alone."""
    return f"{mean:.3f}" if std is None else f"{mean:.3f} ± {std:.3f}"


def headline_cell(r, k=20):
    """ "ADE / FDE", each "mean ± sample std" over the record's evaluation keys when it has
    several (e.g. 0.449 ± 0.004 / 0.652 ± 0.008)."""
    a, f = headline(r, k)
    per = headline_per_key(r, k)
    if per is None:
        return f"{a:.3f} / {f:.3f}"
    return f"{spread(a, _sd(per[0]))} / {spread(f, _sd(per[1]))}"


def eth_average_cell(recs, k=20):
    """The ETH-UCY average of the five scenes' headline ADE / FDE; when all five were evaluated
    under the same several keys, "mean ± sample std" over the keys of the per-key average; the
    average of the five means, marked "(mixed keys)", where their keys differ."""
    pers = [headline_per_key(recs[d], k) for d in ETH]
    same = len({eval_keys(recs[d]) for d in ETH}) == 1
    if all(pers) and same:
        avg = [[sum(p[i][j] for p in pers) / 5 for j in range(len(pers[0][i]))] for i in (0, 1)]
        return " / ".join(spread(statistics.mean(x), _sd(x)) for x in avg)
    return "{:.3f} / {:.3f}".format(*(sum(headline(recs[d], k)[i] for d in ETH) / 5 for i in (0, 1))) \
        + ("" if same else " (mixed keys)")


def cv_table():
    recs = load("baselines/cv_*.json")
    rows = ["| dataset | test samples | units | ADE (K=1) | FDE (K=1) |", "|---|---:|---|---:|---:|"]
    for d in DATASETS:
        if d in recs:
            r = recs[d]
            rows.append(f"| {d} | {r['n']} | {r['units']} | {r['minADE_1']:.3f} | {r['minFDE_1']:.3f} |")
    if all(d in recs for d in ETH):
        rows.append(f"| ETH-UCY average | | m | {sum(recs[d]['minADE_1'] for d in ETH) / 5:.3f} | "
                    f"{sum(recs[d]['minFDE_1'] for d in ETH) / 5:.3f} |")
    return "\n".join(rows)


def model_table():
    recs, cv = load("models/*.json"), load("baselines/cv_*.json")
    rows = ["| dataset | units | ADE_20 | FDE_20 | minADE_20 | DPIU paper | MemoNet (must reach) | vs constant velocity (ADE / FDE) | eval s per key | train s |",
            "|---|---|---:|---:|---:|---|---|---|---:|---:|"]
    for d in DATASETS:
        if d not in recs:
            rows.append(f"| {d} | | not trained yet | | | {PAPER[d][0]}/{PAPER[d][1]} | {'/'.join(map(str, MEMONET.get(d, ('-', '-'))))} | | | |")
            continue
        r = recs[d]
        a, f = headline(r)
        c = cv.get(d)
        rel = f"{100 * (a / c['minADE_1'] - 1):+.0f}% / {100 * (f / c['minFDE_1'] - 1):+.0f}%" if c else ""
        tsec = sum((r.get("trained_seconds") or {}).values())
        cells = headline_cell(r).replace(" / ", " | ")
        mina = spread(r["minADE_20"], r.get("minADE_20_std"))
        rows.append(f"| {d} | {r['units']} | {cells} | {mina} | {PAPER[d][0]}/{PAPER[d][1]} | "
                    f"{'/'.join(map(str, MEMONET.get(d, ('-', '-'))))} | {rel} | {r['seconds'] / len(eval_keys(r)):.1f} | {tsec:.0f} |")
    if all(d in recs for d in ETH):
        avg = eth_average_cell(recs).replace(" / ", " | ")
        rows.append(f"| ETH-UCY average | m | {avg} | | 0.18/0.32 | 0.21/0.35 | | | |")
    return "\n".join(rows)


def k_table():
    from dpiu_jax.metrics import decline_table
    p = Path("results/paper/sdd_k.json")
    if not p.exists():
        return "(not generated yet: run scripts/paper_tables.sh)"
    r = json.loads(p.read_text())
    ks = sorted(r["ks"], reverse=True)
    ade = {k: r[f"ADE_at_minFDE_{k}"] for k in ks}
    fde = {k: r[f"minFDE_{k}"] for k in ks}
    da, df = decline_table(ade), decline_table(fde)
    paper = {20: (8.29, 12.13, None, None), 14: (9.40, 14.94, 13.39, 23.17), 8: (10.91, 18.82, 16.06, 25.97),
             2: (15.56, 29.94, 42.62, 59.09)}
    q = Path("results/paper/sdd_k_by_probability.json")
    prob = json.loads(q.read_text()) if q.exists() else {}
    rows = ["| K | ADE (px) | ADE% | FDE (px) | FDE% | ranked by probability ADE / FDE (px) "
            "| paper ADE (ADE%) | paper FDE (FDE%) |", "|---:|---:|---:|---:|---:|---:|---|---|"]
    for k in ks:
        pa = paper.get(k)
        pad = f"{pa[0]}" + (f" ({pa[2]}%)" if pa and pa[2] else "") if pa else ""
        pfd = f"{pa[1]}" + (f" ({pa[3]}%)" if pa and pa[3] else "") if pa else ""
        pr = (f"{prob[f'ADE_at_minFDE_{k}']:.2f} / {prob[f'minFDE_{k}']:.2f}"
              if f"minFDE_{k}" in prob else "")
        rows.append(f"| {k} | {ade[k]:.2f} | {'' if k not in da else f'{da[k]:.2f}%'} | {fde[k]:.2f} | "
                    f"{'' if k not in df else f'{df[k]:.2f}%'} | {pr} | {pad} | {pfd} |")
    return "\n".join(rows)


def k_all_table():
    """K = 14, 8, 2 on the test splits, the shipped choice for coverage against the paper's
    ranking by probability (results/paper/<d>_k.json, <d>_k_by_probability.json, written by
    scripts/paper_tables.sh with KSETS)."""
    rows = ["| dataset (test) | units | K | ranked by probability ADE / FDE | shipped (chosen for coverage) ADE / FDE | FDE change |",
            "|---|---|---:|---:|---:|---:|"]
    for d in DATASETS:
        a, b = Path(f"results/paper/{d}_k_by_probability.json"), Path(f"results/paper/{d}_k.json")
        if not (a.exists() and b.exists()):
            continue
        off, on = json.loads(a.read_text()), json.loads(b.read_text())
        for k in (14, 8, 2):
            (ao, fo), (an, fn) = headline(off, k), headline(on, k)
            rows.append(f"| {d} | {on['units']} | {k} | {ao:.3f} / {fo:.3f} | {an:.3f} / {fn:.3f} | "
                        f"{100 * (fn / fo - 1):+.1f} % |")
    if len(rows) == 2:
        return "(not generated yet: KSETS=... bash scripts/paper_tables.sh)"
    return "\n".join(rows)


ABLATIONS = ("no_multiscale", "no_inclination", "no_dropout", "no_prior")


def _ablation_record(key, d):
    """results/paper/ablation_<key>_<d>.json; the full model's row is its headline evaluation
    (the same command) under the ablation runs' keys (`shipped`)."""
    if key != "full":
        p = Path(f"results/paper/ablation_{key}_{d}.json")
        return json.loads(p.read_text()) if p.exists() else None
    like = next((r for r in (_ablation_record(v, d) for v in ABLATIONS) if r), None)
    return shipped(d, like)


def ablation_table():
    # The paper's Table VI adds the parts cumulatively; its rows "multiscale + inclination" and
    # "multiscale + dropout" are our "without dropout" and "without inclination".
    paper = {"full": "8.29 / 12.13, 0.18 / 0.32", "no_inclination": "8.33 / 12.37, 0.20 / 0.34",
             "no_dropout": "8.48 / 12.49, 0.21 / 0.35"}
    rows = ["| variant | SDD ADE (px) | SDD FDE (px) | ETH-UCY avg ADE (m) | ETH-UCY avg FDE (m) | paper: SDD, ETH-UCY (ADE / FDE) |",
            "|---|---:|---:|---:|---:|---|"]
    names = [("full", "full DPIU"), ("no_multiscale", "without multiscale"), ("no_inclination", "without inclination"),
             ("no_dropout", "without coarse-intention dropout"), ("no_prior", "without KDE prior (eq. 17-21)")]
    any_ = False
    for key, label in names:
        cells = []
        for d in ("sdd", "eth_ucy"):
            if d == "sdd":
                r = _ablation_record(key, "sdd")
                if r:
                    a, f = headline(r)
                    cells += [f"{a:.2f}", f"{f:.2f}"]
                    any_ = True
                else:
                    cells += ["", ""]
            else:
                rs = [r for r in (_ablation_record(key, e) for e in ETH) if r]
                if rs:
                    n = len(rs)
                    tag = "" if n == 5 else f" ({'+'.join(r['dataset'] for r in rs)})"
                    cells += [f"{sum(x['minADE_20'] for x in rs) / n:.3f}{tag}", f"{sum(x['minFDE_20'] for x in rs) / n:.3f}"]
                else:
                    cells += ["", ""]
        rows.append(f"| {label} | " + " | ".join(cells) + f" | {paper.get(key, '')} |")
    return "\n".join(rows) if any_ else "(not generated yet: run scripts/paper_tables.sh)"


def ablation_retrained_table():
    """Table VI's parts off at inference on the shipped networks against models retrained
    without them (scripts/retrain_ablation.sh), test and validation, K = 20."""
    rows = ["| dataset | variant | test ADE / FDE, switched off at inference | test ADE / FDE, "
            "retrained without it | validation minFDE_20: switched off / retrained |",
            "|---|---|---:|---:|---:|"]
    P = Path("results/paper")
    rd = lambda p: json.loads(p.read_text()) if p.exists() else None   # noqa: E731
    pair = lambda r: "{:.3f} / {:.3f}".format(*headline(r)) if r else ""   # noqa: E731
    fde = lambda r: f"{r['minFDE_20']:.3f}" if r else ""   # noqa: E731
    for d in DATASETS:
        if not any(P.glob(f"retrained_*_{d}.json")):
            continue
        full, full_val = _ablation_record("full", d), rd(P / f"ablation_full_{d}_val.json")
        rows.append(f"| {d} ({(full or {}).get('units', '')}) | full DPIU (shipped) | {pair(full)} | | "
                    f"{fde(full_val)} |")
        for key, label in (("no_multiscale", "without multiscale"),
                           ("no_inclination", "without inclination"),
                           ("no_dropout", "without coarse-intention dropout")):
            sw, re_ = rd(P / f"ablation_{key}_{d}.json"), rd(P / f"retrained_{key}_{d}.json")
            sw_val, re_val = rd(P / f"ablation_{key}_{d}_val.json"), rd(P / f"retrained_{key}_{d}_val.json")
            val = " / ".join(fde(r) or "-" for r in (sw_val, re_val)) if sw_val or re_val else ""
            rows.append(f"| | {label} | {pair(sw)} | {pair(re_)} | {val} |")
    if len(rows) == 2:
        return "(not generated yet: bash scripts/retrain_ablation.sh)"
    return "\n".join(rows)


def _spread(rs):
    """Headline ADE / FDE of several results: (ADEs, FDEs, "ADE mean ± std | FDE mean ± std")."""
    import statistics
    a = [headline(r)[0] for r in rs]
    f = [headline(r)[1] for r in rs]
    sd = lambda x: statistics.stdev(x) if len(x) > 1 else 0.0
    return a, f, f"{statistics.mean(a):.3f} ± {sd(a):.3f} | {statistics.mean(f):.3f} ± {sd(f):.3f}"


def seeds_table():
    rows = ["| dataset | eval keys | ADE_20 mean ± std | FDE_20 mean ± std |", "|---|---:|---|---|"]
    found = False
    for d in DATASETS:
        ps = sorted(Path("results/paper").glob(f"seed_*_{d}.json"))
        if not ps:
            continue
        found = True
        rs = [json.loads(p.read_text()) for p in ps]
        _, _, cells = _spread(rs)
        rows.append(f"| {d} | {len(rs)} | {cells} |")
    return "\n".join(rows) if found else "(not generated yet: run scripts/paper_tables.sh)"


def train_seeds_table():
    """Mean ± std over training seeds of the short schedule: the configured seed's short model
    (results/models_short/<d>.json once a long-schedule model ships, else results/models/) plus
    results/train_seeds/<d>_seed*.json."""
    from dpiu_jax import configs
    rows = ["| dataset | training seeds | ADE_20 mean ± std | FDE_20 mean ± std | per seed (ADE / FDE) |",
            "|---|---|---|---|---|"]
    found = False
    short = load("models_short/*.json")
    for d in DATASETS:
        ps = sorted(Path("results/train_seeds").glob(f"{d}_seed*.json"))
        others = [(int(p.stem.split("_seed")[1]), json.loads(p.read_text())) for p in ps]
        model_rec = short.get(d) or (shipped(d, like=others[0][1]) if others else None)
        if not ps or model_rec is None:
            continue
        found = True
        rs = [(configs.load(d).train.seed, model_rec)] + others
        a, f, cells = _spread([r for _, r in rs])
        per = ", ".join(f"{s}: {x:.3f} / {y:.3f}" for (s, _), x, y in zip(rs, a, f))
        rows.append(f"| {d} | {len(rs)} | {cells} | {per} |")
    return "\n".join(rows) if found else "(not generated yet: run scripts/train_seeds.sh)"


def tried_table():
    """The first trained checkpoints (results/train_logs/previous/) against the shipped ones
    under the same key (`shipped`), test split, K = 20."""
    cur = shipped_like(load("train_logs/previous/*.json"))
    rows = ["| dataset | first checkpoints: ADE_20 / FDE_20 | shipped: ADE_20 / FDE_20 | change | MemoNet |",
            "|---|---|---|---|---|"]
    found = False
    for d in DATASETS:
        p = Path(f"results/train_logs/previous/{d}.json")
        if not p.exists() or d not in cur:
            continue
        found = True
        (a0, f0), (a1, f1) = headline(json.loads(p.read_text())), headline(cur[d])
        rows.append(f"| {d} | {a0:.3f} / {f0:.3f} | {a1:.3f} / {f1:.3f} | "
                    f"{100 * (a1 / a0 - 1):+.1f}% / {100 * (f1 / f0 - 1):+.1f}% | "
                    f"{'/'.join(map(str, MEMONET.get(d, ('-', '-'))))} |")
    return "\n".join(rows) if found else "(no previous results)"


def _jsonl(path):
    p = Path(path)
    return [json.loads(l) for l in p.read_text().splitlines()] if p.exists() else []


def bank_table():
    """Validation minFDE_20 against the memory: banks from part of the training samples
    (results/explore/bank_size_<d>.jsonl) and banks doubled with transformed copies
    (bank_augment_<d>.jsonl), both rebuilt around the same trained networks."""
    from dpiu_jax import configs
    cols = [("fraction", 0.25), ("fraction", 0.5), ("fraction", 0.75), ("aug", ("reverse",)),
            ("aug", ("mirror",)), ("aug", ("reverse", "mirror"))]
    rows = ["| dataset | all training samples | 25 % | 50 % | 75 % | + reversed | + mirrored | + both | shipped bank |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    found = False
    for d in DATASETS:
        recs = _jsonl(f"results/explore/bank_size_{d}.jsonl") + _jsonl(f"results/explore/bank_augment_{d}.jsonl")
        plain = [r for r in recs if "minFDE_20" in r and "train_fraction" not in r and "bank_augment" not in r]
        if not plain:
            continue
        found = True
        base = plain[0]["minFDE_20"]
        cells = []
        for kind, v in cols:
            hit = [r for r in recs if (r.get("train_fraction") == v if kind == "fraction"
                                       else tuple(r.get("bank_augment", ())) == v and "bank_augment" in r)]
            cells.append(f"{hit[0]['minFDE_20']:.3f} ({100 * (hit[0]['minFDE_20'] / base - 1):+.1f}%)"
                         if hit else "-")
        aug = configs.load(d).memory.export_augment
        rows.append(f"| {d} | {base:.3f} | " + " | ".join(cells) + f" | {' + '.join(('training',) + aug)} |")
    return "\n".join(rows) if found else "(not generated yet: run experiments/explore.sh)"


TUNE = [("base", "paper (L^r 320/400/480, ω 0.8/0.7/0.6)"), ("w10", "ω × 10"),
        ("n120", "L^r 120/180/240"), ("w10n120", "ω × 10, L^r 120/180/240")]


def tune_table():
    """Validation minFDE_20 of the shipped ETH-UCY models under the inference variants of
    experiments/tune_inference.sh (results/explore/tune/<d>_<variant>.json)."""
    from dpiu_jax import configs
    rows = ["| dataset | " + " | ".join(name for _, name in TUNE) + " | shipped |",
            "|---|" + "---:|" * len(TUNE) + "---|"]
    runs = {v: load(f"explore/tune/*_{v}.json") for v, _ in TUNE}
    for d in ETH:
        got = {v: runs[v].get(d) for v, _ in TUNE}
        if got["base"] is None:
            continue
        base = got["base"]["minFDE_20"]
        cells = [f"{r['minFDE_20']:.4f}" + ("" if v == "base" else f" ({100 * (r['minFDE_20'] / base - 1):+.1f}%)")
                 if r else "-" for (v, _), r in zip(TUNE, got.values())]
        ic = configs.load(d).intent
        ship = "paper" if ic.num_retrieved == (320, 400, 480) and ic.omega == (0.8, 0.7, 0.6) else \
            f"L^r {'/'.join(map(str, ic.num_retrieved))}, ω {'/'.join(f'{w:g}' for w in ic.omega)}"
        rows.append(f"| {d} | " + " | ".join(cells) + f" | {ship} |")
    return "\n".join(rows) if len(rows) > 2 else "(not generated yet: run experiments/tune_inference.sh)"

KINEMATIC = ("0.0", "0.25", "0.5", "0.75", "1.0")


def kinematic_table():
    """Validation ADE (each benchmark's: minADE_20, SDD ADE_at_minFDE_20) of the shipped models
    with their trajectories averaged with the constant-acceleration path at weight w
    (experiments/kinematic_sweep.sh, results/explore/kinematic/<d>_w<w>.json), and the weight
    each config ships (configs/, `model.kinematic_weight`)."""
    from dpiu_jax import configs
    rows = ["| dataset | " + " | ".join(f"w = {w}" for w in KINEMATIC) + " | shipped w |",
            "|---|" + "---:|" * len(KINEMATIC) + "---:|"]
    runs = {w: load(f"explore/kinematic/*_w{w}.json") for w in KINEMATIC}
    for d in DATASETS:
        got = {w: runs[w].get(d) for w in KINEMATIC}
        if got["0.0"] is None:
            continue
        base = headline(got["0.0"])[0]
        cells = [f"{headline(r)[0]:.4f}" + ("" if w == "0.0" else f" ({100 * (headline(r)[0] / base - 1):+.1f}%)")
                 if r else "-" for w, r in got.items()]
        rows.append(f"| {d} | " + " | ".join(cells) + f" | {configs.load(d).model.kinematic_weight:g} |")
    return "\n".join(rows) if len(rows) > 2 else "(not generated yet: run experiments/kinematic_sweep.sh)"


def kinematic_test_table():
    """Test, K = 20: the shipped models with the generator's trajectories alone (w = 0,
    results/explore/kinematic/test_w0/, a record of the change, chosen nothing) and with their
    kinematic weight under the same keys (`shipped`)."""
    before = load("explore/kinematic/test_w0/*.json")
    after = shipped_like(before)
    if not before:
        return "(not generated yet: OUT=results/explore/kinematic/test_w0 SET=model.kinematic_weight=0.0 bash scripts/evaluate_all.sh)"
    from dpiu_jax import configs
    rows = ["| dataset | w | test ADE, generator alone | test ADE, shipped | change | FDE (both) |",
            "|---|---:|---:|---:|---:|---:|"]
    for d in DATASETS:
        if d in before and d in after:
            a, b = headline(before[d]), headline(after[d])
            rows.append(f"| {d} | {configs.load(d).model.kinematic_weight:g} | {a[0]:.4f} | {b[0]:.4f} | "
                        f"{100 * (b[0] / a[0] - 1):+.1f} % | {b[1]:.4f} |")
    if all(d in before and d in after for d in ETH):
        a = sum(headline(before[d])[0] for d in ETH) / 5
        b = sum(headline(after[d])[0] for d in ETH) / 5
        rows.append(f"| ETH-UCY average | | {a:.4f} | {b:.4f} | {100 * (b / a - 1):+.1f} % | "
                    f"{sum(headline(after[d])[1] for d in ETH) / 5:.4f} |")
    return "\n".join(rows)


SELECTION = [({}, "paper: k-means (eq. 15-16)"), ({"intent.selection_restarts": 8}, "k-means, 8 restarts"),
             ({"intent.selection": "kmedians"}, "k-medians"),
             ({"intent.selection": "kmedians", "intent.selection_restarts": 8}, "k-medians, 8 restarts"),
             ({"intent.selection": "facility"}, "facility location"),
             ({"intent.temperature": 0.5}, "k-means, temperature 0.5"),
             ({"intent.temperature": 2.0}, "k-means, temperature 2"),
             ({"intent.selection": "facility", "intent.temperature": 0.5}, "facility, temperature 0.5"),
             ({"intent.selection": "facility", "intent.temperature": 2.0}, "facility, temperature 2"),
             ({"intent.selection": "facility", "intent.temperature": 4.0}, "facility, temperature 4")]


def selection_table():
    """Validation minFDE_20 (and the benchmark's ADE) of each intention selection, with the
    oracle (the best of all ~540 coarse intentions), results/selection/<d>.jsonl."""
    names = DATASETS + ["sdd_long", "univ_long", "zara1_long", "zara2_long"]   # <d>_long: long-schedule networks
    runs = {d: [r for r in _jsonl(f"results/selection/{d}.jsonl") if "eval_seed" not in r] for d in names}
    runs = {d: r for d, r in runs.items() if r}
    if not runs:
        return "(not generated yet: run experiments/selection_study.py)"
    ds = list(runs)
    rows = ["| selection (validation, K = 20) | " + " | ".join(
        f"{d.replace('_long', ' (long schedule)')} ADE / FDE" for d in ds) + " |",
            "|---|" + "---:|" * len(ds)]
    for ov, name in SELECTION:
        cells = []
        for d in ds:
            hit = [r for r in runs[d] if r.get("overrides") == ov]
            base = [r for r in runs[d] if r.get("overrides") == {}]
            if not hit:
                cells.append("-")
                continue
            a, f = headline(hit[0])
            rel = "" if not ov or not base else f" ({100 * (hit[0]['minFDE_20'] / base[0]['minFDE_20'] - 1):+.1f}%)"
            cells.append(f"{a:.3f} / {f:.3f}{rel}")
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    orc = []
    for d in ds:
        o = [r for r in runs[d] if "oracle_min_over_all_coarse_intentions" in r]
        orc.append(f"FDE {o[0]['oracle_min_over_all_coarse_intentions']:.3f}" if o else "-")
    rows.append("| oracle: best of all coarse intentions | " + " | ".join(orc) + " |")
    return "\n".join(rows)

def train_speed_table():
    """Training samples/s per stage, the earlier trainer (--old) and this code (--new) back to
    back on the benchmark machine (benchmarks/train_speed.py -> results/train_speed/sdd_amd.json)."""
    p = Path("results/train_speed/sdd_amd.json")
    if not p.exists():
        return "(not generated yet: run benchmarks/train_speed.py)"
    r = json.loads(p.read_text())
    med = r["median_samples_per_second"]
    bs = {k: v.get("batch_size") for k, v in r["runs"]["new"][0].items()}
    rows = ["| stage (SDD) | earlier trainer (samples/s) | this code (samples/s) | speed-up | "
            "3x the earlier trainer (samples/s) |",
            "|---|---:|---:|---:|---:|"]
    for k in ("ae", "addr_warm", "addr", "gan"):
        if k in med["old"] and k in med["new"]:
            rows.append(f"| {k} (batch {bs.get(k)}; earlier 256) | {med['old'][k]:.0f} | {med['new'][k]:.0f} | "
                        f"{r['speedup'][k]:.2f}x | {3 * med['old'][k]:.0f} |")
    if "frozen_features" in med["new"]:
        rows.append(f"| queries + candidates of the frozen encoders, once per stage | - | "
                    f"{med['new']['frozen_features']:.0f} | | |")
    return "\n".join(rows)


def recurrent_table():
    """Forward + backward ms of one GRU at the training shapes in six formulations, and the
    generator's GRU as flax's nn.RNN over the broadcast input and with its input projections
    computed once (benchmarks/profile_recurrent.py -> results/profile/recurrent.json)."""
    p = Path("results/profile/recurrent.json")
    if not p.exists():
        return "(not generated yet: run benchmarks/profile_recurrent.py)"
    r = json.loads(p.read_text())
    v = r["gru_variants_ms"]
    forms = list(next(iter(v.values())))
    rows = ["| GRU (rows x steps, input -> hidden), forward + backward (ms) | " + " | ".join(f.replace("_", " ") for f in forms) + " |",
            "|---|" + "---:|" * len(forms)]
    for name, row in v.items():
        what, shape, width = name.rsplit("_", 2)              # node_encoder, 2304x8, 16to32
        label = f"{what.replace('_', ' ')} [{shape.replace('x', ' x ')}], {width.replace('to', ' -> ')}"
        rows.append(f"| {label} | " + " | ".join(f"{row[f]:.1f}" for f in forms) + " |")
    g = r["generator_ms"]
    rows += ["", "| generator GRU (ms) | nn.RNN over the broadcast input | gru_constant_input (used) | same floats |",
             "|---|---:|---:|---|"]
    for name, row in g.items():
        rows.append(f"| {name.replace('_', ' ')} | {row['nn_rnn_broadcast']:.1f} | {row['gru_constant_input']:.1f} | {row['same_floats']} |")
    st = r["gan_step_ms"]
    rows += ["", "| cGAN step piece, batch 256 | ms |", "|---|---:|"]
    rows += [f"| {k.replace('_', ' ')} | {val:.1f} |" for k, val in st.items()]
    return "\n".join(rows)


def schedule_table():
    """Short against long schedule per trained dataset: epochs run (configured), best validation
    score and wall time per stage, from the exported models' metadata copied to
    results/train_logs/<d>_{short,long}_meta.json and the long run's <d>_long_metrics.jsonl."""
    rows = ["| dataset | stage | short: epochs, best val, wall s (s/epoch) | long: epochs run / configured (best), best val, wall s (s/epoch) |",
            "|---|---|---|---|"]
    found = False
    for d in DATASETS:
        ps, pl = Path(f"results/train_logs/{d}_short_meta.json"), Path(f"results/train_logs/{d}_long_meta.json")
        if not (ps.exists() and pl.exists()):
            continue
        found = True
        ms, ml = json.loads(ps.read_text()), json.loads(pl.read_text())
        recs = _jsonl(f"results/train_logs/{d}_long_metrics.jsonl")
        for st in ("ae", "addr_warm", "addr", "gan"):
            es = ms["config"]["train"][f"{st}_epochs"]
            el = ml["config"]["train"][f"{st}_epochs"]
            run = max([r["epoch"] for r in recs if r.get("stage") == st] or [0])
            be = ml.get("best_epoch", {}).get(st)
            bs, bl = ms["best"].get(st), ml["best"].get(st)
            ws, wl = ms["seconds"].get(st, 0.0), ml["seconds"].get(st, 0.0)
            cell_s = f"{es}, {bs:.3f}, {ws:.0f} ({ws / max(es, 1):.1f})" if bs is not None else f"{es}, -, {ws:.0f} ({ws / max(es, 1):.1f})"
            cell_l = (f"{run} / {el}" + (f" (best {be})" if be else "") +
                      (f", {bl:.3f}" if bl is not None else ", -") + f", {wl:.0f} ({wl / max(run, 1):.1f})")
            rows.append(f"| {d} | {st} | {cell_s} | {cell_l} |")
        rows.append(f"| {d} | all | {sum(ms['seconds'].values()) / 60:.1f} min | {sum(ml['seconds'].values()) / 60:.1f} min |")
        vs = {k: Path(f"results/schedule/{d}_val_{k}.json") for k in ("short", "short_int8", "long", "long_int8")}
        vals = {k: json.loads(p.read_text()) for k, p in vs.items() if p.exists()}
        cell = lambda r: (f"{r['minADE_20']:.3f} / {r['minFDE_20']:.3f} / {r['ADE_at_minFDE_20']:.3f}"
                          if r else "-")
        if "short" in vals and "long" in vals:
            rows.append(f"| {d} | exported model on validation, minADE / minFDE / ADE@minFDE (K = 20) | "
                        f"{cell(vals['short'])}"
                        + (f"; int8 banks: {cell(vals['short_int8'])}" if "short_int8" in vals else "")
                        + f" | {cell(vals['long'])}"
                        + (f"; int8 banks: {cell(vals['long_int8'])}" if "long_int8" in vals else "") + " |")
    return "\n".join(rows) if found else "(no long-schedule model yet)"


def bench_table():
    p = Path("results/bench_sdd.json")
    if not p.exists():
        return "(not generated yet: run make bench)"
    b = json.loads(p.read_text())
    rows = ["| measure | value | target |", "|---|---:|---|"]
    rows.append(f"| batch-1 latency, median / p90 (ms) | {b['latency_ms_batch1_median']:.1f} / {b['latency_ms_batch1_p90']:.1f} | ≤ 6.5 (median) |")
    rows.append(f"| SDD test set, K = 20 (s) | {b['testset_seconds']:.2f} | ≤ 3 |")
    rows.append(f"| agents per second | {b['agents_per_second']:.0f} | |")
    comp = b["compile_seconds"]
    if isinstance(comp, dict):
        comp = max(comp.values())
    rows.append(f"| compilation, slowest function (s) | {comp:.1f} | ≤ 60 |")
    for name, v in (b.get("stages") or {}).items():
        ms = v.get("ms_per_batch") if isinstance(v, dict) else v
        bs = v.get("batch_size", "") if isinstance(v, dict) else ""
        if isinstance(ms, (int, float)):
            rows.append(f"| stage {name} (ms per batch of {bs}) | {ms:.1f} | |")
    for name, v in (b.get("train_samples_per_second") or {}).items():
        rows.append(f"| training {name} (samples/s) | {v:.0f} | |")
    for r in b.get("retrieval", []):
        rows.append(f"| retrieval, bank {r['bank']:.0e}, 4096 queries (s / peak MB) | {r['seconds']:.2f} / {r['peak_mb']:.0f} | ≤ 2048 MB at 1e6 |")
    rows.append(f"| FLOPs per agent / peak FLOP/s | {b['flops_per_agent']:.3g} / {b['peak_flops']:.3g} | |")
    return "\n".join(rows)


def headline_table():
    """The README's one table: the shipped models (results/models/, mean ± sample std over
    their evaluation keys) beside the DPIU and MemoNet papers and constant velocity
    (results/baselines/); test splits."""
    recs, cv = load("models/*.json"), load("baselines/cv_*.json")
    rows = ["| dataset | units | test agents | dpiu-jax, shipped model | DPIU paper | MemoNet paper "
            "| constant velocity, K = 1 | training, 2 CPU cores (min) |",
            "|---|---|---:|---|---|---|---|---:|"]
    pair = lambda af: f"{af[0]:.2f} / {af[1]:.2f}"
    fmt = headline_cell
    for d in DATASETS:
        r, c = recs.get(d), cv.get(d)
        n = r["n"] if r else (c["n"] if c else "")
        units = (r or c or {}).get("units", "")
        cvc = f"{c['minADE_1']:.3f} / {c['minFDE_1']:.3f}" if c else "-"
        tmin = sum((r or {}).get("trained_seconds", {}).values()) / 60   # the model's metadata
        rows.append(f"| {d} | {units} | {n} | {fmt(r) if r else 'not evaluated yet'} | {pair(PAPER[d])} | "
                    f"{pair(MEMONET[d]) if d in MEMONET else '-'} | {cvc} | {f'{tmin:.0f}' if tmin else '-'} |")
    if all(d in recs for d in ETH):
        avg = eth_average_cell(recs)
        cva = (f"{sum(cv[d]['minADE_1'] for d in ETH) / 5:.3f} / {sum(cv[d]['minFDE_1'] for d in ETH) / 5:.3f}"
               if all(d in cv for d in ETH) else "-")
        rows.append(f"| ETH-UCY average | m | | {avg} | 0.18 / 0.32 | 0.21 / 0.35 | {cva} | |")
    return "\n".join(rows)


def reproduce_table():
    """Shipped models beside their from-scratch reproductions (scripts/reproduce.sh:
    results/reproduce/<run>_{val,test}.json, shipped_<d>_{val,test}.json, <run>_train.log's
    wall time), validation and test, K = 20, mean ± std over the evaluation keys."""
    P = Path("results/reproduce")
    rows = ["| dataset | model | validation ADE / FDE | test ADE / FDE | training (min, 2 cores) |",
            "|---|---|---|---|---:|"]
    rd = lambda p: json.loads(p.read_text()) if p.exists() else None   # noqa: E731
    for d in DATASETS:
        runs = sorted(p.name[:-len("_test.json")] for p in P.glob("*_test.json")
                      if not p.name.startswith("shipped_")
                      and (rd(p) or {}).get("dataset") == d)
        if not runs:
            continue
        ship = [rd(P / f"shipped_{d}_{s}.json") for s in ("val", "test")]
        now = rd(Path("results/models") / f"{d}.json") or {}
        # a reproduction that replaced the shipped model: its test record is today's
        is_now = lambda r: r is not None and r.get("minFDE_20_per_key") == now.get("minFDE_20_per_key")  # noqa: E731
        replaced = any(is_now(rd(P / f"{run}_test.json")) for run in runs)
        rows.append(f"| {d} | {'previously shipped' if replaced else 'shipped'} | "
                    + " | ".join(headline_cell(r) if r else "-" for r in ship)
                    + f" | {sum((ship[1] or {}).get('trained_seconds', {}).values()) / 60:.0f} |")
        for run in runs:
            got = [rd(P / f"{run}_{s}.json") for s in ("val", "test")]
            log = P / f"{run}_train.log"
            wall = re.findall(r"\[wall\] \S+ trained in (\d+) s", log.read_text()) if log.exists() else []
            mins = f"{sum(int(w) for w in wall) / 60:.0f}" if wall else "-"
            tag = "from scratch, shipped now" if is_now(got[1]) else "from scratch"
            rows.append(f"| | `{run}` ({tag}) | " + " | ".join(headline_cell(r) if r else "-" for r in got)
                        + f" | {mins} |")
    return "\n".join(rows) if len(rows) > 2 else "(not generated yet: bash scripts/reproduce.sh DATA sdd ...)"


def _bench(path):
    p = Path(path)
    return json.loads(p.read_text()) if p.exists() else None


def _slowest(comp):
    return max(comp.values()) if isinstance(comp, dict) else comp


def perf_table():
    """The README's performance headline from results/bench_sdd.json (make bench);
    docs/performance.md has the full table."""
    b = _bench("results/bench_sdd.json")
    if b is None:
        return "(not generated yet: run make bench)"
    fc = b.get("first_call_seconds") or {}
    first = "{:.1f} / {:.1f}".format(fc["cold"], fc["warm"]) if fc else "-"
    rows = [f"| {b['dataset'].upper()} {b['split']} split, K = {b['k']}, `{b['checkpoint']}` | value |",
            "|---|---:|",
            "| batch-1 latency, median / p90 (ms) | {:.1f} / {:.1f} |".format(
                b["latency_ms_batch1_median"], b["latency_ms_batch1_p90"]),
            f"| whole test set, {b['agents']} agents in batches of {b['eval_batch_size']} (s) | {b['testset_seconds']:.2f} |",
            f"| agents per second | {b['agents_per_second']:.0f} |",
            f"| first prediction from a fresh process, cold / warm compilation cache (s) | {first} |",
            f"| compilation, slowest function (s) | {_slowest(b['compile_seconds']):.1f} |"]
    lat = b.get("predictor_latency_ms")
    if lat:
        rows.append("| `Predictor.predict` latency by scene size, N: ms | " +
                    ", ".join(f"{n}: {v:.0f}" for n, v in lat.items()) + " |")
        if "64" in lat and "80" in lat:
            rows.append(f"| latency at N = 80 / at N = 64 | {lat['80'] / lat['64']:.2f} |")
    for path, what in (("results/bench_compare.json", "the same model"),
                       ("results/bench_compare_shipped.json", "each with its own shipped model")):
        c = _bench(path)
        if c:
            o, n = c["median"]["old"], c["median"]["new"]
            rows.append(f"| `make bench OLD=DIR`, older code then this, back to back, {what}: test "
                        f"set (s), batch-1 (ms) | {o['testset_seconds']:.2f} -> {n['testset_seconds']:.2f} "
                        f"({c['speedup_testset']:.2f}x), {o['batch1_ms']:.1f} -> {n['batch1_ms']:.1f} |")
    m = b.get("machine") or {}
    if m:
        rows.append(f"| machine | {m.get('cpu', '?')}, {m.get('usable_cores', m.get('cores', '?'))} cores, "
                    f"{m.get('backend', '?')}, jax {m.get('jax', '?')}, Python {m.get('python', '?')} |")
    return "\n".join(rows)


def profile_table():
    """Per-piece times of the pipeline (benchmarks/profile.py -> results/profile/sdd.json)."""
    now = _bench("results/profile/sdd.json")
    if now is None:
        return "(not generated yet: run benchmarks/profile.py)"
    rows = ["| piece (SDD, `checkpoints/sdd`) | batch 512 (ms) | batch 1 (ms) |",
            "|---|---:|---:|"]
    n = now["ms"]
    cell = lambda b, name: f"{n[f'batch_{b}'][name]:.2f}" if name in n.get(f"batch_{b}", {}) else "-"
    for name in n["batch_512"]:
        rows.append(f"| {name} | {cell(512, name)} | {cell(1, name)} |")
    return "\n".join(rows)


def _side_by_side(other_dir, other_label, missing, label="shipped, results/models/"):
    """The headline metrics of results/<other_dir>/ beside the shipped models' under the same
    keys (`shipped`) and the change."""
    other = load(f"{other_dir}/*.json")
    base = shipped_like(other)
    if not other:
        return f"(not generated yet: {missing})"
    rows = [f"| dataset | {label}, ADE / FDE | {other_label}, ADE / FDE | change ADE / FDE |",
            "|---|---|---|---|"]
    for d in DATASETS:
        if d in base and d in other:
            a, b = headline(base[d]), headline(other[d])
            rows.append(f"| {d} | {a[0]:.3f} / {a[1]:.3f} | {b[0]:.3f} / {b[1]:.3f} | "
                        f"{100 * (b[0] / a[0] - 1):+.2f} % / {100 * (b[1] / a[1] - 1):+.2f} % |")
    return "\n".join(rows)


def py312_table():
    """The headline metrics under the newer stack (results/models_py312/, Python 3.12 with
    requirements/py312.txt) beside the shipped ones (results/models/, Python 3.11)."""
    return _side_by_side("models_py312", "Python 3.12 stack", "run scripts/evaluate_py312.sh",
                         "Python 3.11 stack")


def zoo_table():
    """The shipped models as `python -m dpiu_jax.models list` names them (the package's
    manifest, dpiu_jax/models.json; mean ± sample std over the evaluation keys where it has
    them), without the cache column."""
    zoo = json.loads(Path("dpiu_jax/models.json").read_text())
    from dpiu_jax.models import score
    rows = ["| name | dataset | units | ADE / FDE protocol | test ADE / FDE | size (MiB) |",
            "|---|---|---|---|---|---:|"]
    for name, e in zoo.items():
        rows.append(f"| `{name}` | {e['dataset']} | {e['units']} | {e['protocol']} | "
                    f"{score(e)} | {e['bytes'] / 2**20:.1f} |")
    return "\n".join(rows)


def calibration_table():
    """Does the inclination say where the truth lies? Per dataset, the validation and test
    splits (results/calibration/<d>_val.json, results/models/<d>.json, both written by
    evaluate.py): the true endpoint's NLL under the candidates weighted by p and uniformly
    (one kernel width, fitted on validation), and the two oracles; on validation also
    minFDE_20 with the inclination off (results/calibration/<d>_val_uniform.json)."""
    val = load("calibration/*_val.json")
    test = {d: shipped(d, like=val.get(d)) for d in DATASETS}
    test = {d: r for d, r in test.items() if r is not None}
    uniform = load("calibration/*_val_uniform.json")
    if not any("nll_inclination" in r for r in test.values()):
        return "(not generated yet: bash scripts/calibration.sh)"
    rows = ["| dataset | split | candidates | NLL, inclination p (nats) | NLL, uniform (nats) | p − uniform | "
            "kernel width | truth to nearest candidate | truth to nearest of the 20 intentions "
            "| the same, uniform weights |",
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for d in DATASETS:
        for split, r in (("val", val.get(d)), ("test", test.get(d))):
            if r is None or "nll_inclination" not in r:
                continue
            u = uniform.get(d) if split == "val" else None
            off = (f"{u['minFDE_20']:.3f} ({100 * (u['minFDE_20'] / r['minFDE_20'] - 1):+.1f} %)"
                   if u else "")
            rows.append(f"| {d} | {split} | {r['candidates']:.0f} | {r['nll_inclination']:.4f} | "
                        f"{r['nll_uniform']:.4f} | {r['nll_inclination'] - r['nll_uniform']:+.4f} | "
                        f"{r['nll_bandwidth']:.3g} {r['units']} | {r['oracle_candidates']:.3f} | "
                        f"{r['oracle_intentions_20']:.3f} | {off} |")
    return "\n".join(rows)


def compact_table():
    """Checkpoint size and test metrics of compact bank formats (experiments/compact_banks.py)."""
    recs = load("compact/*.json")
    if not recs:
        return "(not generated yet: run experiments/compact_banks.py)"
    rows = ["| dataset | bank rows | as stored (MB) | float16, valid rows only (MB) | int8 + row scale (MB) | int8: change of ADE / FDE (headline protocol) |",
            "|---|---:|---:|---:|---:|---|"]
    for d in DATASETS:
        if d not in recs:
            continue
        r = recs[d]
        sz = r["sizes_mb"]
        ade = "ADE_at_minFDE_20" if d == "sdd" else "minADE_20"
        ch = r["relative_change"]
        rows.append(f"| {d} | {sum(r['bank_rows'])} | {sz['today_mb']:.1f} | {sz['float16_valid_rows_mb']:.1f} | "
                    f"{sz['int8_valid_rows_mb']:.1f} | {100 * ch[ade]:+.2f} % / {100 * ch['minFDE_20']:+.2f} % |")
    return "\n".join(rows)


def compact_fidelity_table():
    """int8 banks against last-bit changes, relative metric changes on validation (and on test
    where measured), from experiments/compact_fidelity.py -> results/compact_fidelity/."""
    val, test = load("compact_fidelity/[!t]*.json"), load("compact_fidelity/test_*.json")
    if not val:
        return "(not generated yet: run experiments/compact_fidelity.py)"
    rows = ["| dataset | split (agents) | int8 keys | int8 values | int8 keys and values | last-bit change of the values, 4 seeds (range) |",
            "|---|---|---|---|---|---|"]
    for d in DATASETS:
        for r in (val.get(d), test.get(d)):
            if r is None:
                continue
            ade = "ADE_at_minFDE_20" if d == "sdd" else "minADE_20"
            v = r["variants"]
            cell = lambda x: f"{100 * x[ade]:+.2f} % / {100 * x['minFDE_20']:+.2f} %"
            lb = [x for n, x in v.items() if n.startswith("last_bit")]
            rng = lambda m: f"{100 * min(x[m] for x in lb):+.2f} to {100 * max(x[m] for x in lb):+.2f} %"
            rows.append(f"| {d} | {r['split']} ({r['agents']}) | {cell(v['int8_keys'])} | {cell(v['int8_values'])} | "
                        f"{cell(v['int8_both'])} | {rng(ade)} / {rng('minFDE_20')} |")
    return "\n".join(rows)


def choice_table():
    """The shipped model of each retrained dataset, chosen on validation over several
    evaluation keys (experiments/choose_model.py -> results/schedule/<d>_choice.json)."""
    rows = ["| dataset (val agents) | candidate | checkpoint, inference overrides | MB | minADE_20 | minFDE_20 | ADE@minFDE_20 | |",
            "|---|---|---|---:|---|---|---|---|"]
    found = False
    for d in DATASETS:
        p = Path(f"results/schedule/{d}_choice.json")
        if not p.exists():
            continue
        found = True
        r = json.loads(p.read_text())
        for name, c in r["candidates"].items():
            cell = lambda m: f"{c['mean'][m]:.3f} ± {c['std'][m]:.3f}"
            ov = ", ".join(f"{k}={v}" for k, v in c["overrides"].items())
            mark = "**chosen**" if name == r["choice"] else ("shipped before" if name == r["shipped"] else "")
            mb = f"{c['mb']:.1f}" if "mb" in c else "-"
            rows.append(f"| {d} ({r['agents']}) | {name} | `{c['checkpoint']}`{', ' + ov if ov else ''} | {mb} | "
                        f"{cell('minADE_20')} | {cell('minFDE_20')} | {cell('ADE_at_minFDE_20')} | {mark} |")
    if not found:
        return "(not generated yet: run experiments/choose_model.py)"
    return "\n".join(rows)


def restarts_table():
    """SDD validation under fewer k-means restarts / Lloyd iterations / prefiltered candidates:
    mean ± std over the evaluation keys of results/selection/sdd_restarts*.jsonl and
    sdd_prefilter.jsonl (experiments/selection_study.py --eval-seeds), the change of the mean
    minFDE_20 against the checkpoint's settings then (8 restarts of 10 iterations) on the same
    keys."""
    runs = [r for f in sorted(Path("results/selection").glob("sdd_restarts*.jsonl"))
            + [Path("results/selection/sdd_prefilter.jsonl")] for r in _jsonl(f) if "eval_seed" in r]
    if not runs:
        return "(not generated yet: run experiments/selection_study.py --eval-seeds)"
    return _keys_table(runs, "eq. 15-16 (SDD validation, K = 20)", lambda ov: (
        f"{ov.get('intent.selection_restarts', 8)} restarts x "
        f"{ov.get('intent.kmeans_iters', 10)} iterations"
        + (f", prefilter {tuple(ov['intent.prefilter'])}" if "intent.prefilter" in ov else "")))


def fewer_table():
    """SDD validation with fewer decoded coarse intentions (A6's keep_frac, L^r, the prefilter,
    and with them the restarts): mean ± std over the evaluation keys of
    results/selection/sdd_fewer*.jsonl, the change against the shipped settings on the same keys."""
    runs = {(json.dumps(r["overrides"], sort_keys=True), r["eval_seed"]): r
            for f in sorted(Path("results/selection").glob("sdd_fewer*.jsonl"))
            for r in _jsonl(f) if "eval_seed" in r}       # the shipped rows recur in each file
    runs = list(runs.values())
    if not runs:
        return "(not generated yet: run experiments/selection_study.py --eval-seeds)"

    def name(ov):
        if not ov:
            return "L 120/180/240, prefilter 200/225/300, keep 0.8, 2 restarts x 6 (before)"
        parts = []
        if "intent.num_retrieved" in ov:
            parts.append("L " + "/".join(map(str, ov["intent.num_retrieved"])) + ", prefilter "
                         + "/".join(map(str, ov["intent.prefilter"])))
        if "intent.keep_frac" in ov:
            parts.append(f"keep {ov['intent.keep_frac']}")
        if "intent.selection_restarts" in ov:
            parts.append(f"{ov['intent.selection_restarts']} restarts x "
                         f"{ov.get('intent.kmeans_iters', 6)}")
        return ", ".join(parts)
    return _keys_table(runs, "decoded coarse intentions (SDD validation, K = 20)", name,
                       decoded=True)


def parts_table():
    """The chain's parts on validation with the shipped weights (a spatial merge radius for
    eq. 12, dropout by inclination), results/selection/<d>_parts.jsonl: mean over the
    evaluation keys, the change against the shipped settings on the same keys."""
    files = sorted(Path("results/selection").glob("*_parts.jsonl"))
    if not files:
        return "(not generated yet: run experiments/selection_study.py --variants 0 26 27 28 29 30)"

    def name(ov):
        if not ov:
            return "shipped"
        return ", ".join(f"{k.split('.')[1]} {v}" for k, v in ov.items())
    out = []
    for f in files:
        runs = [r for r in _jsonl(f) if "eval_seed" in r]
        d = runs[0]["dataset"]
        table = _keys_table(runs, "dataset, setting (validation, K = 20)",
                            lambda ov, d=d: f"{d}, {name(ov)}")
        out.append(table if not out else "\n".join(table.splitlines()[2:]))
    return "\n".join(out)


@functools.lru_cache(maxsize=None)
def _before_after():
    """{dataset: {side: {name: record}}}: "before" from results/before_after/before_<d>_<name>.json
    (scripts/before_after.sh), "after" from the shipped models' own raw output (the validation
    calibration, the test split at K = 20, 14, 8, 2 where Table IV's run exists, else K = 20,
    Table VI's switches)."""
    runs = {}
    for f in sorted(Path("results/before_after").glob("before_*.json")):
        d, name = f.stem[len("before_"):].split("_", 1)
        runs.setdefault(d, {}).setdefault("before", {})[name] = json.loads(f.read_text())
    for d, sides in runs.items():
        after = {}
        like = next(iter(sides["before"].values()))
        for name, path in (("val", f"results/calibration/{d}_val.json"),
                           ("whole", "shipped"),   # Table VI's full row
                           ("test", f"results/paper/{d}_k.json"), ("test", "shipped"),
                           *((p, f"results/paper/ablation_{p}_{d}.json")
                             for p in ("no_inclination", "no_dropout", "no_multiscale"))):
            if name in after:
                continue
            if path == "shipped":      # the shipped model's test record under the before runs' keys
                r = shipped(d, like)
                if r is not None:
                    after[name] = r
            elif Path(path).exists():
                after[name] = json.loads(Path(path).read_text())
        sides["after"] = after
    order = ["eth", "hotel", "univ", "zara1", "zara2", "sdd", "apolloscape"]
    return {d: runs[d] for d in sorted(runs, key=lambda x: order.index(x) if x in order else 99)}


def before_after_val_table():
    """Validation, before the chain work and today (scripts/before_after.sh): the endpoint NLL
    under p and under uniform weights (one fitted width per run), the oracle gap, minFDE_20."""
    runs = _before_after()
    if not runs:
        return "(not generated yet: run scripts/before_after.sh)"
    rows = ["| dataset | models | candidates | NLL p / uniform (nats) | p − uniform | truth to nearest "
            "candidate / of the 20 | minFDE_20 |", "|---|---|---:|---:|---:|---:|---:|"]
    for d, sides in runs.items():
        for side in ("before", "after"):
            r = sides.get(side, {}).get("val")
            if r and "nll_inclination" in r:
                rows.append(f"| {d} | {side} | {r['candidates']:.0f} | {r['nll_inclination']:.3f} / "
                            f"{r['nll_uniform']:.3f} | {r['nll_inclination'] - r['nll_uniform']:+.3f} | "
                            f"{r['oracle_candidates']:.3f} / {r['oracle_intentions_20']:.3f} | "
                            f"{r['minFDE_20']:.3f} |")
    return "\n".join(rows)


def before_after_k_table():
    """Test, before and today (scripts/before_after.sh): ADE / FDE at K = 20, 14, 8, 2 (ADE of
    the FDE-best on SDD, minADE elsewhere)."""
    runs = _before_after()
    if not runs:
        return "(not generated yet: run scripts/before_after.sh)"
    rows = ["| dataset | models | K = 20 | K = 14 | K = 8 | K = 2 | FDE_20 change |",
            "|---|---|---:|---:|---:|---:|---:|"]
    for d, sides in runs.items():
        base = sides.get("before", {}).get("test")
        for side in ("before", "after"):
            r = sides.get(side, {}).get("test")
            if not r:
                continue
            cells = " | ".join("{:.3f} / {:.3f}".format(*headline(r, k)) if f"minFDE_{k}" in r else ""
                               for k in (20, 14, 8, 2))
            ch = (f"{100 * (r['minFDE_20'] / base['minFDE_20'] - 1):+.1f} %"
                  if base and side == "after" else "")
            rows.append(f"| {d} | {side} | {cells} | {ch} |")
    return "\n".join(rows)


def before_after_ablation_table():
    """Table VI's inference switches on test, before and today (scripts/before_after.sh): the
    change of minFDE_20 with each part switched off, against the same models whole."""
    runs = _before_after()
    if not runs:
        return "(not generated yet: run scripts/before_after.sh)"
    parts = ("no_inclination", "no_dropout", "no_multiscale")
    rows = ["| dataset | models | minFDE_20, whole | without inclination | without dropout | "
            "without multiscale |", "|---|---|---:|---:|---:|---:|"]
    for d, sides in runs.items():
        for side in ("before", "after"):
            rs = sides.get(side, {})
            if "test" not in rs:
                continue
            full = rs.get("whole", rs["test"])["minFDE_20"]
            cells = " | ".join(f"{100 * (rs[p]['minFDE_20'] / full - 1):+.1f} %" if p in rs else ""
                               for p in parts)
            rows.append(f"| {d} | {side} | {full:.3f} | {cells} |")
    return "\n".join(rows)


def p_uniform_table():
    """Each eq. 15-16 selection with the inclination p and with uniform weights on the same
    evaluation keys (experiments/selection_study.py --also-uniform),
    results/selection/<d>[_<model>]_pu.jsonl (<model>: the experiments/train_chain.sh variant
    the file's checkpoint was made by): mean ± std of minFDE_20 over the keys and p's change
    against uniform (negative: p helps)."""
    files = sorted(Path("results/selection").glob("*_pu.jsonl"))
    if not files:
        return "(not generated yet: run experiments/selection_study.py --also-uniform)"
    sd = lambda x: statistics.stdev(x) if len(x) > 1 else 0.0
    rows = ["| dataset, selection (validation, K = 20) | keys | minFDE_20, inclination p | "
            "minFDE_20, uniform | p against uniform |", "|---|---:|---:|---:|---:|"]
    for f in files:
        groups, runs = {}, _jsonl(f)
        made_by = f.name[:-len("_pu.jsonl")].partition("_")[2]
        for r in runs:
            if "eval_seed" not in r:
                continue
            ov = dict(r["overrides"])
            on = ov.pop("intent.use_inclination", True)
            groups.setdefault(json.dumps(ov, sort_keys=True), {})[(r["eval_seed"], on)] = r["minFDE_20"]
        for key, g in groups.items():
            seeds = sorted({s for s, _ in g if (s, True) in g and (s, False) in g})
            p, u = [g[(s, True)] for s in seeds], [g[(s, False)] for s in seeds]
            ov = json.loads(key)
            name = ", ".join(f"{k.split('.')[1]} {v}" for k, v in ov.items()) or "k-means"
            model_name = f" {made_by}" if made_by else ""
            rows.append(f"| {runs[0]['dataset']}{model_name}, {name} | {len(seeds)} | "
                        f"{statistics.mean(p):.3f} ± {sd(p):.3f} | {statistics.mean(u):.3f} ± {sd(u):.3f} | "
                        f"{100 * (statistics.mean(p) / statistics.mean(u) - 1):+.2f} % |")
    return "\n".join(rows)


def _keys_table(runs, title, name, decoded=False):
    """Rows of one experiment over several evaluation keys: mean ± std of minADE_20 / minFDE_20
    per override set, the change of the mean minFDE_20 against the no-override runs on the same
    keys; `decoded` adds the coarse intentions decoded per agent (SDD's L^r x keep_frac)."""
    groups = {}
    for r in runs:
        groups.setdefault(json.dumps(r["overrides"], sort_keys=True), []).append(r)
    base = {r["eval_seed"]: r["minFDE_20"] for r in groups.get("{}", [])}
    extra = " decoded per agent |" if decoded else ""
    rows = [f"| {title} |{extra} keys | minADE_20 | minFDE_20 | change |",
            "|---|" + ("---:|" if decoded else "") + "---:|---:|---:|---:|"]
    for key, rs in groups.items():
        ov = json.loads(key)
        cells = ""
        if decoded:
            keep = ov.get("intent.keep_frac", 0.8)
            n = sum(int(keep * x) for x in ov.get("intent.num_retrieved", (120, 180, 240)))
            cells = f" {n} |"
        a = [r["minADE_20"] for r in rs]
        f = [r["minFDE_20"] for r in rs]
        sd = lambda x: statistics.stdev(x) if len(x) > 1 else 0.0
        rows.append(f"| {name(ov)} |{cells} {len(rs)} | {statistics.mean(a):.3f} ± {sd(a):.3f} | "
                    f"{statistics.mean(f):.3f} ± {sd(f):.3f} | "
                    f"{100 * (statistics.mean(f) / statistics.mean(base[r['eval_seed']] for r in rs) - 1):+.2f} % |")
    return "\n".join(rows)


def _on_off_table(name: str, on_label: str, ks=(8, 2)):
    """Validation at K < 20 with one setting on and off, mean over the evaluation keys of
    results/selection/<name>/<d>_<on|off>_<key>.json (experiments/rank_switch.sh)."""
    root = Path("results/selection") / name
    files = sorted(root.glob("*_off_*.json")) if root.exists() else []
    if not files:
        return f"(not generated yet: run experiments/{name}.sh)"
    rows = [f"| dataset (validation) | keys | K | ranked by probability ADE / FDE | {on_label} ADE / FDE | FDE change |",
            "|---|---:|---:|---:|---:|---:|"]
    for d in sorted({f.name.split("_off_")[0] for f in files}):
        pairs = [(json.loads(f.read_text()), json.loads(on.read_text()))
                 for f in sorted(root.glob(f"{d}_off_*.json"))
                 for on in [root / f.name.replace("_off_", "_on_")] if on.exists()]
        if not pairs:
            continue
        for k in ks:
            if f"minFDE_{k}" not in pairs[0][0]:
                continue
            off = [headline(a, k) for a, _ in pairs]
            on = [headline(b, k) for _, b in pairs]
            mo = [statistics.mean(x[i] for x in off) for i in (0, 1)]
            mn = [statistics.mean(x[i] for x in on) for i in (0, 1)]
            rows.append(f"| {d} | {len(pairs)} | {k} | {mo[0]:.3f} / {mo[1]:.3f} | "
                        f"{mn[0]:.3f} / {mn[1]:.3f} | {100 * (mn[1] / mo[1] - 1):+.1f} % |")
    return "\n".join(rows)


def soft_argmax_first_table():
    """Eq. 14's point ranked first or by its probability (experiments/soft_argmax_first.sh)."""
    return _on_off_table("soft_argmax_first", "soft-argmax first")


def cover_rank_table():
    """The K intentions chosen for coverage or by probability (experiments/cover_rank.sh)."""
    return _on_off_table("cover_rank", "chosen for coverage", ks=(14, 8, 2, 1))


def _chain_epoch(log: Path):
    """The epoch a chain- or joint-stage training log kept (the best validation score, whatever
    `train.chain_select` made it; 0 = the start)."""
    if not log.exists():
        return None
    scores = {}
    for line in log.read_text().splitlines():
        m = re.match(r"\[(?:chain|joint)\] epoch (\d+)(?:/\d+)?\s", line)
        # val_score where the line has it (older logs' epoch 0 lines have minFDE only)
        v = re.search(r"val_score=([0-9.]+)", line) or re.search(r"val_intent_minFDE=([0-9.]+)", line)
        if m and v:
            scores[int(m.group(1))] = float(v.group(1))
    return min(scores, key=lambda e: (scores[e], e)) if scores else None


def chain_table():
    """The chain stage on validation (experiments/train_chain.sh): per dataset the shipped model
    and each fine-tuned variant (with the epoch its training log kept,
    results/chain/<d>_<variant>_train.log), results/chain/<d>_<variant>_val.json: minADE / minFDE at
    K = 20, 8, 2, the endpoint NLL under the inclination and under uniform weights (each
    file's own fitted width) and the oracle gap (the nearest of all candidates against the
    nearest of the 20)."""
    files = sorted(Path("results/chain").glob("*_val.json")) if Path("results/chain").exists() else []
    if not files:
        return "(not generated yet: run experiments/train_chain.sh)"
    rows = ["| dataset, model (validation) | K = 20 ADE / FDE | FDE change | K = 8 FDE | K = 2 FDE "
            "| K = 1 FDE | NLL p / uniform (nats) | p's gain | nearest candidate / of 20 |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    runs = {}
    for f in files:
        d, variant = f.name[:-len("_val.json")].split("_", 1)
        runs.setdefault(d, {})[variant] = json.loads(f.read_text())
    for d, vs in sorted(runs.items()):
        base = vs.get("shipped")
        for v in ["shipped"] + sorted(x for x in vs if x != "shipped"):
            if v not in vs:
                continue
            r = vs[v]
            ch = (f"{100 * (r['minFDE_20'] / base['minFDE_20'] - 1):+.1f} %"
                  if base and v != "shipped" and "minFDE_20" in r else "")
            nll = (f"{r['nll_inclination']:.3f} / {r['nll_uniform']:.3f} | "
                   f"{r['nll_uniform'] - r['nll_inclination']:+.3f}" if "nll_inclination" in r else " | ")
            oracle = (f"{r['oracle_candidates']:.3f} / {r['oracle_intentions_20']:.3f}"
                      if "oracle_candidates" in r else "")
            kept = _chain_epoch(Path(f"results/chain/{d}_{v.split('-')[0]}_train.log"))
            label = f"{d}, {v}" + (f" (epoch {kept})" if kept is not None else "")
            k1 = f"{r['minFDE_1']:.3f}" if "minFDE_1" in r else ""
            k20 = (f"{r['minADE_20']:.3f} / {r['minFDE_20']:.3f}" if "minFDE_20" in r else "")
            ch = ch if "minFDE_20" in r else ""
            few = " | ".join(f"{r['minFDE_%d' % k]:.3f}" if f"minFDE_{k}" in r else "" for k in (8, 2))
            rows.append(f"| {label} | {k20} | {ch} | {few} | {k1} | {nll} | {oracle} |")
    return "\n".join(rows)


TABLES = {"reproduce": reproduce_table, "cv": cv_table, "models": model_table, "k": k_table, "k_all": k_all_table, "ablation": ablation_table,
          "ablation_retrained": ablation_retrained_table,
          "seeds": seeds_table, "train_seeds": train_seeds_table, "tried": tried_table,
          "bench": bench_table, "bank": bank_table, "selection": selection_table,
          "train_speed": train_speed_table, "recurrent": recurrent_table, "schedule": schedule_table,
          "tune": tune_table, "headline": headline_table, "perf": perf_table,
          "profile": profile_table, "py312": py312_table, "zoo": zoo_table, "calibration": calibration_table,
          "compact": compact_table,
          "compact_fidelity": compact_fidelity_table, "choice": choice_table,
          "restarts": restarts_table, "fewer": fewer_table, "parts": parts_table,
          "soft_argmax_first": soft_argmax_first_table, "cover_rank": cover_rank_table,
          "p_uniform": p_uniform_table, "before_after_val": before_after_val_table,
          "before_after_k": before_after_k_table, "before_after_ablation": before_after_ablation_table,
          "chain": chain_table, "kinematic": kinematic_table,
          "kinematic_test": kinematic_test_table}


def doc_files(readme=True):
    """The files that may hold table markers: README.md (unless not `readme`) and docs/*.md."""
    return [Path("README.md")] * readme + sorted(Path("docs").glob("*.md"))


def main():
    if "--readme" in sys.argv or "--write" in sys.argv:
        files = {p: p.read_text() for p in doc_files("--docs-only" not in sys.argv) if p.exists()}
        for name, fn in TABLES.items():
            pat = re.compile(rf"(<!-- table:{name} -->)\n.*?(<!-- /table:{name} -->)", re.S)
            holders = [p for p, text in files.items() if pat.search(text)]
            if not holders:
                if "--docs-only" not in sys.argv:
                    print(f"tables.py: no <!-- table:{name} --> block in README.md or docs/*.md",
                          file=sys.stderr)
                continue
            table = fn()
            for p in holders:
                files[p] = pat.sub(lambda m: m.group(1) + "\n" + table + "\n" + m.group(2), files[p])
        for p, text in files.items():
            if p.read_text() != text:
                p.write_text(text)
    else:
        for name, fn in TABLES.items():
            print(f"## {name}\n{fn()}\n")


if __name__ == "__main__":
    main()
