"""Shared fixtures: the built-in truss, its FE matrices and the paper's PSD."""

import pytest

from randvib_ros.core.psd import preset_psd
from randvib_ros.io.models import DEFAULT_MODEL, load_fe_model, load_model


@pytest.fixture(scope='session')
def truss_fe():
    return load_fe_model(DEFAULT_MODEL)


@pytest.fixture(scope='session')
def truss():
    return load_model(DEFAULT_MODEL)


@pytest.fixture(scope='session')
def paper_psd():
    return preset_psd('paper')
