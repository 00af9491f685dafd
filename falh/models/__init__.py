"""Learned and classic perception backends behind the falh.perception interfaces.

Importing this package registers nothing (falh.config imports its config); falh.perception
imports falh.models.backends, which registers every backend name. Heavy libraries (torch,
transformers, open_clip) are imported only when a backend is created.
"""
