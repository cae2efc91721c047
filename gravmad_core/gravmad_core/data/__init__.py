"""Recorded episodes on disk and the datasets built from them."""
