# Health of a node, published every second.
builtin_interfaces/Time stamp
string node
string state
uint64 uptime_ms
uint64 received
uint64 rejected
uint64 published
# Samples lost by a transport (a full subscriber queue).
uint64 dropped
float64 latency_p50_us
float64 latency_p99_us
float64 latency_max_us
# "reason: count" for every rejection reason seen.
string[] reject_reasons
string last_error
