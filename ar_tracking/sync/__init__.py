"""Matching messages of several streams by stamp."""
