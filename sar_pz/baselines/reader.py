"""A reading network (EMMA-like): the informants' raw words grounded on the map's cells.

With ``language="tokens"`` a robot's vector (`sar_pz.observation.VectorLayout`) holds the last
utterance as token ids (``utterance``, ``utterance_len``, ``speaker``) and, per cell, the token
ids of its landmark's name (``landmarks``), but no ``told`` facts. `Reader` turns those blocks
into a per-cell "told" estimate and hands it, as map-shaped channels, to the egocentric view
(`sar_pz.baselines.ego.Egocentric`) of the rest of the vector:

* the utterance's ids are embedded with the **frozen** input token embeddings of the shipped
  all-MiniLM-L6-v2 (`frozen_embeddings`, loaded once per process, never saved with a network),
  projected to `dim` and given a little context (a width-3 convolution over the words, so that
  "row 2" or "north of" is one key); padding (beyond ``utterance_len``) is zeroed first;
* each cell's query is the masked mean of its landmark-name embeddings (projected) plus a
  learned embedding of its row and of its column (for "row 2, column 5" and cells without a
  landmark);
* attention from every cell's query to the words (masked by the length, with a learned "nothing
  here" sink so that a cell no word names can attend to none) gives an attended vector per
  cell; a small MLP on it, the query and the speaker's one-hot gives `channels` numbers per
  cell in (-1, 1): the told estimate, learned end to end from the policy's loss;
* `Egocentric` re-centres the map-shaped blocks (the map, the estimate) on the robot.

The observation keeps the last utterance until the next one, so the estimate is recomputed at
every step from what the vector holds (no recurrent state).

>>> import torch
>>> from sar_pz import levels
>>> from sar_pz.baselines.ego import spec_of
>>> envs = levels.vector_env("Words", 2, size=7, language="tokens")
>>> reader = Reader(spec_of(envs))
>>> obs, _ = envs.reset(seed=0)
>>> reader(torch.from_numpy(obs)).shape == (2, reader.out_features)
True
"""

from __future__ import annotations

import math
import os
from functools import lru_cache
from typing import Any, Mapping

import torch
from torch import nn

WORD_BLOCKS = ("utterance", "utterance_len", "speaker", "landmarks")
DIM = 32  # the width of the projected words, keys and queries
CHANNELS = 2  # told-estimate channels per cell


