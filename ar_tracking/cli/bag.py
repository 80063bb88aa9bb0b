"""`ar-tracking bag info|play|record`."""

SUBCOMMANDS = {
    'info': ('ar_tracking.cli.bag_info', 'storage, duration and per-topic type, QoS and counts of a bag'),
    'play': ('ar_tracking.cli.bag_play', 'publish the messages of a bag'),
    'record': ('ar_tracking.cli.bag_record', 'record topics into a rosbag2 bag'),
}
