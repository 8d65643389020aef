"""QoS profiles of the graph, one per kind of traffic.

- SAMPLE: measurements and inputs. Reliable (the lockstep plant waits for every input and
  the learner must record every sample), volatile (a sample is only meaningful now), keep
  last 1000: more than one batch of samples, so a reader that falls behind by less than a
  batch loses nothing while memory stays bounded.
- EVENT: batch life-cycle and model messages. Reliable and transient-local, so a node that
  joins late still sees the last events.
- CLOCK_PUB: /clock. rclpy's TimeSource reads it best effort, depth 1; the plant publishes
  reliable with SAMPLE's depth, which matches both, and the learner records it with the
  same profile so a busy learner loses no tick of the batch either.
- CONTAINER_CALLS: a unit container's lifecycle service (and its clients). Services
  default to keep last 10, and one container answers for all its nodes: of 16 calls sent
  at once to a server that takes 50 ms each (a configure), 11 were answered and the rest
  lost without a word (measured). Keep last 1000 holds every call of the largest
  container with room to spare.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SAMPLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
EVENT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_PUB = SAMPLE
CONTAINER_CALLS = SAMPLE


def describe(profile: QoSProfile) -> dict:
    """Plain description for the MCAP channel metadata (offered_qos_profiles)."""
    return {'history': profile.history.name.lower(), 'depth': int(profile.depth),
            'reliability': profile.reliability.name.lower(),
            'durability': profile.durability.name.lower()}
