"""Campaigns: many runs of a scenario (``picc sweep``), STL requirements over
their traces, and falsification (``picc falsify``).  See ``docs/campaigns.md``."""
