"""Interoperability: the plant and local controllers as python-control systems (optional extra
``control``: ``pip install 'resilient-dsc[control]'``)."""

from __future__ import annotations

from .python_control import initial_state, interconnect_closed_loop, to_control

__all__ = ["initial_state", "interconnect_closed_loop", "to_control"]
