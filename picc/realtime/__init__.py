"""``picc run``: a generated controller in real time on a python-can bus (docs/run.md)."""
