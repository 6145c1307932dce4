"""The dataset contract, its writer and its reader: below both collect and learn.

    >>> from pushgrasp.dataset import schema as S, reader, writer
"""
