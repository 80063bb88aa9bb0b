# relay: republishes `input` on `output` as serialized bytes (any message type).
/**:
  ros__parameters:
    message_type: std_msgs/msg/String   # package/msg/Type of the relayed messages
    qos_depth: 10                       # history depth of both queues
    reliable: true                      # false: best effort on both sides
    diagnostics_period_s: 1.0
