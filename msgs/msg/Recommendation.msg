# What the daemon recommends for one telemetry snapshot.
uint8 REASON_SAFE=0
uint8 REASON_POLICY=1
uint8 REASON_GUARD=2
uint8 REASON_RECONNECT=3
uint8 REASON_NO_SAFE_ACTION=4
# The planner's budget ran out: the best candidate found so far.
uint8 REASON_BUDGET_EXHAUSTED=5
builtin_interfaces/Time stamp
string grid_id
uint64 telemetry_seq
uint32 step
string model_id
GridAction action
uint8 reason
float64 current_max_rho
float64 simulated_max_rho
# Critic value of the current state; NaN when the policy network was not run (a safe grid with
# agent.memory_only_when_safe: only the history model's memory sidecar ran).
float32 value
# Top-k candidates ranked by simulated max rho (the chosen one among them).
Candidate[] candidates
# Telemetry received -> recommendation ready, and its parts (microseconds).
uint64 latency_us
uint64 inference_us
uint64 simulation_us
