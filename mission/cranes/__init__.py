"""Parametric crane types: a crane's solids and inspection points from its main dimensions and the pose of the day.

One module per type (``portal_jib``, ``sts``, ``rtg``), each a pydantic spec (dimensions and pose) with pure functions
that give the config's solids and vulnerable points as config data (``parts``); ``spec`` is the union the config's
``crane`` block takes and the expansion ``mission/config.py`` runs before it validates.
"""
