"""Pretraining of the learned observer on non-deceptive trajectories of the same map.

Data (:func:`generate_pretraining_data`), all from the classical core and seeded:

* honest optimal paths to every candidate goal from the problem's start, ties among optimal moves
  broken at random;
* near-optimal noisy paths (Boltzmann-rational, ``P(a | s) ∝ exp(−β · Q-difference)``) to every goal
  from the start;
* both kinds again from varied starts (random free cells at least a minimum cost from their goal);
* on a continuous problem (:class:`~dpp.continuous.ContinuousProblem`) the shortest walk is unique (no
  ties in the plane): the honest walks from the start are it and near-optimal walks beside it
  (``DataConfig.honest_spread``, the plane's stand-in for the grid's equal-cost routes), the noisy
  walks choose among the honest step and 16 headings, the varied starts are random free points, and
  a third of the varied paths are *detours*: from the start through a random free point to the goal
  (:func:`planners.continuous.continuous_detour_path`);
* on a graph problem (:class:`~dpp.graphs.GraphProblem`) the walks follow out-edges, the rationalities
  are per typical step (the median edge weight: :func:`planners.graph.pretraining.graph_step_scale`) and
  the varied starts are random nodes (:mod:`planners.graph.pretraining`);

split into training and held-out parts by distinct path (a path never appears in both).

Training (:func:`pretrain`): per-step cross-entropy (every prefix of a trajectory is labelled with its
goal; each trajectory weighs the same), Adam with a cosine learning-rate decay over the epoch cap,
gradient clipping, early stopping on the held-out loss (the best epoch's weights are kept), all seeded:
the same seeds give identical weights on CPU.  (At the former constant rate the held-out loss jumped
by several per cent between epochs, and ``standard-49`` and ``standard-100`` ran into the 40-epoch
cap still improving; with the decay they stop early at a settled loss.)

Accuracy at an observed fraction f (:func:`accuracy_at_fractions`): the argmax of the posterior after
``floor(f · T)`` moves equals the label; ties (which the cost-based observers produce, e.g. when
several goals share an optimal prefix; within :data:`observers.base.TIE_RTOL`) count ``1 / #tied`` when
the label is among them.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Callable, Sequence

import numpy as np
import torch
from torch import nn

from dpp.domain import domain_of
from dpp.errors import TrainingError
from dpp.metrics import prefix_index
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from .base import tied_maxima
from .lstm import LSTMObserver, LSTMObserverConfig
from .lstm_net import batch_nll

__all__ = [
    "ACCURACY_FRACTIONS",
    "DataConfig",
    "TrainConfig",
    "TrajectorySet",
    "PretrainReport",
    "generate_pretraining_data",
    "pretrain",
    "accuracy_at_fractions",
    "format_accuracy_table",
    "heldout_from_info",
    "ends_on_a_route_to_another_goal",
    "END_ROUTE_TOLERANCE",
]

#: Observed fractions of the accuracy table.
ACCURACY_FRACTIONS: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 1.0)


@dataclass(frozen=True)
class DataConfig:
    """What pretraining data to generate.

    Parameters
    ----------
    n_honest : int
        Honest (random tie-break) paths per goal from the problem's start.
    n_noisy : int
        Boltzmann-rational paths per goal from the problem's start.
    n_varied : int
        Paths per goal from varied starts (half honest, half noisy).
    betas : tuple of float
        Rationalities of the noisy paths, drawn uniformly per path: per cost unit on the grid and in the
        plane, per typical step on a graph (:meth:`dpp.domain.Domain.step_scale`, the median edge weight).
    min_start_cost : float
        Varied starts lie at least ``min_start_cost × max(width, height)`` (cost units) from their goal
        (on a graph ``× its largest cost-to-go to a goal``: :meth:`dpp.domain.Domain.size_scale`).
    heldout_fraction : float
        Share of the distinct paths kept for the held-out split.
    honest_spread : float
        Continuous problems only (map units): the plane has one shortest walk where a grid has many
        equal-cost routes, so the ``n_honest`` honest walks from the start are the shortest walk once and
        ``n_honest - 1`` near-optimal walks through a point displaced up to ``honest_spread`` to either
        side of it (:func:`planners.continuous.pretraining.near_optimal_walk`); ``0``: ``n_honest`` copies
        of the shortest walk (the data
        before; the copies form one group of the split, so that one goal in five on average had no
        honest walk from the start in its training part).  The default 2 was chosen on tuning seeds
        (``results/continuous/OBSERVER-DATA.md``).  Not part of a grid or graph observer's cache key.
    seed : int
    """

    n_honest: int = 40
    n_noisy: int = 40
    n_varied: int = 120
    betas: tuple[float, ...] = (1.0, 2.0, 4.0)
    min_start_cost: float = 0.25
    heldout_fraction: float = 0.2
    honest_spread: float = 2.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("n_honest", "n_noisy", "n_varied"):
            if int(getattr(self, name)) < 0:
                raise TrainingError(f"DataConfig.{name} must be >= 0")
        if self.n_honest + self.n_noisy + self.n_varied < 1:
            raise TrainingError("DataConfig asks for no trajectories at all")
        object.__setattr__(self, "betas", tuple(float(b) for b in self.betas))
        if not self.betas or any(not (math.isfinite(b) and b > 0) for b in self.betas):
            raise TrainingError(f"DataConfig.betas must be positive numbers, got {self.betas}")
        if not (math.isfinite(self.honest_spread) and self.honest_spread >= 0.0):
            raise TrainingError(f"DataConfig.honest_spread must be a number >= 0, got {self.honest_spread}")
        if not 0.0 < self.heldout_fraction < 1.0:
            raise TrainingError(f"DataConfig.heldout_fraction must be in (0, 1), got {self.heldout_fraction}")


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings of pretraining.

    Parameters
    ----------
    epochs : int
        Maximum number of epochs.
    batch_size : int
    lr : float
        Adam learning rate.
    patience : int
        Stop after this many epochs without a better held-out loss (0: never stop early).
    lr_schedule : {"constant", "cosine"}
        ``"cosine"``: the learning rate falls from ``lr`` to ``min_lr`` along half a cosine over the
        ``epochs`` (epoch e, 1-based, trains at ``min_lr + (lr - min_lr)(1 + cos(π (e - 1) / (epochs - 1))) / 2``).
        At a constant rate the held-out loss jumps by several per cent from epoch to epoch, so early
        stopping keeps a lucky epoch rather than a settled network; the falling rate settles it.
    min_lr : float
        The rate is never reduced below this.
    min_delta : float
        An epoch is an improvement when its held-out loss is lower than the best by more than this.
    clip_norm : float
        Gradient-norm clip (0 disables it).
    seed : int
        Seeds the batch order.
    threads : int, optional
        Torch CPU threads while training (restored afterwards); None leaves the setting alone.  Small
        LSTMs train fastest on 1 thread, and far faster on 1 than on 2 busy cores.
    """

    epochs: int = 50
    batch_size: int = 32
    lr: float = 3e-3
    patience: int = 8
    lr_schedule: str = "cosine"
    min_lr: float = 1e-4
    min_delta: float = 0.0
    clip_norm: float = 1.0
    seed: int = 0
    threads: int | None = None

    def __post_init__(self) -> None:
        if int(self.epochs) < 1 or int(self.batch_size) < 1 or int(self.patience) < 0:
            raise TrainingError(f"TrainConfig needs epochs >= 1, batch_size >= 1, patience >= 0, got {self}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise TrainingError(f"TrainConfig.lr must be a positive number, got {self.lr}")
        if self.lr_schedule not in ("constant", "cosine"):
            raise TrainingError(f"TrainConfig.lr_schedule must be 'constant' or 'cosine', got {self.lr_schedule!r}")
        if not (math.isfinite(self.min_lr) and 0.0 < self.min_lr <= self.lr) or not (math.isfinite(self.min_delta) and self.min_delta >= 0):
            raise TrainingError(f"TrainConfig needs 0 < min_lr <= lr and min_delta >= 0, got {self.min_lr}, {self.min_delta}")
        if self.threads is not None and int(self.threads) < 1:
            raise TrainingError(f"TrainConfig.threads must be >= 1 or None, got {self.threads}")


@dataclass
class TrajectorySet:
    """Trajectories with their goal labels and a kind tag each (``"honest"``, ``"noisy"``, ``"varied-…"``)."""

    trajectories: list[Trajectory]
    labels: np.ndarray
    kinds: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.labels = np.asarray(self.labels, dtype=np.int64)
        if not self.kinds:
            self.kinds = ["?"] * len(self.trajectories)
        if not len(self.trajectories) == self.labels.shape[0] == len(self.kinds):
            raise TrainingError("a TrajectorySet needs one label and one kind per trajectory")

    def __len__(self) -> int:
        return len(self.trajectories)

    def subset(self, index) -> "TrajectorySet":
        index = np.asarray(index, dtype=np.int64)
        return TrajectorySet([self.trajectories[i] for i in index], self.labels[index], [self.kinds[i] for i in index])


def generate_pretraining_data(problem: Problem, config: DataConfig | None = None) -> tuple[TrajectorySet, TrajectorySet]:
    """Non-deceptive trajectories to every candidate goal, split into (train, held-out).

    Parameters
    ----------
    problem : Problem
    config : DataConfig, optional

    Returns
    -------
    (TrajectorySet, TrajectorySet)
        Training and held-out sets; no path (cells and label) is in both.

    Raises
    ------
    TrainingError
        Too few distinct paths for a held-out split.
    """
    c = config or DataConfig()
    rng = np.random.default_rng(c.seed)
    domain = domain_of(problem)
    min_cost = c.min_start_cost * domain.size_scale(problem)
    trajs, labels, kinds = domain.pretraining_walks(problem, c, rng, min_cost)
    return _split(problem, trajs, labels, kinds, c, rng)


def _path_bytes(t) -> bytes:
    return t.vertices.tobytes()


def _split(problem, trajs, labels, kinds, c: DataConfig, rng: np.random.Generator):
    """Split by distinct path (cells or points and label), so that held-out paths are unseen."""
    keys: dict[bytes, int] = {}
    group = np.array([keys.setdefault(_path_bytes(t) + bytes([lab]), len(keys)) for t, lab in zip(trajs, labels)])
    n_groups = len(keys)
    if n_groups < 2:
        raise TrainingError(f"only {n_groups} distinct pretraining path(s) on {problem.name!r}; ask for more trajectories")
    order = rng.permutation(n_groups)
    n_held = min(n_groups - 1, max(1, int(round(c.heldout_fraction * n_groups))))
    held_groups = np.zeros(n_groups, dtype=bool)
    held_groups[order[:n_held]] = True
    is_held = held_groups[group]
    data = TrajectorySet(trajs, np.array(labels), kinds)
    return data.subset(np.flatnonzero(~is_held)), data.subset(np.flatnonzero(is_held))


# -- accuracy --------------------------------------------------------------------------------------
def _tie_credit(row: np.ndarray, label: int) -> float:
    tied = np.flatnonzero(tied_maxima(row))  # ties within the rounding of snapped Q-differences
    return (1.0 / tied.size) if label in tied else 0.0


def accuracy_at_fractions(
    posteriors: Sequence[np.ndarray], labels: Sequence[int], fractions: Sequence[float] = ACCURACY_FRACTIONS
) -> dict[float, float]:
    """Goal-recognition accuracy after ``floor(f · T)`` observed moves, for each fraction f.

    Parameters
    ----------
    posteriors : sequence of (T_i + 1, G) arrays
    labels : sequence of int
    fractions : sequence of float

    Returns
    -------
    dict
        ``{f: accuracy in [0, 1]}`` (exact ties share the credit).
    """
    out = {}
    for f in fractions:
        credit = [_tie_credit(p[prefix_index(p.shape[0] - 1, f)], int(lab)) for p, lab in zip(posteriors, labels)]
        out[float(f)] = float(np.mean(credit)) if credit else float("nan")
    return out


def format_accuracy_table(accuracy: dict, title: str = "") -> str:
    """The accuracy table as text: one row per observed fraction, learned beside cost-based."""
    lines = [title] if title else []
    lines.append(f"{'observed':>9} {'learned':>8} {'cost-based':>10}")
    for f, row in accuracy.items():
        lines.append(f"{float(f) * 100:8.0f}% {row['learned'] * 100:7.1f}% {row['cost_based'] * 100:9.1f}%")
    return "\n".join(lines)


# -- training --------------------------------------------------------------------------------------
@dataclass
class PretrainReport:
    """What pretraining did.

    Attributes
    ----------
    accuracy : dict
        ``{fraction: {"learned": acc, "cost_based": acc}}`` on the held-out split (best weights).
    train_loss, heldout_loss : list of float
        Per epoch.
    lr : list of float
        The learning rate of each epoch.
    best_epoch, epochs_run : int
        1-based.
    stopped : str
        ``"early-stopping"``, ``"max-epochs"`` or ``"callback"``.
    seconds : dict
        ``{"data": s, "training": s}`` wall-clock time.
    n_train, n_heldout : int
    """

    accuracy: dict
    train_loss: list[float]
    heldout_loss: list[float]
    best_epoch: int
    epochs_run: int
    stopped: str
    seconds: dict
    n_train: int
    n_heldout: int
    cost_observer: str = "am"
    lr: list[float] = field(default_factory=list)

    def table(self, title: str = "") -> str:
        return format_accuracy_table(self.accuracy, title)

    def to_dict(self) -> dict:
        return {
            "accuracy": {str(f): v for f, v in self.accuracy.items()},
            "train_loss": self.train_loss,
            "heldout_loss": self.heldout_loss,
            "best_epoch": self.best_epoch,
            "epochs_run": self.epochs_run,
            "stopped": self.stopped,
            "seconds": self.seconds,
            "n_train": self.n_train,
            "n_heldout": self.n_heldout,
            "cost_observer": self.cost_observer,
            "lr": self.lr,
        }


def _heldout_eval(obs: LSTMObserver, feats, lengths, labels, batch: int = 256) -> tuple[float, list[np.ndarray]]:
    total = 0.0
    posts: list[np.ndarray] = []
    with torch.inference_mode():
        for i in range(0, len(feats), batch):
            f = feats[i : i + batch]
            logits = obs.logits_batch(f)
            ln = lengths[i : i + batch]
            total += float(batch_nll(logits, ln, labels[i : i + batch])) * len(f)
            p = torch.softmax(logits.double(), dim=-1).numpy()
            posts.extend(p[j, : int(ln[j])].copy() for j in range(len(f)))
    return total / len(feats), posts


def pretrain(
    problem: Problem,
    observer_config: LSTMObserverConfig | None = None,
    data_config: DataConfig | None = None,
    train_config: TrainConfig | None = None,
    data: tuple[TrajectorySet, TrajectorySet] | None = None,
    cost_observer=None,
    progress: Callable[[dict], bool | None] | None = None,
) -> tuple[LSTMObserver, PretrainReport]:
    """Pretrain a learned observer on non-deceptive trajectories of ``problem``'s map.

    Parameters
    ----------
    problem : Problem
    observer_config : LSTMObserverConfig or TransformerObserverConfig, optional
        Architecture (and the online-update settings the observer keeps); its class picks the family
        (LSTM or GRU: ``LSTMObserverConfig.cell``; transformer: :mod:`observers.transformer`).
    data_config : DataConfig, optional
        Data to generate (ignored when ``data`` is given).
    train_config : TrainConfig, optional
    data : (TrajectorySet, TrajectorySet), optional
        Ready-made (train, held-out) sets, e.g. with permuted labels for a negative control.
    cost_observer : GoalObserver, optional
        The comparison for the accuracy table (default ``AMObserver(problem)``).
    progress : callable, optional
        Called after every epoch with ``{"epoch", "epochs", "train_loss", "heldout_loss", "accuracy"}``
        (held-out accuracy at :data:`ACCURACY_FRACTIONS`, and ``"cost_accuracy"``); returning True stops
        training (the best weights so far are kept).

    Returns
    -------
    (LSTMObserver, PretrainReport)
        The observer holds the best epoch's weights and the training split as its rehearsal store.

    Raises
    ------
    TrainingError
        A non-finite loss, or inconsistent settings.

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> p = builtin_problem("standard-49")
    >>> obs, report = pretrain(p, LSTMObserverConfig(hidden=8), DataConfig(n_honest=2, n_noisy=2, n_varied=2),
    ...                        TrainConfig(epochs=1))
    >>> sorted(report.accuracy[0.5])
    ['cost_based', 'learned']
    """
    tc = train_config or TrainConfig()
    if tc.threads is None:
        return _pretrain(problem, observer_config, data_config, tc, data, cost_observer, progress)
    before = torch.get_num_threads()
    torch.set_num_threads(int(tc.threads))
    try:
        return _pretrain(problem, observer_config, data_config, tc, data, cost_observer, progress)
    finally:
        torch.set_num_threads(before)


def _new_observer(problem: Problem, config) -> LSTMObserver:
    """The untrained network observer of ``config``'s family: an LSTM or GRU (``LSTMObserverConfig``, the
    default) or a transformer (:class:`observers.transformer.TransformerObserverConfig`)."""
    if config is None or isinstance(config, LSTMObserverConfig):
        return LSTMObserver(problem, config)
    from .transformer import TransformerObserver, TransformerObserverConfig

    if isinstance(config, TransformerObserverConfig):
        return TransformerObserver(problem, config)
    raise TrainingError(f"pretrain trains the network observers (LSTMObserverConfig, TransformerObserverConfig), "
                        f"not a {type(config).__name__}")


def _epoch_lr(tc: TrainConfig, epoch: int) -> float:
    """The learning rate of 1-based ``epoch`` under ``tc.lr_schedule``."""
    if tc.lr_schedule == "constant" or tc.epochs < 2:
        return float(tc.lr)
    t = (epoch - 1) / (int(tc.epochs) - 1)
    return float(tc.min_lr + 0.5 * (tc.lr - tc.min_lr) * (1.0 + math.cos(math.pi * t)))


def _pretrain(problem, observer_config, data_config, tc, data, cost_observer, progress):
    from .cost_based import AMObserver

    t0 = time.perf_counter()
    given_data = data is not None
    if data is None:
        data = generate_pretraining_data(problem, data_config)
    train, held = data
    if len(train) == 0 or len(held) == 0:
        raise TrainingError("pretraining needs a non-empty training and held-out split")
    obs = _new_observer(problem, observer_config)
    obs._check_goal_labels(train.labels)
    obs._check_goal_labels(held.labels)
    train_feats = [obs.features(t) for t in train.trajectories]
    held_feats = [obs.features(t) for t in held.trajectories]
    train_len = torch.tensor([f[0].shape[0] for f in train_feats])
    held_len = torch.tensor([f[0].shape[0] for f in held_feats])
    train_lab = torch.from_numpy(train.labels)
    held_lab = torch.from_numpy(held.labels)
    cost = cost_observer or AMObserver(problem)
    cost_acc = accuracy_at_fractions([cost.posterior(t) for t in held.trajectories], held.labels)
    t_data = time.perf_counter() - t0

    t1 = time.perf_counter()
    gen = torch.Generator().manual_seed(int(tc.seed))
    opt = torch.optim.Adam(obs.net.parameters(), lr=tc.lr)
    best = (math.inf, 0, {k: v.clone() for k, v in obs.net.state_dict().items()}, None)
    lr_hist: list[float] = []
    train_hist: list[float] = []
    held_hist: list[float] = []
    stopped = "max-epochs"
    n = len(train_feats)
    bs = int(tc.batch_size)
    order_len = train_len.numpy()
    for epoch in range(1, int(tc.epochs) + 1):
        lr = _epoch_lr(tc, epoch)
        for group in opt.param_groups:
            group["lr"] = lr
        lr_hist.append(lr)
        obs.net.train()
        perm = torch.randperm(n, generator=gen).numpy()
        # length bucketing inside chunks of 8 batches: less padding, still random
        chunks = [perm[i : i + 8 * bs] for i in range(0, n, 8 * bs)]
        batches = []
        for ch in chunks:
            ch = ch[np.argsort(order_len[ch], kind="stable")]
            batches.extend(ch[i : i + bs] for i in range(0, len(ch), bs))
        bperm = torch.randperm(len(batches), generator=gen).numpy()
        total = 0.0
        for bi in bperm:
            idx = batches[bi]
            logits = obs.logits_batch([train_feats[i] for i in idx])
            loss = batch_nll(logits, train_len[idx], train_lab[idx])
            if not torch.isfinite(loss):
                raise TrainingError(f"pretraining loss became {loss.item()} at epoch {epoch}; lower TrainConfig.lr")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if tc.clip_norm > 0:
                nn.utils.clip_grad_norm_(obs.net.parameters(), tc.clip_norm)
            opt.step()
            total += float(loss.item()) * len(idx)
        obs.net.eval()
        train_hist.append(total / n)
        h_loss, posts = _heldout_eval(obs, held_feats, held_len, held_lab)
        held_hist.append(h_loss)
        acc = accuracy_at_fractions(posts, held.labels)
        if h_loss < best[0] - tc.min_delta:
            best = (h_loss, epoch, {k: v.clone() for k, v in obs.net.state_dict().items()}, acc)
        stop = False
        if progress is not None:
            stop = bool(progress({"epoch": epoch, "epochs": int(tc.epochs), "train_loss": train_hist[-1],
                                  "heldout_loss": h_loss, "accuracy": acc, "cost_accuracy": cost_acc}))
        if stop:
            stopped = "callback"
            break
        if tc.patience and epoch - best[1] >= tc.patience:
            stopped = "early-stopping"
            break
    obs.net.load_state_dict(best[2])
    obs.net.eval()
    t_train = time.perf_counter() - t1
    best_acc = best[3] if best[3] is not None else accuracy_at_fractions(obs.posteriors(held.trajectories), held.labels)
    accuracy = {f: {"learned": best_acc[f], "cost_based": cost_acc[f]} for f in ACCURACY_FRACTIONS}
    obs.set_rehearsal(train.trajectories, train.labels)
    report = PretrainReport(
        accuracy=accuracy,
        train_loss=train_hist,
        heldout_loss=held_hist,
        lr=lr_hist,
        best_epoch=best[1],
        epochs_run=len(train_hist),
        stopped=stopped,
        seconds={"data": t_data, "training": t_train},
        n_train=len(train),
        n_heldout=len(held),
        cost_observer=getattr(cost, "name", type(cost).__name__),
    )
    obs.info = {
        "pretrain": report.to_dict(),
        "data_config": None if given_data else asdict(data_config or DataConfig()),
        "train_config": asdict(tc),
        "heldout": _cells_record(held),
    }
    return obs, report


def _cells_record(ts: TrajectorySet) -> dict:
    """The held-out split as plain lists (kept in the observer's info, so checks can reuse it)."""
    key = ts.trajectories[0].RECORD_KEY if ts.trajectories else Trajectory.RECORD_KEY
    return {
        key: [t.vertices.reshape(-1).tolist() for t in ts.trajectories],
        "labels": ts.labels.tolist(),
        "kinds": list(ts.kinds),
    }


def heldout_from_info(observer: LSTMObserver) -> TrajectorySet | None:
    """The held-out split recorded by :func:`pretrain` in ``observer.info``, or None."""
    rec = observer.info.get("heldout") if isinstance(observer.info, dict) else None
    if not rec:
        return None
    domain = domain_of(observer.problem)
    path_type = domain.trajectory_type
    shape = (-1, *domain.vertex_shape)  # the walks were recorded flat
    trajs = [path_type.from_vertices(np.asarray(c).reshape(shape)) for c in rec.get(path_type.RECORD_KEY, [])]
    return TrajectorySet(trajs, np.asarray(rec["labels"]), list(rec["kinds"]))


#: Relative detour within which a goal counts as lying on a route to another goal
#: (:func:`ends_on_a_route_to_another_goal`).
END_ROUTE_TOLERANCE = 0.05


def ends_on_a_route_to_another_goal(problem: Problem, trajectories: Sequence[Trajectory], labels: Sequence[int],
                                    tolerance: float = END_ROUTE_TOLERANCE) -> np.ndarray:
    """Which paths end at a goal that lies on (or within ``tolerance`` of) an optimal route from their
    start to another candidate goal.

    An observer sees a prefix and is never told that the walk has ended, so after such a whole path
    (the 100 % row of the accuracy table) the agent standing on its goal ``g`` looks like one passing
    ``g`` on its way to the other goal ``g'``: ``d_g(s) + d_g'(g) <= (1 + tolerance) · d_g'(s)``, ``s``
    the path's first cell, ``d`` the cost-to-go.  These paths are ambiguous by construction, and are
    why the accuracy at 100 % can be below the accuracy at 70 %.

    Returns
    -------
    ndarray of bool, shape (n_paths,)
    """
    domain = domain_of(problem)
    path_type = domain.trajectory_type
    # the cost-to-go at every goal, through the domain: a one-position walk standing on each goal
    at_goal = [domain.cost_to_go_along(problem, path_type.from_vertices(np.asarray([g])))[0] for g in problem.goals]
    out = np.zeros(len(trajectories), dtype=bool)
    for i, (t, lab) in enumerate(zip(trajectories, labels)):
        d_s = domain.cost_to_go_along(problem, t.prefix(0))[0]
        d_g = at_goal[int(lab)]
        out[i] = any(d_s[int(lab)] + d_g[k] <= (1.0 + tolerance) * d_s[k] + 1e-9
                     for k in range(problem.n_goals) if k != int(lab))
    return out
