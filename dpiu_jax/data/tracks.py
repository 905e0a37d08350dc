"""Your own tracks: read a file of `frame, id, x, y` rows, resample it to a model's time step,
and cut the same windows and neighbours as the benchmark files (docs/own-data.md).

    scene = read_tracks("scene.csv", fps=25, units="m")            # the I/O edge
    samples = load_folder("test", "my_data", cfg.data, step_s=0.4, model_units="m")

Format (`parse_tracks`): comma-separated (when the first line holds a comma) or whitespace /
tab-separated text; blank lines and lines starting with '#' are skipped; CRLF is fine. A first
line without any numeric field is a header, which must name the columns `frame`, `id`, `x` and
`y` (any order, any case; `ALIASES` lists the other accepted names); without a header the
first four columns are frame, id, x, y. Every row has as many fields as the first; columns
beyond the four are ignored. frame, id, x and y must be finite numbers; frames need not be
integers nor evenly spaced; time = frame / fps.

Resampling (`resample`): per id, the rows in frame order are cut into pieces wherever two
consecutive rows lie more than one model step apart (a gap), and each piece is linearly
interpolated at the points of one time grid, `anchor + n * fps * step_s` frames (n integer),
that lie within it. Pieces with fewer grid points than a window needs are dropped and counted.
Every agent of a file shares the grid, so windows and neighbours line up in time.

Windows and neighbours: the resampled points go through the benchmark rule unchanged
(`windows.same_window_samples`: a sample is an agent complete over T consecutive grid
points; its neighbours are the other agents complete over the same points, the
`max_neighbors` nearest at the last observed step). `scene_windows` is the same rule for a
forecast: T = t_obs points ending at one frame.

Units: files hold meters ('m') or pixels ('px'); `model_scale` converts them to the model's
units (px <-> m needs the pixels per meter). Every bad input raises `DataError` with the file
and, where one line is at fault, the line; nothing is returned half-read.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dpiu_jax.data import samples as samples_lib
from dpiu_jax.data import windows
from dpiu_jax.data.errors import DataError, read_text, relative_name

COLUMNS = ("frame", "id", "x", "y")
ALIASES = {
    "frame": ("frame", "frame_id", "frameid", "frame_number", "t_frame"),
    "id": ("id", "agent", "agent_id", "track", "track_id", "trackid", "ped", "ped_id",
           "pedestrian", "pedestrian_id", "object_id", "person_id"),
    "x": ("x", "pos_x", "x_m", "x_px"),
    "y": ("y", "pos_y", "y_m", "y_px"),
}
UNITS = ("m", "px")
SUFFIXES = (".txt", ".csv")   # the files `load_folder` reads in a split folder
TOL = 1e-6                    # grid tolerance, in model steps


# ----------------------------------------------------------------------------- reading
@dataclasses.dataclass(frozen=True)
class SceneTracks:
    """The rows of one track file, as written (the file's frames and units), checked.

    Attributes:
      path: the source file (for messages); "<arrays>" for `from_arrays`.
      frame: [R] float64 frame numbers; agent: [R] float64 ids; xy: [R, 2] float64 positions.
      line: [R] int64 1-based source lines (row numbers + 1 for `from_arrays`).
      fps: frames per second (> 0). units: 'm' or 'px'. px_per_m: pixels per meter, or None.
      sha256: hex digest of the file's bytes ("" for arrays).
    Within each id the frames strictly increase in row order (`check_rows`).
    """
    path: str
    frame: np.ndarray
    agent: np.ndarray
    xy: np.ndarray
    line: np.ndarray
    fps: float
    units: str = "m"
    px_per_m: float | None = None
    sha256: str = ""

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    @property
    def ids(self) -> np.ndarray:
        """[A] the distinct ids, sorted."""
        return np.unique(self.agent)

    @classmethod
    def from_arrays(cls, frame, agent, xy, fps: float, units: str = "m",
                    px_per_m: float | None = None, path: str = "<arrays>") -> "SceneTracks":
        """Tracks from arrays ([R], [R], [R, 2]) with the checks of `read_tracks`; row r is
        reported as line r + 1."""
        check_settings(fps, units, px_per_m, path)
        frame = np.asarray(frame, np.float64).reshape(-1)
        agent = np.asarray(agent, np.float64).reshape(-1)
        xy = np.asarray(xy, np.float64)
        if xy.shape != (len(frame), 2) or agent.shape != frame.shape:
            raise DataError(f"frame [R], id [R] and xy [R, 2] do not match: {frame.shape}, "
                            f"{agent.shape}, {xy.shape}", path)
        line = np.arange(1, len(frame) + 1, dtype=np.int64)
        for name, col in (("frame", frame), ("id", agent), ("x", xy[:, 0]), ("y", xy[:, 1])):
            bad = ~np.isfinite(col)
            if bad.any():
                r = int(np.flatnonzero(bad)[0])
                raise DataError(f"column '{name}': not a finite number ({col[r]!r})", path, r + 1)
        if len(frame) == 0:
            raise DataError("no rows", path)
        check_rows(frame, agent, line, path)
        return cls(path, frame, agent, xy, line, float(fps), units, px_per_m)


def check_settings(fps, units: str, px_per_m, path) -> None:
    """Refuse a frame rate, unit or scale that cannot be used (DataError naming `path`)."""
    try:
        ok = math.isfinite(float(fps)) and float(fps) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise DataError(f"fps must be a positive number of frames per second, not {fps!r}", path)
    if units not in UNITS:
        raise DataError(f"units must be one of {', '.join(UNITS)}, not {units!r}", path)
    if px_per_m is not None and not (math.isfinite(float(px_per_m)) and float(px_per_m) > 0):
        raise DataError(f"pixels per meter must be positive, not {px_per_m!r}", path)


def check_rows(frame: np.ndarray, agent: np.ndarray, line: np.ndarray, path: str) -> None:
    """Within each id, in row order, every frame must exceed the one before: a repeated
    (frame, id) or a frame going backwards raises DataError at the earliest offending line,
    naming the line it clashes with. [R] arrays."""
    if len(frame) < 2:
        return
    order = np.argsort(agent, kind="stable")            # row order kept within an id
    a, f, ln = agent[order], frame[order], line[order]
    same = a[1:] == a[:-1]
    dup = same & (f[1:] == f[:-1])
    back = same & (f[1:] < f[:-1])
    bad = np.flatnonzero(dup | back)
    if not len(bad):
        return
    i = int(bad[np.argmin(ln[1:][bad])])                 # the earliest line at fault
    if dup[i]:
        msg = (f"duplicate of line {ln[i]}: frame {f[i + 1]:g} of id {a[i + 1]:g} appears "
               f"twice (one row per frame and id)")
    else:
        msg = (f"frame {f[i + 1]:g} of id {a[i + 1]:g} goes backwards: after frame {f[i]:g} "
               f"(line {ln[i]}); list each track's rows in increasing frame order")
    raise DataError(msg, path, int(ln[i + 1]))


def _split_fields(text_line: str, comma: bool) -> list[str]:
    if not comma:
        return text_line.split()
    if '"' in text_line:                     # quoted fields: the csv module's rules
        return [s.strip() for s in next(csv.reader([text_line]))]
    return [s.strip() for s in text_line.split(",")]


def parse_tracks(text: str, path: str, fps: float, units: str = "m",
                 px_per_m: float | None = None, sha256: str = "") -> SceneTracks:
    """`SceneTracks` of a track file's text (format: the module docstring). Pure.

    Raises DataError with `path` and the line on: a header without one of frame / id / x /
    y (or naming one twice), fewer than four columns, a row with another number of fields
    than the first, an empty, non-numeric or non-finite value, a repeated (frame, id), a
    frame going backwards within an id; with `path` alone on: no data rows, a non-positive
    fps, an unknown unit.
    """
    check_settings(fps, units, px_per_m, path)
    rows: list[list[str]] = []
    lines: list[int] = []
    comma = None
    header: list[str] | None = None
    header_line = 0
    for number, raw in enumerate(text.split("\n"), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        if comma is None:
            comma = "," in s
        fields = _split_fields(s, comma)
        if header is None and not rows and not any(_is_number(x) for x in fields):
            header, header_line = fields, number
            continue
        rows.append(fields)
        lines.append(number)
    width = len(header) if header is not None else (len(rows[0]) if rows else 0)
    if header is not None:
        cols = _header_columns(header, path, header_line)
    else:
        if rows and width < 4:
            raise DataError(f"expected at least 4 columns (frame, id, x, y), got {width}",
                            path, lines[0])
        cols = (0, 1, 2, 3)
    if not rows:
        raise DataError("no data rows" + (" after the header" if header is not None else ""),
                        path)
    for fields, number in zip(rows, lines):
        if len(fields) != width:
            raise DataError(f"expected {width} columns (as the "
                            f"{'header' if header is not None else 'first row'}), got "
                            f"{len(fields)}", path, number)
    picked = [[fields[c] for c in cols] for fields in rows]
    try:
        values = np.array(picked, dtype=np.float64)
    except ValueError:
        values = None
    if values is None:                       # slow path only to locate the bad field
        for fields, number in zip(picked, lines):
            for name, field in zip(COLUMNS, fields):
                if not _is_number(field):
                    what = "empty value" if field == "" else f"non-numeric value {field!r}"
                    raise DataError(f"column '{name}': {what}", path, number)
        raise DataError("could not parse numbers", path)  # pragma: no cover
    finite = np.isfinite(values)
    if not finite.all():
        r, c = (int(v) for v in np.argwhere(~finite)[0])
        raise DataError(f"column '{COLUMNS[c]}': not a finite number ({picked[r][c]!r})",
                        path, lines[r])
    line = np.asarray(lines, np.int64)
    check_rows(values[:, 0], values[:, 1], line, path)
    return SceneTracks(path, np.ascontiguousarray(values[:, 0]),
                       np.ascontiguousarray(values[:, 1]), np.ascontiguousarray(values[:, 2:4]),
                       line, float(fps), units, None if px_per_m is None else float(px_per_m),
                       sha256)


def _is_number(field: str) -> bool:
    try:
        float(field)
    except ValueError:
        return False
    return True


def _header_columns(header: list[str], path: str, number: int) -> tuple[int, int, int, int]:
    names = [h.strip().strip('"').lower().replace(" ", "_") for h in header]
    out = []
    for col in COLUMNS:
        hits = [i for i, n in enumerate(names) if n in ALIASES[col]]
        if not hits:
            raise DataError(f"the header names no '{col}' column (it names: "
                            f"{', '.join(header)}; want frame, id, x, y in any order, or no "
                            f"header and those four first)", path, number)
        if len(hits) > 1:
            raise DataError(f"the header names the '{col}' column twice: "
                            f"{', '.join(header[i] for i in hits)}", path, number)
        out.append(hits[0])
    return tuple(out)


def read_tracks(path: str | os.PathLike, fps: float, units: str = "m",
                px_per_m: float | None = None) -> SceneTracks:
    """Read and check one track file (`parse_tracks`); DataError on an unreadable or
    non-UTF-8 file too."""
    path = str(path)
    check_settings(fps, units, px_per_m, path)
    text, raw = read_text(path, "utf-8-sig")
    return parse_tracks(text, path, fps, units, px_per_m, hashlib.sha256(raw).hexdigest())


# ----------------------------------------------------------------------------- units
def model_scale(units: str, px_per_m: float | None, model_units: str,
                path: str | None = None) -> float:
    """Model units per file unit: model positions = file positions x this.

    m -> m and px -> px: 1; px -> m: 1 / px_per_m; m -> px: px_per_m. A conversion without
    `px_per_m` raises DataError (a meter model cannot read pixels without a scale).
    """
    if units == model_units:
        return 1.0
    if not px_per_m:
        raise DataError(f"the tracks are in {units} and the model works in {model_units}: "
                        f"give the scale in pixels per meter (--px-per-m)", path)
    return 1.0 / float(px_per_m) if units == "px" else float(px_per_m)


# ----------------------------------------------------------------------------- resampling
@dataclasses.dataclass(frozen=True)
class Resampled:
    """Tracks on a time grid. Q points, P kept pieces.

    Attributes:
      step: [Q] int64 grid index n (the point lies at frame anchor + n * frames_per_step).
      piece: [Q] int64 piece index 0..P-1; pieces are numbered by (id, time).
      agent: [Q] float64 the original id; xy: [Q, 2] float64 interpolated positions.
      line: [Q] int64 source line of the last row at or before the point.
      tracks: distinct ids in the input; pieces: pieces after the gap splits (kept or not);
      too_short: pieces dropped for having fewer than `min_steps` grid points.
    """
    step: np.ndarray
    piece: np.ndarray
    agent: np.ndarray
    xy: np.ndarray
    line: np.ndarray
    tracks: int
    pieces: int
    too_short: int

    @property
    def kept(self) -> int:
        return self.pieces - self.too_short


def resample(frame: np.ndarray, agent: np.ndarray, xy: np.ndarray, line: np.ndarray, *,
             frames_per_step: float, anchor: float, min_steps: int = 1) -> Resampled:
    """Linear interpolation of every track on the grid `anchor + n * frames_per_step`. Pure.

    Args:
      frame: [R] frames; agent: [R] ids; xy: [R, 2] positions; line: [R] source lines. The
        rows of one id must have strictly increasing frames (`check_rows`); ids may interleave.
      frames_per_step: the model step in frames (fps x step seconds), > 0.
      anchor: a frame on the grid.
      min_steps: pieces with fewer grid points are dropped (and counted in `too_short`).
    Returns:
      `Resampled`. Two consecutive rows of an id more than one step apart (a gap) end a piece:
      no grid point is interpolated across a gap. A point is kept when it lies within its
      piece's first and last frame (to `TOL` steps); there it is the linear interpolation of
      the two rows around it, and a row on the grid gives its own position exactly.
    """
    frame = np.asarray(frame, np.float64)
    order = np.lexsort((frame, agent))
    a = np.asarray(agent, np.float64)[order]
    u = (frame[order] - anchor) / frames_per_step                     # [R] grid units
    p = np.asarray(xy, np.float64)[order]
    ln = np.asarray(line, np.int64)[order]
    R = len(u)
    if R == 0:
        z = np.zeros((0,), np.int64)
        return Resampled(z, z, np.zeros(0), np.zeros((0, 2)), z, 0, 0, 0)
    cont = (a[1:] == a[:-1]) & (np.diff(u) <= 1.0 + TOL)
    starts = np.flatnonzero(np.concatenate([[True], ~cont]))
    ends = np.concatenate([starts[1:], [R]])
    steps, pieces, agents, pts, src = [], [], [], [], []
    too_short = 0
    for s, e in zip(starts, ends):
        lo, hi = math.ceil(u[s] - TOL), math.floor(u[e - 1] + TOL)
        if hi - lo + 1 < max(min_steps, 1):
            too_short += 1
            continue
        n = np.arange(lo, hi + 1)
        q = np.clip(n.astype(np.float64), u[s], u[e - 1])            # within the piece
        seg = slice(s, e)
        pts.append(np.stack([np.interp(q, u[seg], p[seg, 0]), np.interp(q, u[seg], p[seg, 1])], 1))
        src.append(ln[s + np.searchsorted(u[seg], q + TOL, side="right") - 1])
        steps.append(n)
        pieces.append(np.full(len(n), len(pts) - 1))
        agents.append(np.full(len(n), a[s]))
    cat = lambda xs, shape, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(shape, dt)
    return Resampled(step=cat(steps, (0,), np.int64), piece=cat(pieces, (0,), np.int64),
                     agent=cat(agents, (0,), np.float64), xy=cat(pts, (0, 2), np.float64),
                     line=cat(src, (0,), np.int64), tracks=int(len(np.unique(a))),
                     pieces=len(starts), too_short=too_short)


def grid_tracks(res: Resampled, path: str, scale: float = 1.0) -> windows.Tracks:
    """The resampled points as `windows.Tracks` for the window rule: frame = grid index,
    agent = piece index (so a piece is one track), positions x `scale`."""
    return windows.Tracks(path=path, frame=res.step.astype(np.float64),
                          agent=res.piece.astype(np.float64), xy=res.xy * scale,
                          agent_type=np.zeros(len(res.step), np.int32), line=res.line)


def grid_windows(res: Resampled, path: str, scale: float, t_obs: int, t_pred: int,
                 max_neighbors: int, scene: int, anchor: float, frames_per_step: float
                 ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The benchmark window and neighbour rule on the grid (`windows.find_windows`,
    `windows.same_window_neighbours`, `windows.sample_arrays`, as `same_window_samples`),
    with the ids and start frames mapped back to the file's: (the `Samples` arrays, the
    neighbours' ids [S, N], NaN where padded)."""
    win = windows.find_windows(grid_tracks(res, path, scale), t_obs, t_pred)
    idx, count = windows.same_window_neighbours(win, t_obs, max_neighbors)
    arrays = windows.sample_arrays(win, idx, count, t_obs, scene)
    piece_agent = np.zeros(int(res.piece.max()) + 1 if len(res.piece) else 0)
    piece_agent[res.piece] = res.agent
    agent = piece_agent[win.agent.astype(np.int64)]
    arrays["agent_id"] = agent
    arrays["start_frame"] = anchor + win.start_frame * frames_per_step
    return arrays, np.where(idx >= 0, agent[np.maximum(idx, 0)], np.nan)


# ----------------------------------------------------------------------------- configs
BASE_CONFIG = {"m": "eth", "px": "sdd"}   # the named config own data derives from by default


def with_tracks(cfg, folder=None, fps: float | None = None, units: str | None = None,
                px_per_m: float | None = None, rename: bool = False):
    """`cfg` (a `config.Config`) reading own tracks: `data.tracks_fps`, `tracks_units` and
    `tracks_px_per_m` set from the arguments; None keeps the config's own (a model trained on
    own tracks knows its fps). rename: the config's name becomes the folder's (the default
    workdir runs/<name>). DataError on a missing or bad fps or unit, on units the model
    cannot convert, and on a config whose dataset has no known time step."""
    from dpiu_jax import config as config_lib
    from dpiu_jax.data.datasets import STEP_SECONDS, UNITS as MODEL_UNITS
    d = cfg.data
    where = None if folder is None else str(folder)
    fps = fps if fps is not None else (d.tracks_fps or None)
    if fps is None:
        raise DataError("give the tracks' frame rate (--fps, frames per second)", where)
    units = units or d.tracks_units
    px_per_m = px_per_m if px_per_m is not None else (d.tracks_px_per_m or None)
    check_settings(fps, units, px_per_m, where)
    if d.dataset not in STEP_SECONDS:
        raise DataError(f"config {cfg.name!r} names dataset {d.dataset!r}, which has no known "
                        f"time step ({', '.join(STEP_SECONDS)})")
    model_scale(units, px_per_m, MODEL_UNITS[d.dataset], where)      # convertible?
    updates = {"data.tracks_fps": float(fps), "data.tracks_units": units,
               "data.tracks_px_per_m": float(px_per_m or 0.0)}
    if rename and folder is not None:
        updates["name"] = Path(folder).resolve().name
    return config_lib.replace(cfg, **updates)


# ----------------------------------------------------------------------------- folders
def split_files(folder: str | os.PathLike) -> list[Path]:
    """The track files (`SUFFIXES`) of one split folder, sorted by name; DataError if the
    folder is missing or holds none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError("split folder not found (a tracks folder holds train/, val/ and test/)",
                        folder)
    files = sorted(p for p in folder.iterdir()
                   if p.is_file() and p.suffix.lower() in SUFFIXES and not p.name.startswith("."))
    if not files:
        raise DataError(f"no track files ({', '.join('*' + s for s in SUFFIXES)}) in split "
                        "folder", folder)
    return files


def file_samples(scene: SceneTracks, t_obs: int, t_pred: int, max_neighbors: int,
                 step_s: float, model_units: str, index: int = 0
                 ) -> tuple[dict[str, np.ndarray], Resampled]:
    """The sample arrays (`samples.build`'s parts) of one file in model units, and its
    resampling. The grid starts at the file's first frame; pieces shorter than T = t_obs +
    t_pred steps are dropped. DataError if no track is left."""
    T = t_obs + t_pred
    fps_step = scene.fps * step_s
    anchor = float(scene.frame.min())
    res = resample(scene.frame, scene.agent, scene.xy, scene.line, frames_per_step=fps_step,
                   anchor=anchor, min_steps=T)
    if res.kept == 0:
        raise DataError(no_track_message(res, T, step_s, scene.fps), scene.path)
    scale = model_scale(scene.units, scene.px_per_m, model_units, scene.path)
    arrays, _ = grid_windows(res, scene.path, scale, t_obs, t_pred, max_neighbors, index,
                             anchor, fps_step)
    return arrays, res


def no_track_message(res: Resampled, steps: int, step_s: float, fps: float) -> str:
    msg = (f"no usable track: all {res.pieces} track pieces of the {res.tracks} ids are shorter "
           f"than {steps} steps of {step_s:g} s ({steps * step_s:g} s) after resampling")
    if 1.0 / fps > step_s * (1 + TOL):
        msg += (f"; at {fps:g} fps consecutive frames lie {1 / fps:g} s apart, more than one "
                f"model step, so every frame is a gap (is --fps right?)")
    return msg


def load_folder(split: str, root: str | os.PathLike, cfg, step_s: float, model_units: str
                ) -> samples_lib.Samples:
    """All samples of `<root>/<split>/*.{txt,csv}` (files in name order, one scene each).

    Args:
      cfg: a `DataConfig` with `tracks_fps` > 0 (its t_obs, t_pred, max_neighbors,
        tracks_units and tracks_px_per_m are read).
      step_s: the model's time step in seconds; model_units: 'm' or 'px' (`data.STEP_SECONDS`,
        `data.UNITS` of `cfg.dataset`).
    The identity records, per file, (relative path, sha256[:16], rows) and in 'tracks' the
    settings and counts: fps, units, px_per_m, step_s, ids, pieces, too_short.
    """
    px = cfg.tracks_px_per_m or None
    parts, names, idents = [], [], []
    counts = dict(ids=0, pieces=0, too_short=0)
    for k, path in enumerate(split_files(Path(root) / split)):
        scene = read_tracks(path, cfg.tracks_fps, cfg.tracks_units, px)
        arrays, res = file_samples(scene, cfg.t_obs, cfg.t_pred, cfg.max_neighbors, step_s,
                                   model_units, k)
        parts.append(arrays)
        names.append(path.stem)
        idents.append((relative_name(path, root), scene.sha256[:16], len(scene)))
        counts = dict(ids=counts["ids"] + res.tracks, pieces=counts["pieces"] + res.pieces,
                      too_short=counts["too_short"] + res.too_short)
    tracks = dict(fps=float(cfg.tracks_fps), units=cfg.tracks_units, px_per_m=px,
                  step_s=float(step_s), **counts)
    return samples_lib.build(parts, scene_names=names, units=model_units,
                             identity=dict(dataset=cfg.dataset, split=split, files=idents,
                                           tracks=tracks),
                             t_obs=cfg.t_obs, t_pred=cfg.t_pred, max_neighbors=cfg.max_neighbors)


def folder_summary(samples: samples_lib.Samples) -> str:
    """One line on a loaded split: samples, files, ids, and the pieces dropped as too short."""
    t = samples.identity["tracks"]
    return (f"{samples.identity['split']}: {len(samples)} samples from "
            f"{len(samples.identity['files'])} files, {t['ids']} ids in {t['pieces']} pieces "
            f"({t['too_short']} shorter than {samples.t_obs + samples.t_pred} steps dropped), "
            f"{t['fps']:g} fps resampled to {t['step_s']:g} s steps")


# ----------------------------------------------------------------------------- forecasts
def _ids(ids, n: int = 10) -> str:
    """'1, 2, 3' (the first n, then '...')."""
    return ", ".join(f"{i:g}" for i in ids[:n]) + (", ..." if len(ids) > n else "")


@dataclasses.dataclass(frozen=True)
class SceneWindows:
    """The forecast inputs of one scene at one frame (`scene_windows`). A agents.

    Attributes:
      agent: [A] ids, sorted; obs: [A, T_obs, 2] model units; nbr: [A, N, T_obs, 2] model
      units (zeros where masked); nbr_mask: [A, N]; nbr_agent: [A, N] neighbour ids (NaN
      where masked); nbr_count: [A] neighbours found before the cap.
      at: the frame the windows end at; frames: [T_obs] their frames (the file's numbers).
      frames_per_step: the model step in frames; fps; scale: model units per file unit.
      waiting: ids with a point at `at` but no full window; too_short: track pieces with
      fewer than T_obs grid points anywhere in the file (none of them has a window).
    """
    agent: np.ndarray
    obs: np.ndarray
    nbr: np.ndarray
    nbr_mask: np.ndarray
    nbr_agent: np.ndarray
    nbr_count: np.ndarray
    at: float
    frames: np.ndarray
    frames_per_step: float
    fps: float
    scale: float
    waiting: tuple
    too_short: int


def scene_windows(scene: SceneTracks, t_obs: int, max_neighbors: int, step_s: float,
                  model_units: str, at: float | None = None) -> SceneWindows:
    """Every agent with a full observed window (t_obs grid points, no gap) ending at frame
    `at` (None: the file's last frame), with its neighbours by the training rule: the other
    agents complete over the same window, the `max_neighbors` nearest at `at` first.

    Raises DataError (naming the file) when `at` lies outside the file's frames or nobody has
    a full window there.
    """
    first, last = float(scene.frame.min()), float(scene.frame.max())
    at = last if at is None else float(at)
    fps_step = scene.fps * step_s
    if not first - TOL * fps_step <= at <= last + TOL * fps_step:
        raise DataError(f"frame {at:g} lies outside the file's frames {first:g} to {last:g}",
                        scene.path)
    scale = model_scale(scene.units, scene.px_per_m, model_units, scene.path)
    res = resample(scene.frame, scene.agent, scene.xy, scene.line, frames_per_step=fps_step,
                   anchor=at, min_steps=1)
    sizes = np.bincount(res.piece, minlength=res.pieces)
    too_short = int(res.too_short + np.sum(sizes < t_obs))
    near = (res.step > -t_obs) & (res.step <= 0)               # the window's grid points
    cut = Resampled(res.step[near], res.piece[near], res.agent[near], res.xy[near],
                    res.line[near], res.tracks, res.pieces, res.too_short)
    arrays, nbr_agent = grid_windows(cut, scene.path, scale, t_obs, 0, max_neighbors, 0, at,
                                     fps_step)
    present = np.unique(cut.agent[cut.step == 0])
    if len(arrays["obs"]) == 0:
        raise DataError(
            f"no agent has a full observed window ending at frame {at:g}: {t_obs} steps of "
            f"{step_s:g} s (frames {at - (t_obs - 1) * fps_step:g} to {at:g} at {scene.fps:g} "
            f"fps) without a gap of more than one step; "
            + (f"{len(present)} ids are there at that frame ({_ids(present)}) but with a "
               "shorter past" if len(present) else "nobody is there at that frame")
            + "; pick another frame with --at", scene.path)
    # one window per id at most (a piece of an id has the window, the others end earlier),
    # in piece order = id order
    agent = arrays["agent_id"]
    full = set(agent.tolist())
    return SceneWindows(agent=agent, obs=arrays["obs"], nbr=arrays["nbr"],
                        nbr_mask=arrays["nbr_mask"], nbr_agent=nbr_agent,
                        nbr_count=arrays["nbr_count"], at=at,
                        frames=at + (np.arange(t_obs) - (t_obs - 1)) * fps_step,
                        frames_per_step=fps_step, fps=scene.fps, scale=scale,
                        waiting=tuple(float(i) for i in present if i not in full),
                        too_short=too_short)


@dataclasses.dataclass(frozen=True, eq=False)
class Forecast:
    """The K futures of one agent, in the scene's units (`SceneForecast` has the frames).

    Attributes:
      id: the agent's id; past: [T_obs, 2] its observed window (resampled);
      traj: [K, T_pred, 2]; intentions: [K, 2]; probs: [K] (summing to 1, descending);
      neighbours: the ids the model saw as neighbours, nearest first (at most max_neighbors);
      neighbours_found: how many agents were complete over the same window (before the cap).
    """
    id: float
    past: np.ndarray
    traj: np.ndarray
    intentions: np.ndarray
    probs: np.ndarray
    neighbours: tuple
    neighbours_found: int


@dataclasses.dataclass(frozen=True, eq=False)
class SceneForecast(Mapping):
    """`Predictor.predict_tracks`: a mapping id -> `Forecast` (ids that are whole numbers are
    int keys, others float), in id order, with the times they refer to.

    Attributes:
      forecasts: the dict behind the mapping.
      at: the frame the observed windows end at; fps; units ('m' or 'px', the input's).
      past_frames: [T_obs] frames of the observed window; frames: [T_pred] frames of the
        forecast steps (the file's frame numbers; need not be whole); times: [T_pred] seconds,
        frames / fps.
      waiting: ids seen at `at` without a full observed window (not forecast).
      too_short: track pieces with fewer grid points than an observed window (`scene_windows`).
    """
    forecasts: dict
    at: float
    fps: float
    units: str
    past_frames: np.ndarray
    frames: np.ndarray
    times: np.ndarray
    waiting: tuple
    too_short: int

    def __getitem__(self, key):
        return self.forecasts[key]

    def __iter__(self):
        return iter(self.forecasts)

    def __len__(self) -> int:
        return len(self.forecasts)

    CSV_COLUMNS = ("id", "k", "step", "frame", "time", "x", "y", "prob")

    def to_csv(self) -> str:
        """One row per (id, k, step): id, k (0 = most probable), step (1..T_pred), frame,
        time (s), x, y (the input's units), prob (of future k; the same on all its steps)."""
        out = io.StringIO()
        out.write(",".join(self.CSV_COLUMNS) + "\n")
        for aid, f in self.forecasts.items():
            for kk in range(f.traj.shape[0]):
                for j in range(f.traj.shape[1]):
                    out.write(f"{aid},{kk},{j + 1},{self.frames[j]:.10g},{self.times[j]:.10g},"
                              f"{f.traj[kk, j, 0]:.6f},{f.traj[kk, j, 1]:.6f},"
                              f"{f.probs[kk]:.6g}\n")
        return out.getvalue()


def _id_key(x: float):
    return int(x) if float(x).is_integer() else float(x)


def scene_forecast(scene: SceneTracks, win: SceneWindows, traj, intentions, probs,
                   t_pred: int) -> SceneForecast:
    """Model outputs for the agents of `win` (traj [A, K, T_pred, 2], intentions [A, K, 2],
    probs [A, K], model units) -> `SceneForecast` in the scene's units and frames. Pure."""
    inv = 1.0 / win.scale
    traj = np.asarray(traj, np.float64) * inv
    intentions = np.asarray(intentions, np.float64) * inv
    probs = np.asarray(probs, np.float64)
    out = {}
    for i, aid in enumerate(win.agent):
        nb = win.nbr_agent[i][win.nbr_mask[i]]
        out[_id_key(aid)] = Forecast(
            id=_id_key(aid), past=win.obs[i].astype(np.float64) * inv, traj=traj[i],
            intentions=intentions[i], probs=probs[i],
            neighbours=tuple(_id_key(x) for x in nb), neighbours_found=int(win.nbr_count[i]))
    frames = win.at + np.arange(1, t_pred + 1) * win.frames_per_step
    return SceneForecast(forecasts=out, at=win.at, fps=win.fps, units=scene.units,
                         past_frames=win.frames, frames=frames, times=frames / win.fps,
                         waiting=tuple(_id_key(x) for x in win.waiting), too_short=win.too_short)
