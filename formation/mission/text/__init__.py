"""English for the typed mission events, failures, replies and results: THE one place that
renders every kind, used only at the edges (the CLI's progress lines, the bus's events and
answers, reports). Nothing decides anything from this text.

- ``failures``: ``failure_text`` (every ``FailureKind`` from its typed data), ``result_text``;
- ``notices``: ``describe`` (every ``NoticeKind``), ``status_line``, ``altitudes_text``;
- ``replies``: ``reply_text`` (every ``ReplyKind``).
"""

from formation.mission.text.failures import FAILURE_TEXT, failure_text, problems_text, result_text, verb
from formation.mission.text.notices import NOTICE_TEXT, altitudes_text, describe, status_line
from formation.mission.text.replies import REPLY_TEXT, reply_text

__all__ = ["FAILURE_TEXT", "NOTICE_TEXT", "REPLY_TEXT", "altitudes_text", "describe", "failure_text", "problems_text",
           "reply_text", "result_text", "status_line", "verb"]
