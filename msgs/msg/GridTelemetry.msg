# One snapshot of the grid state (grid2op observation quantities), element orders of GridInfo.
builtin_interfaces/Time stamp
string grid_id
# Strictly increasing per publisher; duplicates and older numbers are rejected.
uint64 seq
string scenario
uint32 step
# Line flows at origin and extremity (A, MW, MVAr, kV).
float64[] a_or
float64[] p_or
float64[] q_or
float64[] v_or
float64[] a_ex
float64[] p_ex
bool[] line_status
# Busbar of each element: 1, 2, or -1 when disconnected.
int32[] topo_vect
float64[] gen_p
float64[] gen_q
float64[] gen_v
float64[] load_p
float64[] load_q
float64[] actual_dispatch
float64[] target_dispatch
int32[] timestep_overflow
int32[] time_before_cooldown_line
int32[] time_before_cooldown_sub
int32[] time_next_maintenance
int32[] duration_next_maintenance
# Forecast injections for the next step (empty = persistence: the current values).
float64[] load_p_forecast
float64[] load_q_forecast
float64[] gen_p_forecast
float64[] gen_v_forecast
# Storage units (grids with storage; empty elsewhere, or where the source does not measure them:
# the daemon then assumes every unit at its initial charge): energy held (MWh) and power absorbed
# this step (MW, + = charging).
float64[] storage_charge
float64[] storage_power
# Curtailment limit per generator, as a ratio of Pmax (1 = none; empty = none anywhere).
float64[] curtailment_limit
# MW the curtailment in force removed from each generator in this step (grid2op's
# obs.curtailment_mw: the chronic's P before the limit minus the P produced; 0 where none; empty =
# not measured: none). With curtailment_limit it tells the next step's balancing how much of the
# curtailment the generators already compensate.
float64[] curtailment_mw
# Each generator's P minus its setpoint (grid2op's obs.gen_p_delta: the slack's share of the
# losses; 0 elsewhere; empty = not measured: 0). The setpoint gen_p - gen_p_delta is what the
# next step's ramps and balancing start from.
float64[] gen_p_delta
