"""The demo: the whole stack over a recorded bag in one process, judged against its truth."""
