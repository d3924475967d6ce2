"""Learned delegation policies (torch is imported only by these modules)."""
