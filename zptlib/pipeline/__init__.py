"""Posing a user's character, step by step: read and check it (``body_plan``, ``rest_pose``), fit it,
resolve the pose source, pose it and write the result (``transfer``); the command line (``cli``).
"""
