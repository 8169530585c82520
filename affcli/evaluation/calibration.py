"""How well the predicted std describes the real error, and its recalibration per channel.

A generated channel comes with a std per time point (per pixel for the image). Read as a Gaussian
N(mean, std²) it claims, e.g., that 68.3 % of the true values lie within mean ± 1 std. On held-out
tuples we measure, per channel and pooled over every input configuration that does not give the
channel (pure generation, as `generation_errors`):

    coverage   the fraction of true values within mean ± 1 std and ± 2 std (claimed 68.3 / 95.4 %)
    MACE       mean absolute calibration error: |observed − claimed| coverage of the central
               intervals at the levels LEVELS, averaged
    CRPS       the Gaussian continuous ranked probability score (physical units; lower is better,
               it rewards sharp and right, and equals the absolute error for a zero std)
    sharpness  the RMS of the predicted std (physical units): a calibrated model that is also sharp
               is the useful one, so it is reported beside the coverage

Errors within one trajectory are strongly correlated, so the unit of the bootstrap (the intervals
on the coverage) is a whole generated trajectory, never a time point.

Recalibration (`StdMap`, one per channel, fitted on the run's validation rows when a checkpoint is
saved, stored in `RunRecord.calibration`, applied by `affcli query`): the normalised std s becomes
factor * ref * (s / ref) ** power, ref the channel's median std on the validation rows. The
factor fixes the overall over- or under-confidence; the power lets the std of the unsure queries
grow faster than the rest (a std that is right on average but too narrow where the errors are
large leaves heavy tails that no single factor fixes: measured on move, one factor gave 87 % at
2 std on the image). The power minimises MACE on the validation rows within bins of the claimed std, the
factor then the pooled miss at ± 1 and ± 2 std: grid searches that keep the identity when nothing is gained. The model's std still says *where* it is unsure; the
map is monotone, so it keeps that order."""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np
import torch

from affcli.evaluation.evaluator import Evaluator
from affcli.model.std_map import IDENTITY, StdMap

# nominal central-interval levels whose coverage MACE averages (and the reliability figure draws)
LEVELS = np.round(np.arange(0.05, 0.951, 0.05), 2)
ONE_SIGMA, TWO_SIGMA = math.erf(1 / math.sqrt(2)), math.erf(2 / math.sqrt(2))  # 0.6827, 0.9545
# the recalibration search: factors (log-spaced) x powers, both including the identity 1
FACTOR_GRID = np.exp(np.linspace(math.log(0.02), math.log(50.0), 401))
POWER_GRID = np.round(np.linspace(0.5, 3.0, 26), 2)
BAND_1SD, BAND_2SD = 0.05, 0.03  # the calibration target's tolerances (meets_target), which the factor's fit weighs by
STD_BINS = 5  # quantile bins of the claimed std within which the map's search asks for coverage
FIT_VALUES = 100_000  # at most this many values (evenly spaced) enter the search: its cost stays fixed
BOOTSTRAP = 1000  # resamples of whole trajectories for the coverage intervals




@dataclass
class Residuals:
    """One channel's generated values against the truth, one row per generated trajectory (or image)
    and input configuration; M = T x d values of a trajectory (H x W of the image)."""

    err: np.ndarray  # (R, M) true - mean, physical units (the image: normalised depth)
    std: np.ndarray  # (R, M) predicted std, the same units
    std_norm: np.ndarray  # (R, M) predicted std, normalised units (what a StdMap maps)

    @property
    def rows(self) -> int:
        return len(self.err)

    def recalibrated(self, m: StdMap) -> Residuals:
        """The same residuals with the std mapped by `m` (the ratio carries over to physical units:
        the normalisation is linear per dimension)."""
        new = m.apply(self.std_norm)
        return Residuals(self.err, self.std * (new / self.std_norm), new)

    @property
    def abs_z(self) -> np.ndarray:
        return np.abs(self.err) / self.std


