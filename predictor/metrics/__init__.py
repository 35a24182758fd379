"""Sample-forecast metrics: ADE/FDE, AMD/AMV (Social-Implicit), KDE NLL -- vectorised.

Inputs are ground truth (T, N, 2) [m] and samples (T, N, S, 2) [m] for one scene, or the same
with a leading batch axis B and an agent mask (B, N) for many scenes; float32 or float64.

* ``best_of_n_ade_fde`` / ``mean_ade_fde`` [m]
* ``amd_amv`` -> ``AmdAmv``: per point a BIC-selected full-covariance GMM (batched EM,
  scikit-learn defaults), Tipping's mixture Mahalanobis distance (AMD) and the largest
  eigenvalue of the GMM covariance (AMV [m^2]); ``reading="table1"`` (default) aggregates as
  the paper's published evaluation behind its Table 1, ``reading="formula"`` as its equations
* ``amd_amv_gaussian``: the same from a mean and covariance (ensembles, deterministic models)
* ``kde_nll`` [nats], its log-density floor ``KDE_CLIP``
* ``gaussian_coverage``: the share of ground truths inside the central q region of the samples'
  Gaussian fit (a calibration check: q when calibrated)
* ``fit_gmm_batched``: the batched GMM fit itself

Only numpy and scipy are imported (no torch, no model code); numba, if installed, is imported on
first use of the GMM or KDE kernels (``_kernels.py``; ``CROWDENV_METRICS_NO_NUMBA=1`` disables it).
"""

from .amdamv import DEFAULT_READING, READINGS, AmdAmv, Reading, amd_amv, amd_amv_gaussian
from .coverage import (
    CALIBRATED_MEAN_MD,
    coverage_of_distances,
    gaussian_coverage,
    gaussian_distance,
    level_radius_sq,
)
from .displacement import best_of_n_ade_fde, mean_ade_fde, per_sample_errors
from .gmm import GmmFit, component_cap, fit_gmm_batched, n_free_parameters
from .kde import KDE_CLIP, kde_log_density, kde_nll
from .mahalanobis import (
    DENSITIES,
    mahalanobis,
    max_abs_eigenvalue,
    mixture_moments,
    tipping_distance,
)

__all__ = [
    "CALIBRATED_MEAN_MD",
    "DEFAULT_READING",
    "DENSITIES",
    "KDE_CLIP",
    "READINGS",
    "AmdAmv",
    "GmmFit",
    "Reading",
    "amd_amv",
    "amd_amv_gaussian",
    "best_of_n_ade_fde",
    "component_cap",
    "coverage_of_distances",
    "fit_gmm_batched",
    "gaussian_coverage",
    "gaussian_distance",
    "kde_log_density",
    "kde_nll",
    "level_radius_sq",
    "mahalanobis",
    "max_abs_eigenvalue",
    "mean_ade_fde",
    "mixture_moments",
    "n_free_parameters",
    "per_sample_errors",
    "tipping_distance",
]
