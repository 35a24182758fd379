"""Social-STGCNN as a forecaster: absolute histories in, sampled future positions out.

``predict(histories (N, 8, 2) [m], num_samples, rng, observed=None) -> (N, 12, S, 2)`` float32
[m], in the frame of the histories, steps 0.4 s apart. All N agents form one scene graph. For
every agent and predicted step the network gives a bivariate Gaussian of that step's
displacement (mu_x, mu_y [m], sigma = exp(s_x), exp(s_y) [m], rho = tanh(r)); each of the S
samples draws every step's displacement independently from it and cumulates them onto the last
observed position, as the authors sampled (their ``MultivariateNormal`` per step and agent,
then the cumulative sum from the last observation). The draws come from ``rng`` only.

One bound is added to the authors' sampling: a sample's distance from the last observed position
at lead time t [s] is at most ``max_speed`` x t (default :data:`MAX_SPEED`, 6 m/s, faster than a
person runs through a crowd), the displacement shortened along its own direction where it is
longer. The Gaussians' tails otherwise reach tens of metres (on the env's padded histories too),
beyond what the env's observation holds. On the Table-1 protocol the bound moves about 1e-4 of
the samples and no metric's third decimal; ``max_speed=None`` samples exactly as the authors did.

``observed`` (N,) counts of the frames actually observed (1..8, more is read as 8) are checked
and otherwise unused: the released model knows full histories only; a padded history (the
env's backward continuation at the first observed velocity) reaches it as it is.
"""

from __future__ import annotations

import numpy as np
import torch

from crowdenv.data import social_stgcnn_checkpoint_path
from predictor.history import DT, OBS_LEN
from predictor.social_stgcnn.graph import scene_graph
from predictor.social_stgcnn.model import SocialStgcnn, from_checkpoint_names

MAX_SPEED = 6.0  #: [m/s] default bound on a sample's mean speed from the last observed position


class SocialStgcnnForecaster:
    """Samples from a :class:`SocialStgcnn` network (kept in eval mode, float32, CPU)."""

    def __init__(self, model: SocialStgcnn, *, name: str = "social-stgcnn",
                 max_speed: float | None = MAX_SPEED) -> None:
        if max_speed is not None and not (np.isfinite(max_speed) and max_speed > 0):
            raise ValueError(f"max_speed must be a speed > 0 [m/s] or None, got {max_speed!r}")
        self.model = model.float().eval()
        self.name = name
        self.max_speed = None if max_speed is None else float(max_speed)  #: [m/s] (module docstring)
        self.obs_len: int = model.t_obs  #: observed steps [0.4 s]
        self.horizon: int = model.t_pred  #: predicted steps [0.4 s]

    def distribution(self, histories: object) -> np.ndarray:
        """The network's raw output (N, 12, 5) float32 for histories (N, 8, 2) [m]: mu_x,
        mu_y [m], then log sigma_x, log sigma_y and atanh rho of each step's displacement."""
        h = self._checked_histories(histories)
        n = h.shape[0]
        if n == 0:
            return np.zeros((0, self.horizon, 5), dtype=np.float32)
        v, a = scene_graph(h)
        with torch.no_grad():
            out = self.model(torch.from_numpy(v), torch.from_numpy(a))  # (12, N, 5)
        return np.ascontiguousarray(out.numpy().transpose(1, 0, 2))

    def predict(self, histories: object, num_samples: int, rng: np.random.Generator,
                observed: object = None) -> np.ndarray:
        """Samples (N, 12, S, 2) float32 [m] (see the module docstring)."""
        h = self._checked_histories(histories)
        if isinstance(num_samples, bool) or not isinstance(num_samples, (int, np.integer)) \
                or num_samples < 1:
            raise ValueError(f"num_samples must be a positive integer, got {num_samples!r}")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        n, s = h.shape[0], int(num_samples)
        if observed is not None:
            obs = np.asarray(observed, dtype=np.float64)
            if obs.shape != (n,) or not np.isfinite(obs).all() or (n and obs.min() < 1):
                raise ValueError(
                    f"observed must be ({n},) frame counts >= 1, got {np.asarray(observed)!r}")
        if n == 0:
            return np.zeros((0, self.horizon, s, 2), dtype=np.float32)
        params = self.distribution(h).astype(np.float64)[:, :, None, :]  # (N, 12, 1, 5)
        mu_x, mu_y = params[..., 0], params[..., 1]
        sigma_x, sigma_y = np.exp(params[..., 2]), np.exp(params[..., 3])
        rho = np.tanh(params[..., 4])
        eps = rng.standard_normal((n, self.horizon, s, 2))
        # the Cholesky factor of [[sx^2, rho sx sy], [rho sx sy, sy^2]] applied to eps
        dx = mu_x + sigma_x * eps[..., 0]
        dy = mu_y + sigma_y * (rho * eps[..., 0] + np.sqrt(1.0 - rho**2) * eps[..., 1])
        moved = np.cumsum(np.stack([dx, dy], axis=-1), axis=1)  # (N, 12, S, 2) [m] from the last
        if self.max_speed is not None:
            reach = self.max_speed * DT * np.arange(1, self.horizon + 1)[None, :, None]  # [m]
            dist = np.sqrt((moved**2).sum(-1))
            far = dist > reach
            if far.any():
                moved[far] *= (reach.repeat(n, 0).repeat(s, 2)[far] / dist[far])[:, None]
        return (h[:, -1, None, None, :] + moved).astype(np.float32)

    def _checked_histories(self, histories: object) -> np.ndarray:
        h = np.asarray(histories, dtype=np.float64)
        if h.ndim != 3 or h.shape[1:] != (self.obs_len, 2):
            raise ValueError(f"histories must have shape (N, {self.obs_len}, 2), got {h.shape}")
        if not np.isfinite(h).all():
            bad = np.flatnonzero(~np.isfinite(h).all(axis=(1, 2)))
            raise ValueError(f"histories contain NaN or inf (agents {bad[:10].tolist()})")
        return h


def load_social_stgcnn(split: str, max_speed: float | None = MAX_SPEED) -> SocialStgcnnForecaster:
    """The authors' released Social-STGCNN checkpoint trained with ``split`` held out (eth,
    hotel, univ, zara1, zara2), from the data folder, the cache or a verified download;
    ``max_speed`` [m/s]: the samples' bound (module docstring; None: none)."""
    state = torch.load(social_stgcnn_checkpoint_path(split), map_location="cpu",
                       weights_only=True)
    model = SocialStgcnn(t_obs=OBS_LEN)
    model.load_state_dict(from_checkpoint_names(state))
    return SocialStgcnnForecaster(model, name=f"social-stgcnn-{split}", max_speed=max_speed)
