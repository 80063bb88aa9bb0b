"""Test and benchmark support shared by test/ and bench/."""
