"""Bag I/O on rosbags: read rosbag2 (sqlite3, mcap, split) and ROS 1 bags, write rosbag2 Jazzy bags."""
from ar_tracking.bag.errors import BagError
from ar_tracking.bag.qos import DEFAULT_QOS, common_qos, qos_from_dict, qos_to_dict
from ar_tracking.bag.reader import BagReader, BagRecord, TopicInfo, open_bag
from ar_tracking.bag.writer import BagWriter

__all__ = ['BagError', 'BagReader', 'BagRecord', 'BagWriter', 'DEFAULT_QOS', 'TopicInfo', 'common_qos',
           'open_bag', 'qos_from_dict', 'qos_to_dict']
