"""Adaptive resolution (AdResS, H-AdResS): atomistic molecules and coarse-grained beads in one box."""
