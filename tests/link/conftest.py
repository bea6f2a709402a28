"""Fixtures of the link tests."""

from __future__ import annotations

import shutil

import pytest

from tests.linkhelp import SiteCA, make_test_ca


@pytest.fixture(scope="session")
def test_ca(tmp_path_factory: pytest.TempPathFactory) -> SiteCA:
    """A CA made on the fly by openssl, with site A's, site B's, a router's and a stranger's
    certificate (``tests.linkhelp.SITE_CERTS``)."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    return make_test_ca(tmp_path_factory.mktemp("ca"))
