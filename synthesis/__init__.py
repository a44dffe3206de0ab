"""Synthesis: a personalized gait from a noisy capture, the most dissimilar gait, gait families and crowds.

Query → filter → cycles → descriptor → classify against the database (``database``) → blend the similar
set's phase-normalized cycles (``cycle``, ``blend``) → fit the capture's proportions (``proportions``) →
plant the feet and loop (``feet``, ``pipeline``) → BVH. ``family`` and ``crowd`` random-walk the blend
weights; ``evaluate`` runs the leave-one-subject-out check. See docs/synthesis.md.
"""
