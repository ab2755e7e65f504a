"""The operator console: a live (or after-the-fact) view of a session in the browser.

The 3D view and the widgets are viser's (point clouds, line segments and GUI widgets served
from Python over a websocket); :mod:`controller.console.gateway` serves them on the operator's
address together with ``/api/status`` and the session's files, and checks the access token.
Nothing here is on the scan's path: the session only appends events to
:class:`~controller.console.feed.SessionFeed`, and a console thread reads the store at most
a few times a second.
"""
