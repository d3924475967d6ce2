"""Runnable examples written with the ``protocol`` package alone."""
