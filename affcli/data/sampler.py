"""Training and evaluation batches of affordance tuples, built with vectorised numpy indexing.

A batch holds, per sample (one tuple): the normalised object image, for every trajectory channel a
set of observation points (t, y) and target points, which channels the tuple has (`present`, the
loss mask) and the blending weights (`weights`, zero for channels not given to the encoders).

Within a tuple, one "anchor" rollout is drawn and gives the object image and the effect; every agent
of the tuple contributes a random one of its own rollouts, drawn independently of the anchor. The
actions of a tuple are equivalent by definition (same object, task and outcome), so none of them may
be told apart by the pose noise of the anchor's image or effect: were the anchor's own action used,
the model would learn to read "which of the equivalent UR10 pushes" from tiny differences in the
effect and hide the ambiguity that a query without UR10 input must report.
"""

from __future__ import annotations

import numpy as np
import torch

from affcli.data.normalize import Normalizer, duration_key
from affcli.data.tuples import TupleSet
from affcli.errors import InputError
from affcli.model.batch import Batch
from affcli.model.blend import agent_columns, blend_weights, drop_channels
from affcli.model.config import Channels


class Sampler:
    """Draws batches from one or more tuple sets (e.g. new demonstration + replay) in set proportions."""

    def __init__(self, sources: list[tuple[TupleSet, float]], channels: Channels, norm: Normalizer):
        self.channels = channels
        self.names = channels.names
        self.agent_cols = agent_columns(self.names)
        total = sum(w for _, w in sources)
        self.sources = [(_Prepared(ts, channels, norm), w / total) for ts, w in sources if w > 0]
        if not self.sources:
            raise InputError("no tuples to sample from")

    def draw(self, rng: np.random.Generator, batch_size: int, max_obs: int, n_targets: int, keep_prob: float,
             full: bool = False, final_obs_prob: float = 0.0, image_of_object: bool = False,
             image_targets: int = 0, share_images: bool = False, speed_targets: float = 0.0,
             speed_targets_on: str = "all", target_pairs: bool = False, image_target: str = "shown",
             query_share: float = 0.0, query_given: tuple[str, ...] = ()) -> Batch:
        """A training batch: random tuples, random channel subsets, random convex blending weights.
        final_obs_prob: the share of trajectory channels observed at their final point (t = 1) only.
        image_of_object: the object image comes from a random rollout of the anchor's object, not
        from the anchor itself (see _Prepared.gather).
        full: the observations are the whole time grid in order (the next-step baselines read
        given channels step by step); the random stream is the same either way.
        image_targets: k > 0 makes every (B // k)-th sample's image a loss target (Batch.image_targets;
        strided, so that every source keeps its share); 0 = all. share_images: see _Prepared.gather.
        speed_targets: the share of target points drawn in proportion to the sample's own trajectory
        speed (speed_target_index) rather than uniformly; speed_targets_on: in "all" trajectory
        channels or in the agents' ("actions") only. target_pairs: the first ceil(n_targets / 2)
        target indices i (capped at T - 2) each come with i + 1 (Batch.target_pairs; the velocity
        loss compares the change between them). image_target: "shown" scores the decoded image
        against the image the sample shows, "anchor" against the image of the rollout that gives its
        effect, "action" against that of a given action's rollout (they differ only with
        image_of_object; see TrainConfig.image_target and _image_target). query_share: the share of
        samples given exactly the channels query_given (those they have; a sample left with none
        given or nothing to predict keeps its random draw), at equal weights, each given trajectory
        channel observed at its final point only (TrainConfig.query_share)."""
        parts, keys = [], []
        for s, ((src, _), b) in enumerate(zip(self.sources, _split_counts(batch_size, [w for _, w in self.sources]))):
            if b:
                tup = rng.integers(src.n, size=b)
                rows_s, present_s, image_row = src.gather(tup, rng, image_of_object, share_images, image_target != "shown")
                parts.append((rows_s, present_s))
                keys.append(image_row * len(self.sources) + s)  # one key per (source, image row)
        rows, present = _concat(parts)
        _, first, inverse = np.unique(np.concatenate(keys), return_index=True, return_inverse=True)
        B, C = present.shape
        keep = drop_channels(present, keep_prob, rng)
        weights = blend_weights(keep, self.agent_cols, rng.random((B, C)) + 1e-3)  # random convex blend
        n_obs = rng.integers(1, max_obs + 1, size=(B, C))
        obs_idx = rng.integers(self.channels.T, size=(B, C, max_obs))
        if speed_targets > 0:  # drawn only then, as final_obs_prob below
            weighted = {n for n, a in zip(self.names, self.agent_cols) if n != "object" and (a or speed_targets_on == "all")}
            tgt_idx = speed_target_index(rows, self.names, weighted, self.channels.T, n_targets, speed_targets, rng)
        else:
            tgt_idx = rng.integers(self.channels.T, size=(B, C, n_targets))
        if target_pairs:  # no draw of its own: the random stream is the same with or without it
            lead = np.minimum(tgt_idx[..., :(n_targets + 1) // 2], self.channels.T - 2)  # (B, C, n')
            tgt_idx = np.stack([lead, lead + 1], axis=-1).reshape(B, C, -1)  # (B, C, 2 n')
        if final_obs_prob > 0:  # drawn only then: a run without it keeps the random stream it always had
            n_obs = _observe_final(rng.random((B, C)) < final_obs_prob, n_obs, obs_idx, self.channels.T)
        if query_share > 0:  # drawn only then, as final_obs_prob above
            form = present & np.isin(self.names, query_given)  # (B, C)
            use = (rng.random(B) < query_share) & form.any(axis=1) & (present & ~form).any(axis=1)  # (B,)
            weights[use] = blend_weights(form[use], self.agent_cols)
            n_obs = _observe_final(use[:, None] & form, n_obs, obs_idx, self.channels.T)
        if full:
            T = self.channels.T
            obs_idx = np.broadcast_to(np.arange(T), (B, C, T))
            n_obs = np.full((B, C), T)
        batch = self._assemble(rows, present, weights, n_obs, obs_idx, tgt_idx)
        batch.unique_image, batch.image_of = batch.image[torch.from_numpy(first)], torch.from_numpy(inverse.reshape(-1))
        if 0 < image_targets < B:
            batch.image_targets = torch.arange(0, B, B // image_targets)[:image_targets]
        batch.target_pairs = target_pairs
        if image_target != "shown":
            batch.image_target = torch.from_numpy(self._image_target(rows, weights > 0, image_target))
        return batch

    def _image_target(self, rows: dict, given: np.ndarray, mode: str) -> np.ndarray:
        """(B, 1, H, W) images the decoded image is scored against: the anchor's ("anchor"), or, for a
        sample given an agent's action, the image of that action's rollout (the first given agent in
        channel order) and the shown image for the others ("action")."""
        if mode == "anchor":
            return rows["image_of/anchor"]
        target = rows["object"].copy()
        done = np.zeros(len(target), bool)
        for c, name in enumerate(self.names):
            if self.agent_cols[c]:
                use = given[:, c] & ~done
                target[use] = rows[f"image_of/{name}"][use]
                done |= use
        return target

    def fixed(self, ts_index: int, given: list[str], rng: np.random.Generator, n_obs: int) -> Batch:
        """Every tuple of source `ts_index` once, with `given` channels (where present) at equal
        weights, n_obs random observations each (n_obs = T: the whole grid in order) and the whole
        time grid as targets (evaluation). Batch.tuples maps samples to tuples."""
        src = self.sources[ts_index][0]
        rows, present, _ = src.gather(np.arange(src.n), rng)
        given_cols = np.array([n in given for n in self.names])
        keep = present & given_cols
        usable = keep.any(axis=1)
        rows, present, keep = {k: v[usable] for k, v in rows.items()}, present[usable], keep[usable]
        B, C = present.shape
        T = self.channels.T
        weights = blend_weights(keep, self.agent_cols)
        obs_idx = np.argsort(rng.random((B, C, T)), axis=-1)[..., :n_obs]  # distinct times per channel
        tgt_idx = np.broadcast_to(np.arange(T), (B, C, T))
        if n_obs >= T:
            obs_idx = tgt_idx
        batch = self._assemble(rows, present, weights, np.full((B, C), min(n_obs, T)), obs_idx, tgt_idx)
        batch.tuples = np.flatnonzero(usable)
        return batch

    def _assemble(self, rows, present, weights, n_obs, obs_idx, tgt_idx) -> Batch:
        T, max_obs = self.channels.T, obs_idx.shape[-1]
        b = np.arange(len(present))[:, None]
        obs_t, obs_y, obs_mask, tgt_t, tgt_y = {}, {}, {}, {}, {}
        for c, name in enumerate(self.names):
            if name == "object":
                continue
            y = rows[name]  # (B, T, d) normalised full trajectories
            oi, ti = obs_idx[:, c], tgt_idx[:, c]
            obs_t[name] = torch.from_numpy((oi / (T - 1)).astype(np.float32)[..., None])
            obs_y[name] = torch.from_numpy(y[b, oi])
            obs_mask[name] = torch.from_numpy((np.arange(max_obs)[None] < n_obs[:, c:c + 1]).astype(np.float32))
            tgt_t[name] = torch.from_numpy((ti / (T - 1)).astype(np.float32)[..., None])
            tgt_y[name] = torch.from_numpy(np.ascontiguousarray(y[b, ti]))
        duration = ({c: torch.from_numpy(rows[duration_key(c)]) for c in self.channels.traj}
                    if self.channels.timed else None)
        return Batch(torch.from_numpy(rows["object"]), obs_t, obs_y, obs_mask, tgt_t, tgt_y,
                     torch.from_numpy(present.astype(np.float32)), torch.from_numpy(weights), duration=duration)

    def n_tuples(self, ts_index: int = 0) -> int:
        return self.sources[ts_index][0].n


def _observe_final(final: np.ndarray, n_obs: np.ndarray, obs_idx: np.ndarray, T: int) -> np.ndarray:
    """The (sample, channel) cells of `final` (B, C) observed at their final point (t = 1) only: their
    first observation index (obs_idx (B, C, max_obs), changed in place) becomes T - 1; returns n_obs
    (B, C) with 1 there."""
    obs_idx[..., 0] = np.where(final, T - 1, obs_idx[..., 0])
    return np.where(final, 1, n_obs)


def speed_target_index(rows: dict, names: list[str], weighted: set[str], T: int, n_targets: int, share: float,
                       rng: np.random.Generator) -> np.ndarray:
    """(B, C, n_targets) target time indices for the columns `names`. Those of the trajectory channels
    in `weighted` are drawn from p(t) = (1 - share) / T + share * v(t) / sum v, v(t) the speed of the
    sample's own (normalised) trajectory at grid point t: the mean of the norms of its two
    neighbouring steps. The other columns (the object's: indices that nothing reads) and a
    trajectory that does not move get uniform targets."""
    B = len(next(iter(rows.values())))
    u = rng.random((B, len(names), n_targets))
    idx = np.minimum((u * T).astype(np.int64), T - 1)  # uniform: the inverse of a flat CDF
    for c, name in enumerate(names):
        if name not in weighted:
            continue
        step = np.linalg.norm(np.diff(rows[name], axis=1), axis=-1)  # (B, T - 1)
        v = np.concatenate([step[:, :1], (step[:, 1:] + step[:, :-1]) / 2, step[:, -1:]], axis=1)  # (B, T)
        total = v.sum(axis=1, keepdims=True)
        p = (1 - share) / T + share * np.divide(v, total, out=np.full_like(v, 1 / T), where=total > 0)
        cdf = np.cumsum(p, axis=1)
        cdf /= cdf[:, -1:]  # (B, T), exactly 1 at the end
        idx[:, c] = np.minimum((cdf[:, None, :] < u[:, c, :, None]).sum(axis=-1), T - 1)
    return idx


class _Prepared:
    """One tuple set with its arrays normalised once and its agents mapped to the model's channels."""

    def __init__(self, ts: TupleSet, channels: Channels, norm: Normalizer):
        ro = ts.rollouts
        unknown = [a for a in ro.agents if a not in dict(channels.agents)]
        if unknown:
            raise InputError(f"{ro.path}: agents {unknown} are not channels of this model ({[a for a, _ in channels.agents]})")
        if tuple(ro.depth.shape[1:]) != tuple(channels.image_size) or ro.effect.shape[-1] != channels.effect_dim \
                or ro.effect.shape[1] != channels.T:
            raise InputError(f"{ro.path}: images {ro.depth.shape[1:]}, effect {ro.effect.shape[1:]} do not match the "
                             f"model's {tuple(channels.image_size)}, ({channels.T}, {channels.effect_dim})")
        self.ts, self.n = ts, ts.n
        self.depth = norm.norm("object", ro.depth[..., None])[:, None, :, :, 0]  # (N, 1, H, W)
        self.traj = {"effect": norm.norm("effect", ro.effect)}
        for a, dof in channels.agents:
            if a in ro.joints:
                if ro.joints[a].shape[-1] != dof:
                    raise InputError(f"{ro.path}: agent {a} has {ro.joints[a].shape[-1]} dof, the model {dof}")
                self.traj[a] = norm.norm(a, ro.joints[a]) if a in norm.mean else ro.joints[a]
        self.agent_code = [ro.agents.index(a) if a in ro.agents else -1 for a, _ in channels.agents]
        self.agent_names = [a for a, _ in channels.agents]
        self.dofs, self.T = dict(channels.agents), channels.T
        self.flat, self.flat_counts = ts.all_members
        # rows of the set by object: (n_objects, max) -1 padded, and counts (image_of_object)
        rows = np.unique(self.flat[self.flat >= 0])
        obj = ro.object[rows]
        self.obj_counts = np.bincount(obj, minlength=len(ro.manifest["objects"]))
        self.obj_rows = np.full((len(self.obj_counts), max(1, self.obj_counts.max())), -1, np.int64)
        for o in np.unique(obj):
            self.obj_rows[o, :self.obj_counts[o]] = rows[obj == o]
        self.object = ro.object
        # normalised log-durations per trajectory channel (a timed model); NaN where the store has
        # none (a store recorded before durations, mixed in as a demo or replay: no duration loss)
        self.duration = {}
        if channels.timed:
            log_d = np.log(ro.duration) if ro.duration is not None else np.full(ro.n, np.nan)
            self.duration = {c: norm.norm(duration_key(c), log_d[:, None])[:, 0] if duration_key(c) in norm.mean
                             else np.full(ro.n, np.nan, np.float32) for c in channels.traj}

    def gather(self, tup: np.ndarray, rng: np.random.Generator,
               image_of_object: bool = False, share_images: bool = False,
               source_images: bool = False) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """Rows of every channel for tuples `tup` (B,): (channel -> (B, ...) arrays, present (B, C),
        the store row (B,) each image comes from).

        image_of_object: the image is that of a random rollout of the anchor's object (in this set),
        drawn independently of the anchor. Every rollout's image shows its own start-pose noise, so
        where a tuple is a single rollout (move) the anchor's own image names the rollout, and the
        model learns each training action from the image alone and ignores the effect (move: given
        the image only, 0.011 rad on training rollouts, 0.084 on held-out ones).
        share_images (with image_of_object): one random rollout per object for the whole call, so
        that the samples of one object show one image and the encoder runs once per object (a batch
        still shows each object's rollouts at random from one step to the next).
        source_images: also the image of the rollout each trajectory comes from (rows["image_of/anchor"]
        for the effect's, rows["image_of/AGENT"] for each agent's), the candidates for the image
        loss's target (TrainConfig.image_target; no draw: the random stream is the same)."""
        B = len(tup)
        anchor = self.flat[tup, (rng.random(B) * self.flat_counts[tup]).astype(np.int64)]
        image_row = anchor
        if image_of_object:  # drawn only then: runs without it keep their random stream
            o = self.object[anchor]
            if share_images:  # one random rollout per object: samples of an object share its image
                u = rng.random(len(self.obj_counts))[o]
            else:
                u = rng.random(B)
            image_row = self.obj_rows[o, (u * self.obj_counts[o]).astype(np.int64)]
        rows = {"object": self.depth[image_row], "effect": self.traj["effect"][anchor]}
        if source_images:
            rows["image_of/anchor"] = self.depth[anchor]
        if self.duration:
            rows[duration_key("effect")] = self.duration["effect"][anchor]
        present = [np.ones(B, bool), np.ones(B, bool)]
        for a, code in zip(self.agent_names, self.agent_code):
            u = rng.random(B)  # drawn for every agent, present or not, so the stream is layout-independent
            if code < 0:
                present.append(np.zeros(B, bool))
                rows[a] = np.zeros((B, self.T, self.dofs[a]), np.float32)  # masked out: never read
                if self.duration:
                    rows[duration_key(a)] = np.full(B, np.nan, np.float32)
                if source_images:  # never the target (never given), but every source has the key
                    rows[f"image_of/{a}"] = self.depth[anchor]
                continue
            count = self.ts.counts[tup, code]
            pick = self.ts.members[tup, code, (u * np.maximum(count, 1)).astype(np.int64)]
            has = count > 0
            present.append(has)
            row = np.where(has, pick, anchor)
            rows[a] = self.traj[a][row]
            if source_images:
                rows[f"image_of/{a}"] = self.depth[row]
            if self.duration:
                rows[duration_key(a)] = self.duration[a][row]
        return rows, np.stack(present, axis=1), image_row


def _split_counts(total: int, weights: list[float]) -> list[int]:
    """Integers summing to total, proportional to weights (largest remainder)."""
    exact = np.array(weights) * total
    counts = np.floor(exact).astype(int)
    for i in np.argsort(-(exact - counts))[: total - counts.sum()]:
        counts[i] += 1
    return counts.tolist()


def _concat(parts):
    rows = {k: np.concatenate([p[0][k] for p in parts]) for k in parts[0][0]}
    return rows, np.concatenate([p[1] for p in parts])
