"""Bringup, recording and replay of the NCTF stage graph."""
