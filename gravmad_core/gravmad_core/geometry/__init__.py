"""Frames, poses, workspace bounds and point clouds (robot base frame, REP-103)."""
