"""`PCAMonitor`: PCA fault detection (SPE, Hotelling's T², combined index φ) with a
scikit-learn-like surface, on the library's `detect` stage (the same code and numbers as
`doorwatch pca fit` / `doorwatch pca score`)."""

from __future__ import annotations

import json
from typing import Any, Optional, Sequence

import numpy as np

from ._doorwatch import _PcaModel

_PARAMS = ("alpha", "components", "spe_limit", "t2_limit", "rule", "zero_variance")


def _as_matrix(X: Any) -> tuple[np.ndarray, Optional[list[str]]]:
    """A 2-D float64 array and the column names of a DataFrame (None otherwise)."""
    names = None
    if hasattr(X, "columns") and hasattr(X, "to_numpy"):
        names = [str(c) for c in X.columns]
        X = X.to_numpy(dtype=np.float64)
    elif not isinstance(X, np.ndarray):
        X = np.asarray(X, dtype=np.float64)
    return X, names


class PCAMonitor:
    """PCA monitoring model: fit on healthy rows, then score new rows.

    Parameters are `doorwatch pca fit`'s options:

    - ``alpha``: confidence level of the limits (0.5 < alpha < 1), default 0.99;
    - ``components``: ``"cpv:F"``, ``"fixed:L"``, ``"vre"`` or ``"kaiser"``;
    - ``spe_limit``: ``"jm"`` (Jackson–Mudholkar) or ``"box"``;
    - ``t2_limit``: ``"f"``, ``"beta"`` or ``"chi2"``;
    - ``rule``: ``"spe"``, ``"spe-or-t2"`` or ``"phi"`` (what `predict` calls a fault);
    - ``zero_variance``: ``"error"`` or ``"drop"``.

    Arrays are float64, rows are observations. After `fit`: ``mean_``, ``scale_``
    (sample std), ``explained_variance_`` (eigenvalues of the correlation matrix),
    ``components_`` (retained eigenvectors as rows), ``n_components_``, ``limits_``
    (dict spe/t2/phi), ``feature_names_in_``, ``n_features_in_``, ``n_samples_fit_``.
    """

    def __init__(
        self,
        alpha: float = 0.99,
        components: str = "cpv:0.9",
        spe_limit: str = "jm",
        t2_limit: str = "f",
        rule: str = "spe-or-t2",
        zero_variance: str = "error",
    ) -> None:
        self.alpha = alpha
        self.components = components
        self.spe_limit = spe_limit
        self.t2_limit = t2_limit
        self.rule = rule
        self.zero_variance = zero_variance

    # scikit-learn's estimator protocol.
    def get_params(self, deep: bool = True) -> dict:
        return {k: getattr(self, k) for k in _PARAMS}

    def set_params(self, **params: Any) -> "PCAMonitor":
        for k, v in params.items():
            if k not in _PARAMS:
                raise ValueError(f"invalid parameter {k!r} for PCAMonitor (valid: {', '.join(_PARAMS)})")
            setattr(self, k, v)
        return self

    def __repr__(self) -> str:
        return "PCAMonitor(" + ", ".join(f"{k}={getattr(self, k)!r}" for k in _PARAMS) + ")"

    def fit(self, X: Any, y: Any = None, feature_names: Optional[Sequence[str]] = None) -> "PCAMonitor":
        """Fits on healthy rows (N × m). Names: `feature_names`, a DataFrame's columns,
        or ``x0 … x{m-1}``. `y` is ignored."""
        X, names = _as_matrix(X)
        if feature_names is not None:
            names = [str(n) for n in feature_names]
        if names is None:
            if X.ndim != 2:
                raise ValueError(f"X: expected a 2-D float64 array, found a {X.ndim}-D array of {X.dtype}")
            names = [f"x{k}" for k in range(X.shape[1])]
        self.model_ = _PcaModel.fit(
            X,
            names,
            components=str(self.components),
            alpha=float(self.alpha),
            spe_limit=self.spe_limit,
            t2_limit=self.t2_limit,
            rule=self.rule,
            zero_variance=self.zero_variance,
        )
        self._set_attributes()
        return self

    @classmethod
    def from_json(cls, text: str) -> "PCAMonitor":
        """A fitted monitor from a model's JSON (`doorwatch pca fit --out`)."""
        m = _PcaModel.from_json(text)
        cfg = json.loads(text).get("config", {})
        self = cls(**{k: cfg[k] for k in _PARAMS if k in cfg})
        self.model_ = m
        self._set_attributes()
        return self

    @classmethod
    def load(cls, path) -> "PCAMonitor":
        with open(path, encoding="utf-8") as f:
            return cls.from_json(f.read())

    def to_json(self) -> str:
        """The model's JSON: what `doorwatch pca score` reads."""
        return self._model().to_json()

    def _model(self) -> _PcaModel:
        m = getattr(self, "model_", None)
        if m is None:
            raise ValueError("this PCAMonitor is not fitted yet: call fit(X) first")
        return m

    def _set_attributes(self) -> None:
        m = self.model_
        self.feature_names_in_ = np.array(m.input_variables, dtype=object)
        self.n_features_in_ = len(m.input_variables)
        self.variables_ = list(m.variables)
        self.n_samples_fit_ = m.n_train
        self.mean_ = m.mean
        self.scale_ = m.std
        self.explained_variance_ = m.eigenvalues
        self.cumulative_variance_ = m.cumulative_variance
        self.n_components_ = m.components
        self.components_ = m.loadings[: m.components]
        spe, t2, phi = m.limits
        self.limits_ = {"spe": spe, "t2": t2, "phi": phi}
        self.warnings_ = list(m.warnings)

    def _matrix(self, X: Any) -> np.ndarray:
        X, names = _as_matrix(X)
        if names is not None:
            want = list(self._model().input_variables)
            missing = [n for n in want if n not in names]
            if missing:
                raise ValueError(f"X lacks the column(s) {', '.join(missing)}")
            X = np.ascontiguousarray(X[:, [names.index(n) for n in want]])
        return X

    def score_samples(self, X: Any) -> np.ndarray:
        """The statistics of each row: an N × 3 array, columns SPE, T², φ."""
        return self._model().score(self._matrix(X))[0]

    def predict(self, X: Any) -> np.ndarray:
        """True where a row is a fault by the model's `rule` (strictly above a limit)."""
        return self._model().score(self._matrix(X))[1][:, 3]

    def exceeded(self, X: Any) -> np.ndarray:
        """N × 3 booleans: SPE, T², φ above their limits."""
        return self._model().score(self._matrix(X))[1][:, :3]

    def score(self, X: Any, y: Any = None) -> float:
        """The share of rows judged healthy (a scikit-learn-style scalar score)."""
        return float(1.0 - np.mean(self.predict(X)))

    def contributions(self, X: Any) -> dict:
        """Per-row contributions: N × k arrays ``spe`` (e_i²), ``spe_rbc``, ``t2_rbc``,
        ``phi_rbc`` (reconstruction-based, k = `variables_`), ``top`` (index into
        `variables_` of the largest RBC of ``basis``) and ``basis``."""
        return self._model().contributions(self._matrix(X))
