"""The `ar-tracking` command: thin argparse layers over the cores the nodes use."""
