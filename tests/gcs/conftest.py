"""Fixtures for the gcs tests: a fake clock-driven network of scripted vehicles (``net``) and the
mission over it (``make_world``)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # fake_net, scripted_peer, px4_peer, mission_peer, mission_world

from fake_net import Net

from gcs.mavlink.link import LinkConfig, LinkManager


@pytest.fixture
def link() -> LinkManager:
    return LinkManager(LinkConfig())


@pytest.fixture
def net(link: LinkManager) -> Net:
    return Net(link)


@pytest.fixture
def make_world():
    """``make_world(**kw)``: a ``mission_world.World`` (the mission over scripted copters)."""
    from mission_world import World

    return World
