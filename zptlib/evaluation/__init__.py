"""Measuring: the metrics (``metrics``), evaluating the pose module (``evaluate``), the paper's tables
and the quadruped and real-character ones (``paper_tables``, ``quadruped_tables``, ``real_eval``),
the table container (``tables``) and ``make reproduce`` (``reproduce``).
"""
