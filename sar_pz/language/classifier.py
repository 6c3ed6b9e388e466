"""The learned category head of the embedded extractor: for a clause or message that names a
place (masked as "the place"), how likely the place holds people who need help (``victim``),
danger (``hazard``) or help on offer (``poi``).

Three independent logistic regressions on the all-MiniLM-L6-v2 sentence embedding (384 numbers,
L2-normalised), trained by `sar_pz.language.train` on real labelled crisis messages (the
validation split of the Disaster Response Messages corpus, R. Munro, CC BY 4.0; see
``data/category_head.json`` for the attribution, the training recipe and its metrics) plus the
extractor's own exemplar sentences. Run time needs numpy only: the weights are an ``.npz`` in
the package.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any, Sequence

HEADS = ("victim", "hazard", "poi")
DATA_DIR = Path(__file__).resolve().parent / "data"
WEIGHTS = DATA_DIR / "category_head.npz"


class CategoryHead:
    """``probabilities(embeddings)`` -> one row of (victim, hazard, poi) probabilities per text."""

    def __init__(self, weights: Any, bias: Any, meta: dict[str, Any] | None = None) -> None:
        import numpy as np

        self.W = np.asarray(weights, dtype=np.float32)
        self.b = np.asarray(bias, dtype=np.float32)
        if self.W.ndim != 2 or self.W.shape[1] != len(HEADS) or self.b.shape != (len(HEADS),):
            raise ValueError(f"category head: weights must be (dim, {len(HEADS)}) and bias ({len(HEADS)},), "
                             f"got {self.W.shape} and {self.b.shape}")
        self.meta = meta or {}

    @classmethod
    def load(cls, path: str | Path = WEIGHTS) -> "CategoryHead":
        import numpy as np

        with np.load(path) as z:
            W, b = z["W"], z["b"]
        meta_path = Path(path).with_suffix(".json")
        meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        return cls(W, b, meta)

    def save(self, path: str | Path = WEIGHTS) -> None:
        import numpy as np

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, W=self.W.astype(np.float32), b=self.b.astype(np.float32))
        Path(path).with_suffix(".json").write_text(json.dumps(self.meta, indent=1, sort_keys=True) + "\n")

    def probabilities(self, embeddings: Sequence[Sequence[float]]) -> Any:
        import numpy as np

        X = np.asarray(embeddings, dtype=np.float32).reshape(-1, self.W.shape[0])
        z = np.clip(X @ self.W + self.b, -30.0, 30.0)
        return 1.0 / (1.0 + np.exp(-z))


@lru_cache(maxsize=1)
def head() -> CategoryHead:
    """The shipped head, loaded once per process."""
    return CategoryHead.load()
