"""Bag tools: replay, extract, play."""
