"""Reproductions of the paper's figures and claims (``python -m validation --help``)."""
