"""Fitting an unseen character at test time: its shape code and parts (``shape_fit``,
``part_registration``), pose codes from a source (``pose_fit``) and volume-based test-time training
(``ttt``).
"""