@torch.no_grad()
def residuals(model: torch.nn.Module, evaluator: Evaluator, set_name: str, device, draws: int = 1,
              n_obs: int | None = None) -> dict[str, Residuals]:
    """Per channel of a model with a std: the residuals of every generated value on one evaluation
    set, pooled over the input configurations that do not give the channel and over `draws` draws
    (only rows that have every given channel and the generated one)."""
    from affcli.evaluation.tables import input_configurations  # tables builds on this layer's evaluator

    if not model.has_std:
        return {}
    norm, names = evaluator.norm, model.names
    parts: dict[str, list[tuple[np.ndarray, ...]]] = {c: [] for c in names}
    for given in input_configurations(names):
        cols = [names.index(c) for c in given]
        for d in range(draws):
            batch = evaluator.batch(set_name, list(given), n_obs=n_obs or evaluator.n_obs(model), draw=d).to(device)
            pred = model.predict(batch, [c for c in names if c not in given])
            has_given = batch.present[:, cols].bool().all(dim=1)
            for c, name in enumerate(names):
                if name in given:
                    continue
                rows = (has_given & batch.present[:, c].bool()).cpu().numpy()
                if not rows.any():
                    continue
                mean, std_n = (x.cpu().numpy()[rows] for x in pred[name])
                true = (batch.image if name == "object" else batch.tgt_y[name]).cpu().numpy()[rows]
                std = std_n
                if name != "object":  # trajectories (R, T, d) in physical units, as the RMS errors are
                    mean, true, std = norm.denorm(name, mean), norm.denorm(name, true), norm.denorm_std(name, std_n)
                flat = [a.reshape(len(a), -1).astype(np.float64) for a in (true - mean, std, std_n)]
                parts[name].append(tuple(flat))
    return {c: Residuals(*(np.concatenate([p[i] for p in v]) for i in range(3))) for c, v in parts.items() if v}


