"""Social-STGCNN as a forecaster: absolute histories in, sampled future positions out.

``predict(histories (N, 8, 2) [m], num_samples, rng, observed=None) -> (N, 12, S, 2)`` float32
[m], in the frame of the histories, steps 0.4 s apart. All N agents form one scene graph. For
every agent and predicted step the network gives a bivariate Gaussian of that step's
displacement (mu_x, mu_y [m], sigma = exp(s_x), exp(s_y) [m], rho = tanh(r)); each of the S
samples draws every step's displacement independently from it and cumulates them onto the last
observed position, as the authors sampled (their ``MultivariateNormal`` per step and agent,
then the cumulative sum from the last observation). The draws come from ``rng`` only.

``observed`` (N,) counts of the frames actually observed (1..8, more is read as 8) are checked
and otherwise unused: the released model knows full histories only; a padded history (the
env's backward continuation at the first observed velocity) reaches it as it is.
"""

from __future__ import annotations

import numpy as np
import torch

from crowdenv.data import social_stgcnn_checkpoint_path
from predictor.history import OBS_LEN
from predictor.social_stgcnn.graph import scene_graph
from predictor.social_stgcnn.model import SocialStgcnn, from_checkpoint_names


class SocialStgcnnForecaster:
    """Samples from a :class:`SocialStgcnn` network (kept in eval mode, float32, CPU)."""

    def __init__(self, model: SocialStgcnn, *, name: str = "social-stgcnn") -> None:
        self.model = model.float().eval()
        self.name = name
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
        steps = np.stack([dx, dy], axis=-1)  # (N, 12, S, 2) [m]
        return (h[:, -1, None, None, :] + np.cumsum(steps, axis=1)).astype(np.float32)

    def _checked_histories(self, histories: object) -> np.ndarray:
        h = np.asarray(histories, dtype=np.float64)
        if h.ndim != 3 or h.shape[1:] != (self.obs_len, 2):
            raise ValueError(f"histories must have shape (N, {self.obs_len}, 2), got {h.shape}")
        if not np.isfinite(h).all():
            bad = np.flatnonzero(~np.isfinite(h).all(axis=(1, 2)))
            raise ValueError(f"histories contain NaN or inf (agents {bad[:10].tolist()})")
        return h


def load_social_stgcnn(split: str) -> SocialStgcnnForecaster:
    """The authors' released Social-STGCNN checkpoint trained with ``split`` held out (eth,
    hotel, univ, zara1, zara2), from the data folder, the cache or a verified download."""
    state = torch.load(social_stgcnn_checkpoint_path(split), map_location="cpu",
                       weights_only=True)
    model = SocialStgcnn(t_obs=OBS_LEN)
    model.load_state_dict(from_checkpoint_names(state))
    return SocialStgcnnForecaster(model, name=f"social-stgcnn-{split}")