@lru_cache(maxsize=1)
def frozen_embeddings() -> torch.Tensor:
    """The input token embeddings of the shipped all-MiniLM-L6-v2, ``(vocab, 384)`` float32,
    read once per process from its ``model.safetensors`` (offline; the ``language`` extra)."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from safetensors import safe_open

    from sar_pz.language.minilm import model_dir

    with safe_open(str(model_dir() / "model.safetensors"), "pt") as f:
        return f.get_tensor("embeddings.word_embeddings.weight").float().contiguous()


class Reader(nn.Module):
    """Flat ``language="tokens"`` robot vectors ``(B, n)`` -> features ``(B, out_features)``: the
    egocentric view of the vector's non-word blocks plus the per-cell told estimate (see the
    module docstring). `spec` is `sar_pz.baselines.ego.spec_of`'s dict; a layout without the
    word blocks is an error."""

    def __init__(self, spec: Mapping[str, Any], dim: int = DIM, channels: int = CHANNELS) -> None:
        super().__init__()
        from sar_pz.baselines.ego import Egocentric

        blocks = {k: (int(a), int(b)) for k, (a, b) in spec["blocks"].items()}
        missing = [b for b in WORD_BLOCKS if b not in blocks]
        if missing:
            raise ValueError(f"the reader needs a language='tokens' layout; missing block(s) {', '.join(missing)}")
        rows, cols = int(spec["rows"]), int(spec["cols"])
        C = rows * cols
        self.C, self.dim, self.n_channels = C, dim, channels
        self.utt = blocks["utterance"]
        self.len_at = blocks["utterance_len"][0]
        self.spk = blocks["speaker"]
        self.lm = blocks["landmarks"]
        if (self.lm[1] - self.lm[0]) % C:
            raise ValueError(f"the landmarks block ({self.lm[1] - self.lm[0]} entries) is not whole cells of {C}")
        self.M = (self.lm[1] - self.lm[0]) // C
        self.L = self.utt[1] - self.utt[0]
        n_speakers = self.spk[1] - self.spk[0]
        # the rest of the vector, in order, then the estimate as a "told" block for the ego view
        keep, rest, at = [], {}, 0
        for name, (a, b) in sorted(blocks.items(), key=lambda kv: kv[1][0]):
            if name in WORD_BLOCKS:
                continue
            keep.extend(range(a, b))
            rest[name] = (at, at + b - a)
            at += b - a
        rest["told"] = (at, at + channels * C)
        self.register_buffer("keep", torch.tensor(keep, dtype=torch.long), persistent=False)
        self.ego = Egocentric(rows, cols, rest)
        self.out_features = self.ego.out_features
        self.register_buffer("table", frozen_embeddings(), persistent=False)
        width = self.table.shape[1]
        self.word_proj = nn.Linear(width, dim)
        self.context = nn.Conv1d(dim, dim, 3, padding=1)
        self.query_proj = nn.Linear(width, dim)
        self.row_emb = nn.Parameter(torch.randn(rows, dim) * 0.1)
        self.col_emb = nn.Parameter(torch.randn(cols, dim) * 0.1)
        self.register_buffer("cell_row", torch.arange(C) // cols, persistent=False)
        self.register_buffer("cell_col", torch.arange(C) % cols, persistent=False)
        self.sink_key = nn.Parameter(torch.zeros(dim))
        self.estimate = nn.Sequential(nn.Linear(2 * dim + n_speakers, 64), nn.Tanh(), nn.Linear(64, channels), nn.Tanh())

    def told(self, obs: torch.Tensor) -> torch.Tensor:
        """The per-cell told estimate ``(B, C, channels)`` of the vectors `obs`."""
        B = obs.shape[0]
        ids = obs[:, self.utt[0]:self.utt[1]].long()
        n = obs[:, self.len_at].long().clamp(0, self.L)
        present = torch.arange(self.L, device=obs.device)[None, :] < n[:, None]  # (B, L)
        lm = obs[:, self.lm[0]:self.lm[1]].long().reshape(B, self.C, self.M)
        # embed and project only the distinct ids of the batch (a few hundred of the 30k)
        uniq, inverse = torch.unique(torch.cat([ids.reshape(-1), lm.reshape(-1)]), return_inverse=True)
        vectors = self.table[uniq]
        word_ids, lm_ids = inverse[:ids.numel()].reshape(ids.shape), inverse[ids.numel():].reshape(lm.shape)
        words = self.word_proj(vectors)[word_ids] * present[..., None]  # padding zeroed
        keys = words + torch.tanh(self.context(words.transpose(1, 2)).transpose(1, 2))
        keys = keys * present[..., None]
        lm_mask = (lm > 0).float()[..., None]
        has_name = (lm_mask.sum(2) > 0).float()
        # the mean of the projected names (a linear map commutes with the mean)
        names = (self.query_proj(vectors)[lm_ids] * lm_mask).sum(2) / lm_mask.sum(2).clamp(min=1.0)
        query = names * has_name + self.row_emb[self.cell_row] + self.col_emb[self.cell_col]
        scores = torch.einsum("bcd,bld->bcl", query, keys) / math.sqrt(self.dim)
        scores = scores.masked_fill(~present[:, None, :], float("-inf"))
        sink = (query @ self.sink_key / math.sqrt(self.dim))[..., None]  # (B, C, 1): attend to nothing
        weights = torch.softmax(torch.cat([scores, sink], 2), 2)[..., :-1]
        attended = torch.einsum("bcl,bld->bcd", weights, keys)
        speaker = obs[:, self.spk[0]:self.spk[1]][:, None, :].expand(B, self.C, -1)
        return self.estimate(torch.cat([attended, query, speaker], 2))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        B = obs.shape[0]
        told = self.told(obs).transpose(1, 2).reshape(B, -1)  # channel-major, as the told block
        return self.ego(torch.cat([obs[:, self.keep], told], 1))