def _covered(sorted_z: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Fraction of the sorted |z| values (N,) at or below each bound (any shape): one search."""
    return np.searchsorted(sorted_z, bounds, side="right") / len(sorted_z)


def observed_coverage(abs_z: np.ndarray, levels: np.ndarray = LEVELS) -> np.ndarray:
    """Fraction of |z| values within the central interval of each level (one search of sorted |z|)."""
    q = np.array([NormalDist().inv_cdf((1 + p) / 2) for p in levels])
    return _covered(np.sort(abs_z.ravel()), q)


def fit_map(r: Residuals) -> StdMap:
    """The power of the (factor, power) grid point that minimises MACE within each of STD_BINS
    quantile bins of the claimed std, averaged over the bins (of equal ones, the one nearest the
    identity, so that a calibrated channel keeps its std); then, for that power, the factor that puts
    the pooled ± 1 and ± 2 std coverage nearest their claims. Pooled over all values, coverage cannot
    tell a power from a factor (many maps give the same overall spread of |z|); within bins of the
    claimed std it can: a query the model calls sure must be as well covered as one it calls unsure."""
    pick = np.linspace(0, r.err.size - 1, min(FIT_VALUES, r.err.size)).astype(int)
    err, sd, phys = np.abs(r.err.ravel()[pick]), r.std_norm.ravel()[pick], r.std.ravel()[pick]
    ref = float(np.median(sd))
    edges = np.quantile(sd, np.linspace(0, 1, STD_BINS + 1)[1:-1])
    bins = np.searchsorted(edges, sd, side="right")  # (N,) 0..STD_BINS-1
    q = np.array([NormalDist().inv_cdf((1 + p) / 2) for p in LEVELS])
    # |z| under the map at factor 1 (the physical/normalised ratio cancels in err / std)
    z_at = lambda power: err / (phys * (sd / ref) ** (power - 1))  # noqa: E731
    used = [k for k in range(STD_BINS) if (bins == k).any()]
    mace = np.zeros((len(POWER_GRID), len(FACTOR_GRID)))
    for i, power in enumerate(POWER_GRID):
        z = z_at(power)
        for k in used:
            cov = _covered(np.sort(z[bins == k]), FACTOR_GRID[:, None] * q[None, :])  # (F, L)
            mace[i] += np.abs(cov - LEVELS[None, :]).mean(axis=1) / len(used)
    dist = np.abs(POWER_GRID - 1)[:, None] + np.abs(np.log(FACTOR_GRID))[None, :]
    order = np.argsort(dist.ravel(), kind="stable")
    i, _ = np.unravel_index(order[np.argmin(mace.ravel()[order])], mace.shape)
    # the factor, for that power, from the pooled coverage at 1 and 2 std, the two intervals a user
    # reads: MACE spreads its weight over 19 levels, mostly below 1 std, so on heavy-tailed errors it
    # fits the body and leaves ± 2 std short (the image: 91 % on validation rows). The factor is the
    # one whose worse deviation from 68.3 / 95.4 %, in units of the target's tolerance (5 / 3 points),
    # is least; of equal ones, the one nearest 1.
    c1, c2 = _covered(np.sort(z_at(POWER_GRID[i])), np.array([1.0, 2.0])[:, None] * FACTOR_GRID[None, :])  # (2, F)
    dev = np.maximum(np.abs(c1 - ONE_SIGMA) / BAND_1SD, np.abs(c2 - TWO_SIGMA) / BAND_2SD)
    near = np.argsort(np.abs(np.log(FACTOR_GRID)), kind="stable")
    j = near[np.argmin(dev[near])]
    return StdMap(float(FACTOR_GRID[j]), float(POWER_GRID[i]), ref)


def fit_maps(model: torch.nn.Module, evaluator: Evaluator, device, set_name: str = "val") -> dict[str, StdMap]:
    """Per channel StdMap fitted on the evaluator's validation rows ({} without them or without a
    std): what a checkpoint stores as its calibration."""
    if set_name not in evaluator.names or not model.has_std:
        return {}
    return {c: fit_map(r) for c, r in residuals(model, evaluator, set_name, device).items()}


def gaussian_crps(err: np.ndarray, std: np.ndarray) -> np.ndarray:
    """CRPS of N(mean, std²) against the truth, elementwise, from err = true - mean:
    std * (w (2 Phi(w) - 1) + 2 phi(w) - 1 / sqrt(pi)), w = err / std."""
    w = torch.from_numpy(err / std)
    cdf = 0.5 * (1 + torch.special.erf(w / math.sqrt(2)))
    pdf = torch.exp(-0.5 * w**2) / math.sqrt(2 * math.pi)
    return std * (w * (2 * cdf - 1) + 2 * pdf - 1 / math.sqrt(math.pi)).numpy()


def channel_stats(r: Residuals, m: StdMap = IDENTITY, seed: int = 0) -> dict:
    """Calibration of one channel with its std mapped by `m`: coverage at 1 and 2 std with 95 %
    bootstrap intervals over whole trajectories, MACE, CRPS, sharpness, and the observed coverage
    at every level of LEVELS (the reliability curve)."""
    r = r.recalibrated(m) if m != IDENTITY else r
    abs_z = r.abs_z
    row1, row2 = (abs_z <= 1).mean(axis=1), (abs_z <= 2).mean(axis=1)  # (R,) per trajectory
    idx = np.random.default_rng(seed).integers(0, r.rows, size=(BOOTSTRAP, r.rows))
    curve = observed_coverage(abs_z)
    return {
        "map": m.to_json(), "rows": r.rows,
        "coverage_1sd": float(row1.mean()), "coverage_1sd_ci": [float(v) for v in np.percentile(row1[idx].mean(1), [2.5, 97.5])],
        "coverage_2sd": float(row2.mean()), "coverage_2sd_ci": [float(v) for v in np.percentile(row2[idx].mean(1), [2.5, 97.5])],
        "mace": float(np.abs(curve - LEVELS).mean()),
        "crps": float(gaussian_crps(r.err, r.std).mean()),
        "sharpness": float(np.sqrt(np.mean(r.std**2))),
        "levels": LEVELS.tolist(), "observed": curve.tolist(),
    }


def meets_target(stats: dict) -> bool:
    """The calibration target (the execution and uncertainty issue): 2 std coverage within 95 ± 3 %
    and 1 std within 68 ± 5 %."""
    return abs(stats["coverage_2sd"] - 0.95) <= BAND_2SD and abs(stats["coverage_1sd"] - 0.68) <= BAND_1SD
