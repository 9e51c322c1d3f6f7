"""Fixtures of the wadc_ros tests: loopback-only Cyclone DDS, distinct domains and topics.

``CYCLONEDDS_URI`` is pointed at the shipped loopback-only configuration when this file is
imported, i.e. before any test creates a DDS participant, so that no participant of these tests
can send traffic anywhere but 127.0.0.1.
"""

from __future__ import annotations

import itertools
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LOOPBACK_CONFIG = REPO / "wadc_ros" / "config" / "cyclonedds-loopback.xml"

os.environ["CYCLONEDDS_URI"] = LOOPBACK_CONFIG.as_uri()

_counter = itertools.count()


def assert_loopback_only(xml_text: str) -> None:
    """Assert that a Cyclone DDS configuration keeps all traffic on 127.0.0.1.

    Parameters
    ----------
    xml_text : str
        The configuration XML.
    """
    root = ET.fromstring(xml_text)
    ns = {"c": "https://cdds.io/config"}
    multicast = [e.text.strip().lower() for e in root.iterfind(".//c:AllowMulticast", ns)]
    assert multicast == ["false"], multicast
    ifaces = root.findall(".//c:Interfaces/c:NetworkInterface", ns)
    assert ifaces, "no network interface pinned"
    for iface in ifaces:
        assert iface.get("address") == "127.0.0.1" or iface.get("name") == "lo", iface.attrib
    peers = [p.get("address") for p in root.iterfind(".//c:Peers/c:Peer", ns)]
    assert peers and all(p.split(":")[0] in ("127.0.0.1", "localhost") for p in peers), peers


def new_domain_id() -> int:
    """A DDS domain id unlikely to be shared with a parallel test run (1..200)."""
    return 1 + (os.getpid() * 7 + next(_counter)) % 200


@pytest.fixture
def dds_domain() -> int:
    """A fresh DDS domain id for one test."""
    return new_domain_id()


@pytest.fixture
def topic_prefix() -> str:
    """A topic namespace unique to this process and test."""
    return f"/wadc_test_{os.getpid()}_{next(_counter)}"
