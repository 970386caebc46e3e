"""Fixtures for the gcs tests: a fake clock-driven network of scripted vehicles (``net``) and the
mission over it (``make_world``)."""

from __future__ import annotations

import pytest

from gcs.mavlink.link import LinkConfig, LinkManager
from tests.support.fake_net import Net


@pytest.fixture
def link() -> LinkManager:
    return LinkManager(LinkConfig())


@pytest.fixture
def net(link: LinkManager) -> Net:
    return Net(link)


@pytest.fixture
def make_world():
    """``make_world(**kw)``: a ``mission_world.World`` (the mission over scripted copters)."""
    from tests.gcs.mission_world import World

    return World
