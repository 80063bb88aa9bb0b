"""Offered QoS profiles: plain-dict form, overrides, and the one profile to play or record with."""
import pytest
from rosbags.interfaces import QosDurability, QosHistory, QosReliability, QosTime

from ar_tracking.bag import DEFAULT_QOS, BagError, common_qos, qos_from_dict, qos_to_dict

BEST_EFFORT = DEFAULT_QOS._replace(reliability=QosReliability.BEST_EFFORT)
TRANSIENT = DEFAULT_QOS._replace(durability=QosDurability.TRANSIENT_LOCAL)
# What discovery reports for a publisher: history unknown, depth 0.
DISCOVERED = DEFAULT_QOS._replace(history=QosHistory.UNKNOWN, depth=0)


def test_dict_round_trip():
    qos = DEFAULT_QOS._replace(depth=3, lifespan=QosTime(10, 5), durability=QosDurability.TRANSIENT_LOCAL)
    document = qos_to_dict(qos)
    assert document['reliability'] == 'reliable' and document['durability'] == 'transient_local'
    assert document['lifespan'] == {'sec': 10, 'nsec': 5}
    assert qos_from_dict(document) == qos


def test_an_override_changes_only_what_it_names():
    qos = qos_from_dict({'reliability': 'best_effort', 'depth': 5}, base=TRANSIENT)
    assert qos == TRANSIENT._replace(reliability=QosReliability.BEST_EFFORT, depth=5)


@pytest.mark.parametrize('document, message', [
    ({'reliability': 'sometimes'}, "reliability 'sometimes' is not one of"),
    ({'depth': -1}, 'depth must be a non-negative integer'),
    ({'deadline': 3}, 'deadline must be'),
    ({'colour': 'red'}, "unknown QoS field 'colour'"),
    (['reliable'], 'expected a mapping'),
])
def test_bad_overrides(document, message):
    with pytest.raises(BagError, match=message):
        qos_from_dict(document, where='/topic')


@pytest.mark.parametrize('offered, reliability, durability', [
    ([], QosReliability.RELIABLE, QosDurability.VOLATILE),
    ([DEFAULT_QOS, DEFAULT_QOS], QosReliability.RELIABLE, QosDurability.VOLATILE),
    ([DEFAULT_QOS, BEST_EFFORT], QosReliability.BEST_EFFORT, QosDurability.VOLATILE),
    ([TRANSIENT], QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL),
    ([TRANSIENT, DEFAULT_QOS], QosReliability.RELIABLE, QosDurability.VOLATILE),
])
def test_common_qos_matches_every_publisher(offered, reliability, durability):
    qos = common_qos(offered)
    assert (qos.reliability, qos.durability) == (reliability, durability)


def test_common_qos_depth_falls_back_when_discovery_reports_none():
    assert common_qos([DISCOVERED]).depth == DEFAULT_QOS.depth
    assert common_qos([DEFAULT_QOS._replace(depth=3)]).depth == 3
