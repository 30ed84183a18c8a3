"""The batched EM of SDS-RM against scikit-learn's GaussianMixture, its reference."""

import warnings

import numpy as np
import pytest
from sklearn.cluster import KMeans
from sklearn.mixture import GaussianMixture

from methods.sds_rm import numerics as nx


def _blobs(seed, n_components, dim, n):
    rng = np.random.default_rng(seed)
    centres = rng.normal(scale=3.0, size=(n_components, dim))
    scales = rng.uniform(0.3, 1.5, size=(n_components, dim, dim))
    labels = rng.integers(0, n_components, n)
    return centres[labels] + np.einsum("nij,nj->ni", scales[labels], rng.normal(size=(n, dim)))


@pytest.mark.parametrize(("seed", "n_components", "dim", "tol", "max_iter"),
                         [(0, 10, 6, 1e-6, 500), (1, 4, 3, 1e-3, 100), (2, 6, 12, 1e-6, 7),
                          (3, 1, 6, 1e-6, 100)])
def test_fit_joint_gmm_matches_scikit_learn(seed, n_components, dim, tol, max_iter):
    data = _blobs(seed, n_components, dim, 400)
    pinned = np.zeros(dim)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = nx.fit_joint_gmm(data, n_components, pinned=pinned, reg_covar=1e-5,
                               max_iter=max_iter, tol=tol, random_state=seed)
        if n_components > 1:
            centres = KMeans(n_components - 1, n_init=1, random_state=seed).fit(data)
            init = np.vstack([centres.cluster_centers_, pinned])
        else:
            init = pinned[None]
        ref = GaussianMixture(n_components, covariance_type="full", reg_covar=1e-5,
                              max_iter=max_iter, tol=tol, means_init=init,
                              random_state=seed).fit(data)
    means = ref.means_.copy()
    means[-1] = pinned
    assert got[3:] == (ref.n_iter_, ref.converged_)
    for mine, theirs in zip(got[:3], (ref.weights_, means, ref.covariances_)):
        np.testing.assert_allclose(mine, theirs, rtol=1e-10, atol=1e-12 * np.abs(theirs).max())


def test_fit_joint_gmm_warns_when_em_stops_at_max_iter():
    from sklearn.exceptions import ConvergenceWarning

    data = _blobs(0, 5, 4, 300)
    with pytest.warns(ConvergenceWarning, match="did not converge"):
        *_, converged = nx.fit_joint_gmm(data, 5, pinned=np.zeros(4), reg_covar=1e-5,
                                         max_iter=2, tol=1e-12, random_state=0)
    assert not converged
