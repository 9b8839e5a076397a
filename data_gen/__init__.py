"""Data synthesis for zpt-kit: humans from Anny, stylized characters, clothed humans, motions.

Run ``python -m data_gen.build --help`` to build the datasets into ``data/``.
"""
